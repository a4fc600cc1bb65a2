"""A :class:`volgi.medium.GridMedium` as backend arrays (mirrors
:mod:`gpu_warp.medium_grid`).

:func:`upload_medium` puts on the backend what the feature plan samples of the
medium, flattened over voxels in C order (``V = nz * ny * nx``) so that
:func:`cpu_reference.sampling.trilinear` gathers from it with ``xp.take`` on
NumPy and Torch alike.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from volgi.features import Features
from volgi.medium import GridMedium
from volgi.transfer_functions import gradient_volume

from .backend import Backend


@dataclass(frozen=True)
class MediumArrays:
    """The uploaded medium (backend arrays in the working precision)."""

    sigma: object             # (V,) achromatic extinction, 1/world unit
    albedo: object            # (V, 3), or None: albedo_const everywhere
    emission: object          # (V, 3), or None
    grad: object              # (V, 3) d sigma_t / d(x, y, z), or None (no surface shading)
    g_ref: float              # reference gradient magnitude
    shape: tuple              # (nz, ny, nx)
    extinction: object        # (3,), or None (achromatic): eye opacity
    extinction_light: object  # (3,), or None: light-buffer opacity
    albedo_const: object      # (3,)


def upload_medium(B: Backend, medium: GridMedium, features: Features) -> MediumArrays:
    """Upload what ``features`` samples of ``medium`` to the backend ``B``:
    once per backend, precision and plan for a resident medium
    (:mod:`cpu_reference.resident`), else now."""
    state = medium.__dict__.get("_resident")
    if state is None:
        return _upload(B, medium, features)
    key = ("arrays", B.name, str(B.dtype), str(B.device), bool(features.surfaces),
           bool(features.heterogeneous_albedo), bool(features.emission),
           bool(features.chromatic))
    return state.part(key, lambda: _upload(B, medium, features))


def _upload(B: Backend, medium: GridMedium, features: Features) -> MediumArrays:
    up = B.asarray                                # upload in the working precision
    grad, g_ref = None, 1.0
    if features.surfaces:
        grad, g_ref = gradient_volume(medium.sigma_t, medium.voxel_size)    # (z, y, x, 3)
        grad = up(grad.reshape(-1, 3))
    # the eye sees chromatic extinction whenever the medium has it; the light
    # buffer carries three channels only when the plan says so
    chromatic_medium = len(set(medium.extinction)) > 1
    ext = up(np.asarray(medium.extinction)) if chromatic_medium else None
    return MediumArrays(
        sigma=up(medium.sigma_t.reshape(-1)),
        albedo=(up(medium.albedo.reshape(-1, 3)) if medium.albedo is not None
                and features.heterogeneous_albedo else None),
        emission=(up(medium.emission.reshape(-1, 3)) if medium.emission is not None
                  and features.emission else None),
        grad=grad, g_ref=g_ref, shape=medium.sigma_t.shape, extinction=ext,
        extinction_light=ext if features.chromatic else None,
        albedo_const=up(np.asarray(medium.albedo_const)))
