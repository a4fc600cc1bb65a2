"""Lesson 3, exercise 2, worked: slice placement and the path per slice."""
import itertools

import numpy as np


def slice_planes(h, box_min, box_max, n_slices):
    """The box's extent along ``h`` is the range of ``dot(h, corner)`` over its 8
    corners; ``n_slices`` equal intervals of it, one plane at each centre."""
    corners = np.array(list(itertools.product(*zip(box_min, box_max))), np.float64)  # (8, 3)
    along = corners @ np.asarray(h, np.float64)
    dh = (along.max() - along.min()) / n_slices
    return along.min() + (np.arange(n_slices) + 0.5) * dh, float(dh)


def slice_ds(h, d_v, dh):
    """Between two planes ``dh`` apart, a ray at angle theta to the normal
    travels ``dh / |cos theta|``; the absolute value covers the eye looking
    against ``h`` (back-to-front compositing)."""
    return dh / abs(float(np.dot(h, d_v)))
