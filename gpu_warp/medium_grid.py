"""A :class:`volgi.medium.GridMedium` on a Warp device, and point lookups.

The ground-truth renderers (:mod:`gpu_warp.raymarch`, :mod:`gpu_warp.pathtrace`)
sample the medium at arbitrary world points with exact float trilinear
interpolation in the spec's cell-centred convention (``docs/ALGORITHM.md``
section 2): voxel ``[k, j, i]`` is centred at
``box_min + ((i, j, k) + 0.5) * voxel_size``, values are interpolated between
centres, clamped at the border and zero outside the box.

Arrays stay ``(z, y, x)`` on the device (``a[k, j, i]``); Warp ``vec3`` values
(points, box corners, voxel sizes) are world ``(x, y, z)``. The conversion is
in :func:`grid_cell`: ``vec3`` component 0 (x) indexes the last array axis.
"""
from __future__ import annotations

import numpy as np

from volgi.medium import GridMedium

from .device import init_warp

wp = init_warp()


@wp.struct
class MediumGrid:
    """Device copy of a GridMedium. ``albedo``/``emission`` are 1-voxel dummies
    when the medium has none (kernels then read ``albedo_const`` / nothing)."""

    sigma_t: wp.array3d(dtype=float)       # (z, y, x) achromatic extinction, 1/world unit
    albedo: wp.array3d(dtype=wp.vec3)      # (z, y, x) RGB, or (1, 1, 1) dummy
    emission: wp.array3d(dtype=wp.vec3)    # (z, y, x) RGB per unit extinction, or dummy
    box_min: wp.vec3                       # world (x, y, z)
    box_max: wp.vec3                       # world (x, y, z)
    inv_voxel: wp.vec3                     # 1 / voxel size, (x, y, z)
    extinction: wp.vec3                    # per-channel scale of sigma_t (R, G, B)
    albedo_const: wp.vec3                  # RGB
    sigma_t_max: float                     # max of sigma_t (achromatic part)


def upload_medium(medium: GridMedium, device: str) -> MediumGrid:
    """Copy ``medium`` to ``device``; numpy ``(z, y, x[, 3])`` arrays keep their
    axis order, ``(x, y, z)`` tuples become ``vec3``."""
    sigma_t = np.ascontiguousarray(medium.sigma_t, dtype=np.float32)
    if not np.all(np.isfinite(sigma_t)) or np.any(sigma_t < 0):
        raise ValueError("medium.sigma_t: expected finite, non-negative extinction")
    dummy = np.zeros((1, 1, 1, 3), dtype=np.float32)
    albedo = medium.albedo if medium.albedo is not None else dummy
    emission = medium.emission if medium.emission is not None else dummy
    m = MediumGrid()
    m.sigma_t = wp.array(sigma_t, dtype=float, device=device)
    m.albedo = wp.array(np.ascontiguousarray(albedo, dtype=np.float32), dtype=wp.vec3,
                        device=device)
    m.emission = wp.array(np.ascontiguousarray(emission, dtype=np.float32), dtype=wp.vec3,
                          device=device)
    m.box_min = wp.vec3(*[float(v) for v in medium.box_min])
    m.box_max = wp.vec3(*[float(v) for v in medium.box_max])
    m.inv_voxel = wp.vec3(*[1.0 / float(v) for v in medium.voxel_size])
    m.extinction = wp.vec3(*[float(v) for v in medium.extinction])
    m.albedo_const = wp.vec3(*[float(v) for v in medium.albedo_const])
    m.sigma_t_max = float(sigma_t.max()) if sigma_t.size else 0.0
    return m


@wp.func
def inside_box(m: MediumGrid, p: wp.vec3):
    """True when world point ``p`` (x, y, z) lies in the box (faces included)."""
    return (p[0] >= m.box_min[0] and p[0] <= m.box_max[0]
            and p[1] >= m.box_min[1] and p[1] <= m.box_max[1]
            and p[2] >= m.box_min[2] and p[2] <= m.box_max[2])


@wp.func
def _axis(g: float, n: int):
    gc = wp.clamp(g, 0.0, float(n - 1))
    i0 = int(wp.floor(gc))
    i0 = wp.min(i0, n - 1)
    i1 = wp.min(i0 + 1, n - 1)
    return i0, i1, gc - float(i0)


@wp.func
def sample_sigma_t(m: MediumGrid, p: wp.vec3):
    """Trilinear achromatic extinction at world ``p``; 0 outside the box."""
    if not inside_box(m, p):
        return 0.0
    # world (x, y, z) -> cell-centred grid coordinates (gx, gy, gz)
    g = wp.cw_mul(p - m.box_min, m.inv_voxel) - wp.vec3(0.5, 0.5, 0.5)
    # array axes are (z, y, x): shape[2] is nx, shape[0] is nz
    i0, i1, fx = _axis(g[0], m.sigma_t.shape[2])
    j0, j1, fy = _axis(g[1], m.sigma_t.shape[1])
    k0, k1, fz = _axis(g[2], m.sigma_t.shape[0])
    a = m.sigma_t
    c00 = wp.lerp(a[k0, j0, i0], a[k0, j0, i1], fx)
    c01 = wp.lerp(a[k0, j1, i0], a[k0, j1, i1], fx)
    c10 = wp.lerp(a[k1, j0, i0], a[k1, j0, i1], fx)
    c11 = wp.lerp(a[k1, j1, i0], a[k1, j1, i1], fx)
    return wp.lerp(wp.lerp(c00, c01, fy), wp.lerp(c10, c11, fy), fz)


@wp.func
def sample_rgb(m: MediumGrid, a: wp.array3d(dtype=wp.vec3), p: wp.vec3):
    """Trilinear RGB grid ``a`` (z, y, x) at world ``p``; 0 outside the box."""
    if not inside_box(m, p):
        return wp.vec3(0.0, 0.0, 0.0)
    g = wp.cw_mul(p - m.box_min, m.inv_voxel) - wp.vec3(0.5, 0.5, 0.5)
    i0, i1, fx = _axis(g[0], a.shape[2])
    j0, j1, fy = _axis(g[1], a.shape[1])
    k0, k1, fz = _axis(g[2], a.shape[0])
    c00 = wp.lerp(a[k0, j0, i0], a[k0, j0, i1], fx)
    c01 = wp.lerp(a[k0, j1, i0], a[k0, j1, i1], fx)
    c10 = wp.lerp(a[k1, j0, i0], a[k1, j0, i1], fx)
    c11 = wp.lerp(a[k1, j1, i0], a[k1, j1, i1], fx)
    return wp.lerp(wp.lerp(c00, c01, fy), wp.lerp(c10, c11, fy), fz)
