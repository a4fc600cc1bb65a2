"""The medium on a grid: what the transfer functions make of a volume.

Both backends render from a :class:`GridMedium`; it is built once per scene by
:func:`volgi.transfer_functions.prepare_medium` (NumPy, float32) and uploaded by
each backend as it needs. :func:`check_extinction` is the one check that an
extinction (or density) grid can be rendered: the volume loader, the API and
the Warp upload all call it.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Optional

import numpy as np

from .errors import MethodError


def shape_xyz(grid: np.ndarray) -> tuple[int, int, int]:
    """Voxel counts ``(x, y, z)`` of a ``(z, y, x[, C])`` grid."""
    nz, ny, nx = grid.shape[:3]
    return (nx, ny, nz)


def voxel_size(grid: np.ndarray, box_min, box_max) -> tuple[float, float, float]:
    """World size ``(x, y, z)`` of one voxel of ``grid`` spanning the box."""
    return tuple((box_max[a] - box_min[a]) / n for a, n in enumerate(shape_xyz(grid)))


@dataclass(frozen=True)
class Volume:
    """A scalar field on a box.

    ``scalar`` is ``(z, y, x)`` float32; ``box_min`` and ``box_max`` are the
    world-space corners ``(x, y, z)``; ``is_labels`` is True for integer label
    volumes (sampled by nearest label through the per-label table, then
    interpolated as densities).
    """

    scalar: np.ndarray  # (z, y, x) float32
    box_min: tuple[float, float, float]
    box_max: tuple[float, float, float]
    is_labels: bool = False

    @property
    def shape_xyz(self) -> tuple[int, int, int]:
        return shape_xyz(self.scalar)

    @property
    def voxel_size(self) -> tuple[float, float, float]:
        return voxel_size(self.scalar, self.box_min, self.box_max)


@dataclass(frozen=True)
class GridMedium:
    """Extinction, albedo and emission on the volume's grid.

    ``sigma_t``: ``(z, y, x)`` float32, extinction per world unit (achromatic
    part: channel c has ``sigma_t * extinction[c]``). ``albedo``: ``(z, y, x, 3)``
    float32 when it varies in space, else None and ``albedo_const`` holds it.
    ``emission``: ``(z, y, x, 3)`` float32 emitted radiance per unit extinction
    (premultiplication by opacity happens in compositing), or None.
    Box corners are world ``(x, y, z)``.
    """

    sigma_t: np.ndarray
    box_min: tuple[float, float, float]
    box_max: tuple[float, float, float]
    albedo: Optional[np.ndarray] = None
    albedo_const: tuple[float, float, float] = (1.0, 1.0, 1.0)
    emission: Optional[np.ndarray] = None
    extinction: tuple[float, float, float] = (1.0, 1.0, 1.0)

    @property
    def shape_xyz(self) -> tuple[int, int, int]:
        return shape_xyz(self.sigma_t)

    @property
    def voxel_size(self) -> tuple[float, float, float]:
        return voxel_size(self.sigma_t, self.box_min, self.box_max)

    @cached_property
    def sigma_t_max(self) -> float:
        """The densest voxel's extinction, in its densest channel (one pass,
        kept: the medium is immutable)."""
        return float(self.sigma_t.max()) * max(self.extinction) if self.sigma_t.size else 0.0

    @cached_property
    def sigma_t_mean(self) -> float:
        """The mean extinction of the voxels that hold medium, in the densest
        channel (one pass, kept): the scale of a mean free path inside it."""
        n = int(np.count_nonzero(self.sigma_t))       # extinction is never negative
        return float(self.sigma_t.sum(dtype=np.float64)) / n * max(self.extinction) if n else 0.0


def check_extinction(values: np.ndarray, where: str = "medium.sigma_t",
                     what: str = "extinction", error: type[Exception] = MethodError) -> None:
    """Refuse NaN, inf or negative extinction before it reaches a kernel.

    Parameters
    ----------
    values : ndarray
        Extinction per world unit, or the densities it is made from (any shape).
    where : str
        What the message starts with (``"scene.toml: volume.source"``).
    what : str
        What the values are, in the message (``"densities in v.npy"``).
    error : exception type
        Raised with one line, ``where: expected finite, non-negative what, got ...``.

    Notes
    -----
    The fast path (all finite, minimum >= 0) is two reductions; the counts in
    the message are only computed for a grid that fails.
    """
    if not values.size or (np.isfinite(values).all() and values.min() >= 0):
        return
    nan, inf = int(np.isnan(values).sum()), int(np.isinf(values).sum())
    raise error(extinction_message(where, what, nan, inf, float(values.min()),
                                   int((values < 0).sum())))


def extinction_message(where: str, what: str, nan: int, inf: int, minimum: float,
                       negative: int) -> str:
    """The one line :func:`check_extinction` refuses a grid with, from its
    counts (also reduced on a device: :mod:`gpu_warp.medium_check`)."""
    expected = f"{where}: expected finite, non-negative {what}"
    if nan or inf:
        parts = [f"{n} {kind} voxel{'s' if n > 1 else ''}"
                 for n, kind in ((nan, "NaN"), (inf, "inf")) if n]
        return f"{expected}, got {' and '.join(parts)}"
    return f"{expected}, got minimum {minimum:g} ({negative} negative voxels)"
