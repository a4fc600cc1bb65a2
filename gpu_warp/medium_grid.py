"""A :class:`volgi.medium.GridMedium` on a Warp device, and point lookups.

The ground-truth renderers (:mod:`gpu_warp.raymarch`, :mod:`gpu_warp.pathtrace`)
sample the medium at arbitrary world points with exact float trilinear
interpolation in the spec's cell-centred convention (``docs/ALGORITHM.md``
section 2): voxel ``[k, j, i]`` is centred at
``box_min + ((i, j, k) + 0.5) * voxel_size``, values are interpolated between
centres, clamped at the border and zero outside the box.

Arrays stay ``(z, y, x)`` on the device (``a[k, j, i]``); Warp ``vec3`` values
(points, box corners, voxel sizes) are world ``(x, y, z)``. The conversion is
in :func:`grid_coords` and :func:`gpu_warp.sampling.trilinear`: ``vec3`` component 0 (x)
indexes the last array axis.
"""
from __future__ import annotations

import numpy as np

from volgi.medium import GridMedium

from .device import init_warp
from .sampling import trilinear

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
def grid_coords(m: MediumGrid, p: wp.vec3):
    """World ``p`` (x, y, z) to cell-centred grid coordinates (gx, gy, gz)."""
    return wp.cw_mul(p - m.box_min, m.inv_voxel) - wp.vec3(0.5, 0.5, 0.5)


@wp.func
def sample_sigma_t(m: MediumGrid, p: wp.vec3):
    """Trilinear achromatic extinction at world ``p``; 0 outside the box
    (:func:`gpu_warp.sampling.trilinear`, the slicer's sampler)."""
    g = grid_coords(m, p)
    return trilinear(m.sigma_t, g[0], g[1], g[2])


@wp.func
def sample_rgb(m: MediumGrid, a: wp.array3d(dtype=wp.vec3), p: wp.vec3):
    """Trilinear RGB grid ``a`` (z, y, x) at world ``p``; 0 outside the box."""
    g = grid_coords(m, p)
    return trilinear(a, g[0], g[1], g[2])
