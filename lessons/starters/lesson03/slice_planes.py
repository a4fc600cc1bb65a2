"""Lesson 3, exercise 2: where the slices go, and how far apart the eye sees them.

Slices are the planes ``dot(h, x) = s_i``. ``N`` of them span the volume's
box: they sit at the centres of ``N`` equal intervals of the box's extent
along ``h`` (so each carries the same share of any homogeneous medium), in
the order the light meets them. Between two slices, ``dh`` apart along ``h``,
an eye ray that crosses them at a slant travels ``ds``: the path length that
goes into each slice's opacity.

Check it: ``volgi lesson check 3 .`` in this folder.
"""
import numpy as np


def slice_planes(h, box_min, box_max, n_slices):
    """Offsets ``s`` of ``n_slices`` planes ``dot(h, x) = s`` across a box.

    Parameters
    ----------
    h : ndarray, (3,)
        Unit slice normal (x, y, z), pointing the way the light travels.
    box_min, box_max : sequence of 3 floats
        The box's corners (x, y, z).
    n_slices : int
        How many slices, >= 1.

    Returns
    -------
    s : ndarray, (n_slices,)
        Ascending offsets (the light meets slice 0 first).
    dh : float
        Their spacing along ``h``.
    """
    # TODO
    raise NotImplementedError("slice_planes")


def slice_ds(h, d_v, dh):
    """The eye's path length between two slices ``dh`` apart.

    Parameters
    ----------
    h, d_v : ndarray, (3,)
        Unit slice normal and unit view direction (``|dot(h, d_v)| > 0``).
    dh : float
        Slice spacing along ``h``.

    Returns
    -------
    float
        ``ds > 0``, world units.
    """
    # TODO
    raise NotImplementedError("slice_ds")
