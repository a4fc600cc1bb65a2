"""The majorant grid in NumPy: the twin of :mod:`gpu_warp.majorant`'s device
reduction (``majorant_grid_kernel``), equal to it exactly (a maximum rounds
nothing).

A point's trilinear footprint reaches the voxel centres on either side of it,
so a block's majorant is the maximum over the block dilated by one voxel on
every side; the box is cut into blocks of ``block`` voxels a side, the last
ones partial.
"""
from __future__ import annotations

import numpy as np


def majorant_grid(sigma_t: np.ndarray, block: int) -> np.ndarray:
    """``(bz, by, bx)`` maxima of ``sigma_t`` ``(z, y, x)`` over blocks of
    ``block`` voxels, each block dilated by one voxel on every side."""
    if sigma_t.size == 0:
        return np.zeros((1, 1, 1), np.float32)
    dil = np.pad(sigma_t.astype(np.float32), 1, mode="edge")
    for axis in range(3):          # one-voxel dilation: a running max of width 3
        n = dil.shape[axis] - 2
        a = np.take(dil, range(0, n), axis=axis)
        b = np.take(dil, range(1, n + 1), axis=axis)
        c = np.take(dil, range(2, n + 2), axis=axis)
        dil = np.pad(np.maximum(np.maximum(a, b), c), [(1, 1) if k == axis else (0, 0)
                                                       for k in range(3)], mode="edge")
    dil = dil[1:-1, 1:-1, 1:-1]    # (z, y, x): max over the 3^3 neighbourhood
    nb = [-(-s // block) for s in dil.shape]
    padded = np.zeros([n * block for n in nb], np.float32)
    padded[:dil.shape[0], :dil.shape[1], :dil.shape[2]] = dil
    blocks = padded.reshape(nb[0], block, nb[1], block, nb[2], block)
    return np.ascontiguousarray(blocks.max(axis=(1, 3, 5)))
