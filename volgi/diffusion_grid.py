"""The grid the ``diffusion`` method solves on, and its flux limiters
(``docs/ALGORITHM.md`` section 4b). Host-side facts both backends share.

The grid covers the medium's box with ``n`` cells along its longest side and
proportionally many along the others (at least one), cell-centred like the
medium (:mod:`cpu_reference.sampling`): cell ``[k, j, i]`` is centred at
``box_min + ((i, j, k) + 0.5) * h``. A flux limiter ``lambda(R)`` of the
Knudsen-like number ``R = |grad phi| / (sigma_tr phi)`` sets the diffusion
coefficient ``D = lambda(R) / sigma_tr`` (Koerner et al. 2014, eq. 9-11):
``1/3`` (classic diffusion) where light is diffuse, ``1/R`` where it streams,
so that ``|D grad phi| <= phi``: no flux faster than light.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .constants import MIN_AXIS_CELLS

#: flux limiters by name: ``lambda(R)``; ``none`` is classic diffusion (1/3)
FLUX_LIMITERS = ("levermore_pomraning", "wilson", "none")
#: what the eye sees of the multiply-scattered fluence (section 4b)
EYE_MODELS = ("isotropic", "p1")


@dataclass(frozen=True)
class DiffusionGrid:
    """``shape`` ``(nz, ny, nx)`` cells of side ``h`` ``(x, y, z)`` over the box;
    ``L`` the box diagonal: no free path inside the box is longer, so it caps
    the diffusion coefficient of empty cells (``D <= L / 3``)."""

    shape: tuple
    h: tuple
    box_min: tuple
    box_max: tuple

    @property
    def L(self) -> float:
        return float(np.linalg.norm(np.subtract(self.box_max, self.box_min)))

    @property
    def cells(self) -> int:
        return int(np.prod(self.shape))

    def centres(self) -> np.ndarray:
        """``(nz, ny, nx, 3)`` world ``(x, y, z)`` cell centres, float64."""
        nz, ny, nx = self.shape
        axes = [self.box_min[a] + (np.arange(n) + 0.5) * self.h[a]
                for a, n in enumerate((nx, ny, nz))]
        z, y, x = np.meshgrid(axes[2], axes[1], axes[0], indexing="ij")
        return np.stack([x, y, z], axis=-1)




def diffusion_grid(box_min, box_max, n: int, least=(1, 1, 1)) -> DiffusionGrid:
    """``n`` cells along the box's longest side, as many of the same size as
    fit along the others, and at least ``least`` ``(x, y, z)`` (at least one)."""
    ext = np.subtract(box_max, box_min).astype(np.float64)
    longest = float(ext.max())
    counts = [max(1, int(round(n * e / longest)), int(m)) for e, m in zip(ext, least)]  # (x, y, z)
    h = tuple(float(e / c) for e, c in zip(ext, counts))
    return DiffusionGrid((counts[2], counts[1], counts[0]), h,
                         tuple(map(float, box_min)), tuple(map(float, box_max)))


def medium_grid(medium, n: int) -> DiffusionGrid:
    """The grid of ``render.diffusion_grid = n`` over a medium: at most as fine
    as the medium's own voxels along its longest side (finer cells would hold
    no more of the medium, and cost n^4: the cells times CG's iterations), and
    :data:`MIN_AXIS_CELLS` across a thin axis as far as its voxels go (never
    more than ``n``)."""
    n = min(int(n), max(medium.shape_xyz))
    least = tuple(min(f, MIN_AXIS_CELLS, n) for f in medium.shape_xyz)
    return diffusion_grid(medium.box_min, medium.box_max, n, least)


def sub_samples(fine_xyz, grid: DiffusionGrid, cap: int) -> tuple[int, int, int]:
    """Sub-points per cell and axis ``(x, y, z)`` that resolve the medium's own
    voxels inside a cell, at most ``cap``."""
    nz, ny, nx = grid.shape
    return tuple(min(cap, max(1, math.ceil(f / c))) for f, c in zip(fine_xyz, (nx, ny, nz)))


def chord_along(h, w) -> float:
    """Mean chord of a box of sides ``h`` along direction ``w``: its volume over
    its area projected on a plane perpendicular to ``w``."""
    hx, hy, hz = h
    area = hy * hz * abs(w[0]) + hx * hz * abs(w[1]) + hx * hy * abs(w[2])
    return float(hx * hy * hz / area)


def limiter(name: str, R: np.ndarray) -> np.ndarray:
    """``lambda(R)`` (NumPy; ``gpu_warp.diffusion.flux_limiter`` is the twin).

    Levermore-Pomraning ``(coth R - 1/R) / R`` (its series below 0.5),
    Wilson ``1 / (3 + R)``, ``none`` ``1/3``."""
    R = np.asarray(R, np.float64)
    if name == "none":
        return np.full_like(R, 1.0 / 3.0)
    if name == "wilson":
        return 1.0 / (3.0 + R)
    # below 0.5 the series: coth R - 1/R cancels (20% lost at R = 1e-3 in float32)
    small = R < 0.5
    Rs = np.where(small, 1.0, R)
    r2 = R * R
    series = 1.0 / 3.0 - r2 / 45.0 + 2.0 * r2 * r2 / 945.0 - r2 * r2 * r2 / 4725.0
    return np.where(small, series, (1.0 / np.tanh(np.minimum(Rs, 350.0)) - 1.0 / Rs) / Rs)
