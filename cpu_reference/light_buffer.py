"""The light buffer: direct attenuation and the indirect (multiple-scattering)
term of Kniss et al. 2003 (``docs/ALGORITHM.md`` sections 3 and 4).

Direct light: ``D_{i+1} = D_i (1 - alpha_i)``.
Indirect light: ``I_{i+1} = blur(I_i) (1 - alpha_indirect_i)``; ``blur`` averages
``K`` taps jittered inside a disk of radius ``r = ds tan(cone_half_angle)``.
Both start at 1 (in units of the light's irradiance E). A pass reads one
buffer and returns a new one (ping-pong): it never reads what it writes.
"""
from __future__ import annotations

import math

import numpy as np

from volgi.frame import pattern_rotation, tap_pattern  # noqa: F401  (the blur's taps)

from .sampling import bilinear


def draw_slice_light_view_direct(D, alpha):
    """Attenuate the direct light by the slice's opacity: ``D (1 - alpha)``."""
    return D * (1.0 - alpha)


def blur_light_buffer(xp, I, tu, tv, radius_texels: float, pattern: np.ndarray,
                      rotation, backend_asarray):
    """Average ``K`` bilinear taps of ``I`` around texel coordinates ``(tu, tv)``.

    Parameters
    ----------
    I : array, (R_v, R_u, C)
        The indirect buffer read (never written) by this pass.
    tu, tv : arrays
        Texel coordinates of the centres (texel ``a`` at ``a``).
    radius_texels : float
        Disk radius in texels (``r / du``).
    pattern : (K, 2) ndarray
        Unit-disk offsets (:func:`tap_pattern`).
    rotation : float or (R_v, R_u) ndarray
        Rotation of the pattern (:func:`pattern_rotation`), broadcast against ``tu``.
    """
    nv, nu, ch = I.shape
    flat = xp.reshape(I, (nv * nu, ch))
    if radius_texels <= 0.0 or pattern.shape[0] == 1:
        return bilinear(xp, flat, (nv, nu), tu, tv, channels=ch)
    acc = None
    if isinstance(rotation, np.ndarray):
        cos_r, sin_r = backend_asarray(np.cos(rotation)), backend_asarray(np.sin(rotation))
    else:
        cos_r, sin_r = math.cos(rotation), math.sin(rotation)
    for ox, oy in pattern:
        du = radius_texels * (ox * cos_r - oy * sin_r)
        dv = radius_texels * (ox * sin_r + oy * cos_r)
        tap = bilinear(xp, flat, (nv, nu), tu + du, tv + dv, channels=ch)
        acc = tap if acc is None else acc + tap
    return acc / float(pattern.shape[0])
