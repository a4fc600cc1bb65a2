"""Lesson 2, exercise 1, worked: cell-centred trilinear sampling."""
import numpy as np


def trilinear(grid, box_min, box_max, points):
    """World -> grid coordinates with voxel ``i`` centred at ``gx = i``, clamp to
    the centres' range (which is the clamp at the border), interpolate along x,
    then y, then z; zero outside the box."""
    grid = np.asarray(grid, np.float64)
    nz, ny, nx = grid.shape
    lo, hi = np.asarray(box_min, float), np.asarray(box_max, float)
    p = np.asarray(points, float)
    g = (p - lo) / ((hi - lo) / np.array([nx, ny, nz])) - 0.5          # (N, 3) x, y, z
    inside = np.all((p >= lo) & (p <= hi), axis=1)
    idx, frac = [], []
    for axis, n in enumerate((nx, ny, nz)):
        c = np.clip(g[:, axis], 0.0, n - 1)
        i0 = np.floor(c).astype(int)
        idx.append((i0, np.minimum(i0 + 1, n - 1)))
        frac.append(c - i0)
    (x0, x1), (y0, y1), (z0, z1) = idx
    fx, fy, fz = frac

    def along_x(z, y):
        return grid[z, y, x0] + fx * (grid[z, y, x1] - grid[z, y, x0])
    c0 = along_x(z0, y0) + fy * (along_x(z0, y1) - along_x(z0, y0))
    c1 = along_x(z1, y0) + fy * (along_x(z1, y1) - along_x(z1, y0))
    return np.where(inside, c0 + fz * (c1 - c0), 0.0)
