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

P_INDIRECT = 1.0 / (4.0 * math.pi)
SHININESS = 32.0
SPECULAR = 0.3


def gradient_volume(sigma_t: np.ndarray, voxel_size) -> tuple[np.ndarray, float]:
    """World-space gradient of ``sigma_t`` by central differences, ``(z, y, x, 3)``
    with components ``(d/dx, d/dy, d/dz)``, and the reference magnitude
    ``g_ref`` (a quarter of the largest) that sets how surface-like a sample is."""
    if min(sigma_t.shape) < 2:
        g = np.zeros(sigma_t.shape + (3,), np.float32)
        return g, 1.0
    gz, gy, gx = np.gradient(sigma_t.astype(np.float32), voxel_size[2], voxel_size[1],
                             voxel_size[0])
    g = np.stack([gx, gy, gz], axis=-1).astype(np.float32)  # (z, y, x, 3)
    gmax = float(np.sqrt((g * g).sum(-1)).max())
    return g, (0.25 * gmax if gmax > 0 else 1.0)


def surface_shading(xp, grad, g_ref: float, w_l, d, albedo, E, L_direct, weight: float,
                    s_volume):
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
    s_surf = E * L_direct * (albedo * diffuse + SPECULAR * spec) / math.pi
    w = weight * xp.clip(mag / g_ref, 0.0, 1.0)
    return (1.0 - w) * s_volume + w * s_surf


def _dev(x):
    from array_api_compat import device
    return device(x)
