"""Lesson 2, exercise 1: trilinear sampling of a volume, cell-centred.

A volume is a ``(z, y, x)`` array on an axis-aligned box. Voxel ``[k, j, i]``
is a *cell*: its value sits at the cell's centre, ``box_min + ((i, j, k) +
1/2) * voxel_size`` with ``voxel_size = (box_max - box_min) / (nx, ny, nz)``.
Between centres, values are interpolated trilinearly; between the border
voxels' centres and the box's faces they are clamped (the border voxel's
value); outside the box the density is zero (``docs/ALGORITHM.md`` section 2).

Precision: float64 (the inputs are float64; ground truth and closed forms
are what float32 renders are measured against), so the check allows float64
roundings only.

Check it: ``volgi lesson check 2 .`` in this folder (against SciPy).
"""
import numpy as np


def trilinear(grid, box_min, box_max, points):
    """Sample ``grid`` at world points.

    Parameters
    ----------
    grid : ndarray, (nz, ny, nx), float64
        The volume, indexed ``[z, y, x]``.
    box_min, box_max : sequence of 3 floats
        The box's corners, ``(x, y, z)``.
    points : ndarray, (N, 3)
        World points ``(x, y, z)``.

    Returns
    -------
    ndarray, (N,)
        Interpolated values; 0 outside the box (points on a face are inside).
    """
    # TODO
    raise NotImplementedError("trilinear")
