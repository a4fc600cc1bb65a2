"""Shading of one sample in the eye pass (``docs/ALGORITHM.md`` section 3).

Per channel: ``s = albedo E [p(cos_theta) L_direct + p_indirect L_indirect]
+ albedo * ambient + emission``, optionally blended with gradient Blinn-Phong
surface shading. ``L_direct`` and ``L_indirect`` are light-buffer values in
units of ``E``; ``p_indirect = 1 / (4 pi)`` keeps the indirect term in radiance
units. The composited colour is ``c = alpha * s``.
"""
from __future__ import annotations

import math

import numpy as np
from array_api_compat import device as array_device

from volgi.constants import P_INDIRECT, SHININESS, SPECULAR  # noqa: F401 (P_INDIRECT)


def surface_shading(xp, grad, g_ref: float, w_l, d, albedo, E, L_direct, weight: float,
                    s_volume, ambient=0.0):
    """Blend gradient Blinn-Phong into the volume shading.

    ``grad``: ``(P, 3)`` sampled gradients; ``d``: ``(P, 3)`` view directions;
    ``albedo``: ``(P, 3)`` or ``(3,)``; ``L_direct``: ``(P, 1)`` or ``(P, 3)``.
    The blend weight is ``weight * min(|grad| / g_ref, 1)``: homogeneous
    interiors stay volume-lit, boundaries ("the leaves") get surface light.
    """
    mag = xp.sqrt(xp.sum(grad * grad, axis=-1, keepdims=True))          # (P, 1)
    n = -grad / xp.clip(mag, 1e-20, None)                                # outward normal
    wl = xp.asarray(np.asarray(w_l, np.float64), dtype=grad.dtype, device=_dev(grad))
    to_light = -wl
    diffuse = xp.clip(xp.sum(n * to_light, axis=-1, keepdims=True), 0.0, None)
    half = to_light - d
    half = half / xp.clip(xp.sqrt(xp.sum(half * half, axis=-1, keepdims=True)), 1e-20, None)
    spec = xp.clip(xp.sum(n * half, axis=-1, keepdims=True), 0.0, None) ** SHININESS
    spec = xp.where(diffuse > 0.0, spec, 0.0)
    # a Lambertian surface under uniform ambient radiance reflects albedo * ambient
    s_surf = E * L_direct * (albedo * diffuse + SPECULAR * spec) / math.pi + albedo * ambient
    w = weight * xp.clip(mag / g_ref, 0.0, 1.0)
    return (1.0 - w) * s_volume + w * s_surf


def _dev(x):
    return array_device(x)
