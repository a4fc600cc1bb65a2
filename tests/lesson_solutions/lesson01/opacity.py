"""Lesson 1, exercise 1, worked: the opacity of one slice."""
import numpy as np


def opacity(sigma_t, ds):
    """``1 - exp(-tau)`` as ``-expm1(-tau)``: for thin slices ``exp(-tau)`` is
    within a few ulps of 1 and the subtraction would keep only rounding noise;
    ``expm1`` never forms ``exp(-tau)``. Huge ``tau`` gives ``-expm1(-inf) = 1``."""
    tau = sigma_t * ds
    return -np.expm1(-tau)
