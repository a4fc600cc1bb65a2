"""Lesson 1, exercise 1: the opacity of one slice.

A slice of length ``ds`` through a medium of extinction ``sigma_t`` (per
world unit) lets the fraction ``exp(-tau)`` of the light through, with
optical depth ``tau = sigma_t ds``. Its opacity is the fraction it stops:
``alpha = 1 - exp(-tau)``.

Check it: ``volgi lesson check 1 .`` in this folder.
"""
import numpy as np


def opacity(sigma_t, ds):
    """Opacity of slices of length ``ds`` through extinction ``sigma_t``.

    Parameters
    ----------
    sigma_t : ndarray, float32
        Extinction per world unit, >= 0; it may be huge (1e30: opaque matter).
    ds : float32 scalar or ndarray broadcasting against ``sigma_t``
        Path length through the slice, world units, >= 0.

    Returns
    -------
    ndarray, float32, the shape of ``sigma_t``
        ``alpha`` in [0, 1], correct to float32 precision for slices as thin
        as ``tau = 1e-12`` (the renderer uses thousands of thin slices), 1 for
        opaque ones, 0 for empty space, never NaN.
    """
    # TODO: return the opacity. Try the form above first and run the check:
    # it will show you what float32 does to thin slices.
    raise NotImplementedError("opacity")
