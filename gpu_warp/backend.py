"""Upload of a :class:`volgi.medium.GridMedium` to Warp, and buffer precision.

The medium is uploaded once per (medium identity, device, sampler) and reused
by every frame: ``sigma_t`` as a ``wp.array3d`` (exact float32 trilinear) or a
``wp.Texture3D`` (hardware trilinear), albedo / emission / gradient as
``wp.array3d(dtype=wp.vec3)`` grids when the feature plan samples them (RGB
textures would need 4 channels; the albedo/emission/gradient lookups always
use the exact array sampler, which ``info["sampler_note"]`` says).

Arrays stay ``(z, y, x)`` as in NumPy; Warp vec3 values of the RGB grids are
``(r, g, b)`` for albedo/emission and ``(d/dx, d/dy, d/dz)`` for the gradient
(world ``(x, y, z)`` order, as :func:`volgi.transfer_functions.gradient_volume`).
"""
from dataclasses import dataclass
from typing import Any, Optional

import numpy as np

from volgi.transfer_functions import gradient_volume
from volgi.features import Features
from volgi.medium import GridMedium

from .device import init_warp

wp = init_warp()

BUFFER_DTYPES = {"float32": wp.float32, "float16": wp.float16}


def buffer_dtype(precision: str):
    """Warp dtype of the light and eye buffers for ``scene.render.precision``."""
    if precision not in BUFFER_DTYPES:
        raise ValueError(f"render.precision: expected float32 or float16, got {precision!r}")
    return BUFFER_DTYPES[precision]


def check_medium(medium: GridMedium) -> None:
    """Reject NaN / inf / negative extinction with a clear error (spec section 7)."""
    s = medium.sigma_t
    if s.size and (not np.all(np.isfinite(s)) or float(s.min()) < 0.0):
        raise ValueError("medium.sigma_t: NaN, inf or negative densities are not allowed")


@dataclass
class WarpMedium:
    """The medium on a Warp device."""

    sigma: Any                 # wp.array3d(float) (z, y, x) or wp.Texture3D
    sigma_array: Any           # wp.array3d(float), always (light sweep may use it)
    albedo: Any                # wp.array3d(vec3) or a 1^3 dummy
    emission: Any
    grad: Any
    g_ref: float
    sampler: str
    device: str
    note: Optional[str] = None


def _vec3_grid(a: Optional[np.ndarray], device: str):
    if a is None:
        return wp.zeros((1, 1, 1), dtype=wp.vec3, device=device)
    return wp.array(np.ascontiguousarray(a, np.float32), dtype=wp.vec3, device=device)  # (z, y, x) of vec3


def upload_medium(medium: GridMedium, features: Features, device: str, sampler: str) -> WarpMedium:
    """Upload what ``features`` samples of ``medium`` to ``device``."""
    check_medium(medium)
    if sampler not in ("array", "texture"):
        raise ValueError(f"render.sampler: expected array or texture, got {sampler!r}")
    sig = np.ascontiguousarray(medium.sigma_t, np.float32)                  # (z, y, x)
    sig_arr = wp.array(sig, dtype=float, device=device)
    sigma = sig_arr
    note = None
    if sampler == "texture":
        # Texture3D takes (depth, height, width) = (z, y, x) data; unnormalised
        # coordinates put texel i at i + 0.5; CLAMP is the reference's clamp
        sigma = wp.Texture3D(sig, filter_mode=wp.TextureFilterMode.LINEAR,
                             address_mode=wp.TextureAddressMode.CLAMP,
                             normalized_coords=False, device=device)
        note = "texture sampler: sigma_t by hardware trilinear; albedo/emission/gradient by array"
        if device == "cpu":
            note += " (Warp cpu device: textures filtered in software)"
    albedo = _vec3_grid(medium.albedo if (features.heterogeneous_albedo and medium.albedo is not None)
                        else None, device)
    emission = _vec3_grid(medium.emission if (features.emission and medium.emission is not None)
                          else None, device)
    grad, g_ref = None, 1.0
    if features.surfaces:
        grad, g_ref = gradient_volume(medium.sigma_t, medium.voxel_size)   # (z, y, x, 3)
    return WarpMedium(sigma, sig_arr, albedo, emission, _vec3_grid(grad, device), float(g_ref),
                      sampler, device, note)
