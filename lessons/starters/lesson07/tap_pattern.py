"""Lesson 7, exercise 1: the blur's tap pattern.

Kniss et al. approximate multiple scattering by blurring the indirect light
as it propagates: each light-buffer texel of the next slice averages ``K``
taps of the current one, spread over a disk (the cone of forward-scattered
light). The taps are a fixed pattern of offsets in the unit disk, scaled by
the blur radius. To weigh every part of the disk alike they must cover it
evenly *in area*. And ``K = 1`` must be no blur at all.

Check it: ``volgi lesson check 7 .`` in this folder.
"""
import numpy as np


def tap_pattern(taps):
    """``taps`` offsets in the unit disk, even in area.

    Parameters
    ----------
    taps : int
        ``K >= 1``.

    Returns
    -------
    ndarray, (K, 2)
        Offsets ``(x, y)`` with ``x^2 + y^2 <= 1``; the centre alone for ``K = 1``.
    """
    # TODO
    raise NotImplementedError("tap_pattern")
