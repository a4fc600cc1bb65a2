"""The procedural built-in volumes (re-exported by :mod:`volgi.volumes`).

Each is a function of ``resolution`` (``(x, y, z)`` voxel counts, or one int)
and ``seed`` returning a ``(z, y, x)`` float32 array, defined on normalised
coordinates ``u`` in [-1, 1] per axis (voxel centres), so a shape fills the
same fraction of the box at any resolution; all are deterministic. The table
of them is :mod:`volgi.volumes`' docstring.
"""
from __future__ import annotations

import math
from typing import Callable

import numpy as np


def _res(resolution) -> tuple[int, int, int]:
    """``(x, y, z)`` voxel counts from an int or a triple."""
    if np.isscalar(resolution):
        n = int(resolution)
        return (n, n, n)
    nx, ny, nz = (int(c) for c in resolution)
    return (nx, ny, nz)


def _axes(resolution) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Normalised voxel-centre coordinates broadcastable to ``(z, y, x)``."""
    nx, ny, nz = _res(resolution)
    u = lambda n: ((np.arange(n, dtype=np.float32) + 0.5) / n * 2.0 - 1.0)  # noqa: E731
    x = u(nx)[None, None, :]  # (1, 1, nx)
    y = u(ny)[None, :, None]  # (1, ny, 1)
    z = u(nz)[:, None, None]  # (nz, 1, 1)
    return x, y, z


def _voxel_u(resolution) -> float:
    """The smallest voxel side in normalised units (the soft-edge width)."""
    return 2.0 / max(_res(resolution))


def _smoothstep(e0: float, e1: float, x: np.ndarray) -> np.ndarray:
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


# ---------------------------------------------------------------------------
# noise


def _interp_matrix(n: int, cells: int, offset: float) -> np.ndarray:
    """``(n, cells + 2)`` weights of a smoothstep-interpolated 1-D lattice at ``n``
    voxel centres spanning ``cells`` lattice cells (shifted by ``offset`` in [0, 1))."""
    t = (np.arange(n) + 0.5) / n * cells + offset  # lattice coordinate per voxel
    i0 = np.floor(t).astype(np.int64)
    f = t - i0
    s = f * f * (3.0 - 2.0 * f)
    w = np.zeros((n, cells + 2), dtype=np.float32)
    rows = np.arange(n)
    w[rows, i0] = 1.0 - s
    w[rows, i0 + 1] += s
    return w


def value_noise(resolution, cells: int, rng: np.random.Generator) -> np.ndarray:
    """Smooth value noise in [0, 1], ``(z, y, x)`` float32, with ``cells`` lattice
    cells across each axis of the box.

    The sample points form a grid, so trilinear (smoothstep) interpolation of the
    lattice factors into one ``(n, L)`` matrix per axis and costs three matrix
    products instead of eight gathers per voxel.
    """
    nx, ny, nz = _res(resolution)
    lattice = rng.random((cells + 2,) * 3, dtype=np.float32)  # (Lz, Ly, Lx)
    off = rng.random(3)
    wx = _interp_matrix(nx, cells, off[0])  # (nx, L)
    wy = _interp_matrix(ny, cells, off[1])  # (ny, L)
    wz = _interp_matrix(nz, cells, off[2])  # (nz, L)
    a = lattice @ wx.T                                   # (Lz, Ly, nx)
    a = np.einsum("yb,cbx->cyx", wy, a, optimize=True)   # (Lz, ny, nx)
    a = np.tensordot(wz, a, axes=(1, 0))                 # (nz, ny, nx)
    return a.astype(np.float32, copy=False)


def fbm(resolution, seed: int = 0, octaves: int = 5, base_cells: int = 3,
        lacunarity: int = 2, gain: float = 0.5) -> np.ndarray:
    """Fractional Brownian motion: a sum of value-noise octaves, normalised to
    [0, 1] in expectation, ``(z, y, x)`` float32. Independent of resolution for
    a given seed (the lattice lives in box coordinates)."""
    rng = np.random.default_rng(seed)
    nx, ny, nz = _res(resolution)
    total = np.zeros((nz, ny, nx), dtype=np.float32)  # (z, y, x)
    amp, norm, cells = 1.0, 0.0, base_cells
    for _ in range(octaves):
        total += np.float32(amp) * value_noise(resolution, cells, rng)
        norm += amp
        amp *= gain
        cells *= lacunarity
    return total / np.float32(norm)


# ---------------------------------------------------------------------------
# procedural volumes

# cumulus puffs: centre (x, y, z) and radii, in normalised box coordinates
_PUFFS = (
    ((0.00, -0.05, 0.00), (0.55, 0.45, 0.45)),
    ((-0.42, -0.18, 0.08), (0.40, 0.32, 0.36)),
    ((0.44, -0.15, -0.05), (0.42, 0.34, 0.38)),
    ((0.10, 0.28, 0.05), (0.36, 0.32, 0.32)),
    ((-0.18, 0.16, -0.22), (0.32, 0.28, 0.30)),
)
_CLOUD_BASE = -0.45


def cloud(resolution=96, seed: int = 0) -> np.ndarray:
    """A cumulus cloud: fBm noise carved by a union of soft ellipsoids with a flat
    base. Densities in [0, 1] (1 in the core, wispy at the edges).

    Returns
    -------
    ndarray
        ``(z, y, x)`` float32.
    """
    x, y, z = _axes(resolution)
    rng = np.random.default_rng(seed + 7919)
    jitter = rng.uniform(-0.06, 0.06, size=(len(_PUFFS), 3))
    envelope = np.full(np.broadcast_shapes(x.shape, y.shape, z.shape), -1.0,
                       dtype=np.float32)  # (z, y, x): > 0 inside a puff
    for (c, r), j in zip(_PUFFS, jitter):
        q = np.sqrt(((x - (c[0] + j[0])) / r[0]) ** 2 + ((y - (c[1] + j[1])) / r[1]) ** 2
                    + ((z - (c[2] + j[2])) / r[2]) ** 2)
        np.maximum(envelope, 1.0 - q, out=envelope)
    base = _smoothstep(_CLOUD_BASE, _CLOUD_BASE + 0.2, y)  # (1, ny, 1) flat base
    envelope = envelope * base - (1.0 - base)
    shape = envelope + 2.5 * (fbm(resolution, seed) - 0.5)
    return _smoothstep(0.05, 0.35, shape).astype(np.float32)


def wax_block(resolution=96, seed: int = 0, half_extent=(0.8, 0.6, 0.6),
              radius: float = 0.12) -> np.ndarray:
    """A rounded box (half extents ``(x, y, z)`` in normalised units, corner
    ``radius``): density 1 inside with a one-voxel soft edge.

    Returns
    -------
    ndarray
        ``(z, y, x)`` float32.
    """
    x, y, z = _axes(resolution)
    qx = np.abs(x) - (half_extent[0] - radius)
    qy = np.abs(y) - (half_extent[1] - radius)
    qz = np.abs(z) - (half_extent[2] - radius)
    outside = np.sqrt(np.maximum(qx, 0) ** 2 + np.maximum(qy, 0) ** 2 + np.maximum(qz, 0) ** 2)
    inside = np.minimum(np.maximum(np.maximum(qx, qy), qz), 0.0)
    sdf = outside + inside - radius  # (z, y, x) signed distance, < 0 inside
    return np.clip(0.5 - sdf / _voxel_u(resolution), 0.0, 1.0).astype(np.float32)


# 3-D Shepp-Logan-style head: additive value, semi-axes (a, b, c), centre (x, y, z),
# rotation in the x-y plane (degrees). y is up (the head's long axis).
_HEAD = (
    (0.25, (0.74, 0.97, 0.86), (0.0, 0.0, 0.0), 0.0),        # skin / scalp
    (0.75, (0.69, 0.92, 0.81), (0.0, 0.0, 0.0), 0.0),        # skull -> 1.0
    (-0.70, (0.64, 0.86, 0.76), (0.0, -0.0184, 0.0), 0.0),   # brain -> 0.3
    (-0.15, (0.11, 0.31, 0.22), (0.22, 0.0, 0.0), -18.0),    # ventricles -> 0.15
    (-0.15, (0.16, 0.41, 0.28), (-0.22, 0.0, 0.0), 18.0),
    (0.10, (0.21, 0.25, 0.41), (0.0, 0.35, -0.15), 0.0),     # lesions -> 0.4
    (0.10, (0.046, 0.046, 0.05), (0.0, 0.1, 0.25), 0.0),
    (0.10, (0.046, 0.046, 0.05), (0.0, -0.1, 0.25), 0.0),
    (0.10, (0.046, 0.023, 0.05), (-0.08, -0.605, 0.0), 0.0),
    (0.10, (0.023, 0.023, 0.02), (0.0, -0.606, 0.0), 0.0),
    (0.10, (0.023, 0.046, 0.02), (0.06, -0.605, 0.0), 0.0),
)


def head_phantom(resolution=96, seed: int = 0) -> np.ndarray:
    """A CT-like head phantom after Shepp and Logan (1974), in 3-D with an added
    skin layer: air 0, skin 0.25, bone 1, brain 0.3, ventricles 0.15, lesions 0.4.
    A density transfer function with a ramp near 0.2 (skin) and 0.8 (bone)
    separates the tissues. Ellipsoid edges are anti-aliased over one voxel.

    Returns
    -------
    ndarray
        ``(z, y, x)`` float32 in [0, 1].
    """
    x, y, z = _axes(resolution)
    h = _voxel_u(resolution)
    out = np.zeros(np.broadcast_shapes(x.shape, y.shape, z.shape), dtype=np.float32)
    for value, (a, b, c), (x0, y0, z0), phi in _HEAD:
        cs, sn = np.cos(np.radians(phi)), np.sin(np.radians(phi))
        dx, dy = x - x0, y - y0
        xr = cs * dx + sn * dy
        yr = -sn * dx + cs * dy
        q = np.sqrt((xr / a) ** 2 + (yr / b) ** 2 + ((z - z0) / c) ** 2)
        dist = (q - 1.0) * min(a, b, c)  # conservative signed distance
        out += np.float32(value) * np.clip(0.5 - dist / h, 0.0, 1.0).astype(np.float32)
    return np.clip(out, 0.0, 1.0)


def slab(resolution=16, seed: int = 0) -> np.ndarray:
    """Homogeneous density 1 over the whole box (``(z, y, x)`` float32)."""
    nx, ny, nz = _res(resolution)
    return np.ones((nz, ny, nx), dtype=np.float32)


def sphere(resolution=64, seed: int = 0, radius: float = 0.8) -> np.ndarray:
    """Homogeneous ball of density 1, ``radius`` in units of the half box, edge
    anti-aliased over one voxel (``(z, y, x)`` float32)."""
    x, y, z = _axes(resolution)
    r = np.sqrt(x * x + y * y + z * z)
    return np.clip(0.5 + (radius - r) / _voxel_u(resolution), 0.0, 1.0).astype(np.float32)


def empty(resolution=8, seed: int = 0) -> np.ndarray:
    """All zeros (``(z, y, x)`` float32)."""
    nx, ny, nz = _res(resolution)
    return np.zeros((nz, ny, nx), dtype=np.float32)


def voxel(resolution=1, seed: int = 0) -> np.ndarray:
    """A volume of one voxel of density 1: shape ``(1, 1, 1)`` whatever the
    resolution (the spec's "volume of one voxel" extreme)."""
    return np.ones((1, 1, 1), dtype=np.float32)


#: procedural sources by name: ``f(resolution, seed) -> (z, y, x) float32``
PROCEDURAL: dict[str, Callable[..., np.ndarray]] = {
    "cloud": cloud, "wax_block": wax_block, "head_phantom": head_phantom, "slab": slab,
    "sphere": sphere, "empty": empty, "voxel": voxel,
}
#: every built-in ``[volume] source`` name (``frog`` is a bundled file)
BUILTIN_VOLUMES: tuple[str, ...] = tuple(PROCEDURAL) + ("frog",)
