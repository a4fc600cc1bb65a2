"""A :class:`volgi.medium.GridMedium` on a Warp device, and point lookups.

One upload (:func:`upload_medium`) serves every Warp renderer: the
ground-truth renderers (:mod:`gpu_warp.raymarch`, :mod:`gpu_warp.pathtrace`)
read the struct at arbitrary world points, the slicer passes it to its
kernels (and, with the texture sampler, ``sigma_t`` again as a texture,
:func:`sigma_texture`). Point lookups use exact float trilinear interpolation
in the spec's cell-centred convention (``docs/ALGORITHM.md`` section 2):
voxel ``[k, j, i]`` is centred at ``box_min + ((i, j, k) + 0.5) * voxel_size``,
values are interpolated between centres, clamped at the border and zero
outside the box.

Arrays stay ``(z, y, x)`` on the device (``a[k, j, i]``); Warp ``vec3`` values
(points, box corners, voxel sizes) are world ``(x, y, z)``. The conversion is
in :func:`grid_coords` and :func:`gpu_warp.sampling.trilinear`: ``vec3`` component 0 (x)
indexes the last array axis.
"""
from __future__ import annotations

from typing import Optional

import numpy as np

from volgi.features import Features
from volgi.medium import GridMedium, check_extinction
from volgi.transfer_functions import gradient_volume

from .device import init_warp
from .medium_check import check_on_device
from .sampling import trilinear

wp = init_warp()


@wp.struct
class MediumGrid:
    """Device copy of a GridMedium. ``albedo``/``emission``/``grad`` are 1-voxel
    dummies when the medium has none or the plan does not sample them (kernels
    then read ``albedo_const`` / nothing)."""

    sigma_t: wp.array3d(dtype=float)       # (z, y, x) achromatic extinction, 1/world unit
    albedo: wp.array3d(dtype=wp.vec3)      # (z, y, x) RGB, or (1, 1, 1) dummy
    emission: wp.array3d(dtype=wp.vec3)    # (z, y, x) RGB per unit extinction, or dummy
    grad: wp.array3d(dtype=wp.vec3)        # (z, y, x) d sigma_t / d(x, y, z), or dummy
    g_ref: float                           # reference gradient magnitude (surface shading)
    box_min: wp.vec3                       # world (x, y, z)
    box_max: wp.vec3                       # world (x, y, z)
    inv_voxel: wp.vec3                     # 1 / voxel size, (x, y, z)
    extinction: wp.vec3                    # per-channel scale of sigma_t (R, G, B)
    albedo_const: wp.vec3                  # RGB
    sigma_t_max: float                     # max of sigma_t (achromatic part)


def _vec3_grid(a: Optional[np.ndarray], device: str):
    """A ``(z, y, x, 3)`` grid as ``wp.array3d(dtype=wp.vec3)``, or the 1-voxel dummy."""
    if a is None:
        a = np.zeros((1, 1, 1, 3), dtype=np.float32)
    return wp.array(np.ascontiguousarray(a, dtype=np.float32), dtype=wp.vec3, device=device)


def upload_medium(medium: GridMedium, device: str,
                  features: Optional[Features] = None, check: str = "host") -> MediumGrid:
    """Copy ``medium`` to ``device``; numpy ``(z, y, x[, 3])`` arrays keep their
    axis order, ``(x, y, z)`` tuples become ``vec3``.

    Without ``features`` every grid the medium has is uploaded (the ground-truth
    renderers); with a plan only those it samples, and the gradient volume of
    :func:`volgi.transfer_functions.gradient_volume` when it shades surfaces
    (the slicer).

    ``check``: where the extinction is checked (and its maximum found) before
    a kernel reads it: ``"host"`` (NumPy passes) or ``"device"`` (one
    reduction on the uploaded array, :func:`gpu_warp.medium_check.check_on_device`,
    the resident build's).
    """
    sigma_t = np.ascontiguousarray(medium.sigma_t, dtype=np.float32)    # (z, y, x)
    if check == "host":
        check_extinction(sigma_t)
    albedo, emission, grad, g_ref = medium.albedo, medium.emission, None, 1.0
    if features is not None:
        albedo = albedo if features.heterogeneous_albedo else None
        emission = emission if features.emission else None
        if features.surfaces:
            grad, g_ref = gradient_volume(medium.sigma_t, medium.voxel_size)   # (z, y, x, 3)
    m = MediumGrid()
    m.sigma_t = wp.array(sigma_t, dtype=float, device=device)
    m.albedo = _vec3_grid(albedo, device)
    m.emission = _vec3_grid(emission, device)
    m.grad = _vec3_grid(grad, device)
    m.g_ref = float(g_ref)
    m.box_min = wp.vec3(*[float(v) for v in medium.box_min])
    m.box_max = wp.vec3(*[float(v) for v in medium.box_max])
    m.inv_voxel = wp.vec3(*[1.0 / float(v) for v in medium.voxel_size])
    m.extinction = wp.vec3(*[float(v) for v in medium.extinction])
    m.albedo_const = wp.vec3(*[float(v) for v in medium.albedo_const])
    if check == "device":
        m.sigma_t_max = check_on_device(medium, m.sigma_t)
    else:
        m.sigma_t_max = float(sigma_t.max()) if sigma_t.size else 0.0
    return m


def sigma_texture(sigma):
    """The device extinction ``sigma`` (``wp.array3d``) as a ``wp.Texture3D``
    for the hardware trilinear sampler, on its device: (depth, height, width) =
    (z, y, x) data; unnormalised coordinates put texel ``i`` at ``i + 0.5``;
    CLAMP is the reference's clamp at the border."""
    return wp.Texture3D(sigma, filter_mode=wp.TextureFilterMode.LINEAR,
                        address_mode=wp.TextureAddressMode.CLAMP,
                        normalized_coords=False, device=sigma.device)


def sigma_sampler(grid: MediumGrid, state, device: str, sampler: str):
    """The extinction volume the kernels sample, and a note on how: ``(sigma,
    note)``; the texture is the resident ``state``'s
    (:meth:`gpu_warp.resident.WarpResident.texture`)."""
    if sampler not in ("array", "texture"):
        raise ValueError(f"render.sampler: expected array or texture, got {sampler!r}")
    if sampler == "array":
        return grid.sigma_t, None
    note = "texture sampler: sigma_t by hardware trilinear; albedo/emission/gradient by array"
    if device == "cpu":
        note += " (Warp cpu device: textures filtered in software)"
    return state.texture(), note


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
