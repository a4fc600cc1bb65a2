"""Lesson 3, exercise 1: the half vector and the compositing order.

Half-angle slicing draws every slice once for the eye and once for the light,
so a slice must face both: its normal ``h`` lies halfway between the view
direction ``d_v`` (from the eye into the scene) and the light's direction of
travel ``w_l``. The light must meet the slices first to last, so ``h`` points
along the light's travel (``dot(h, w_l) > 0``). When the light is behind the
viewer (``dot(d_v, w_l) >= 0``) the eye then also meets them first to last and
composites front to back (under); when the light faces the viewer, halfway
between ``d_v`` and ``w_l`` would point sideways, so ``h`` is taken halfway
between the *inverted* view ``-d_v`` and ``w_l``, and the eye composites back
to front (over).

Check it: ``volgi lesson check 3 .`` in this folder.
"""
import numpy as np


def calc_vectors(d_v, w_l):
    """The slices' normal ``h`` and whether the eye composites front to back.

    Parameters
    ----------
    d_v : ndarray, (3,)
        View direction, from the eye into the scene, (x, y, z); any length > 0.
    w_l : ndarray, (3,)
        The light's direction of travel, (x, y, z); any length > 0.

    Returns
    -------
    h : ndarray, (3,)
        Unit normal of the slices, with ``dot(h, w_l) > 0`` and
        ``|dot(h, d_v)| = dot(h, w_l)`` (both rays cross a slice at one angle).
    front_to_back : bool
        True when the light is behind the viewer (at exactly 90 degrees, too).
    """
    # TODO
    raise NotImplementedError("calc_vectors")
