"""The light buffer: direct attenuation and the indirect (multiple-scattering)
term of Kniss et al. 2003 (``docs/ALGORITHM.md`` sections 3 and 4).

Direct light: ``D_{i+1} = D_i (1 - alpha_i)``.
Indirect light: ``I_{i+1} = blur(I_i) (1 - alpha_indirect_i)``; ``blur`` averages
``K`` taps jittered inside a disk of radius ``r = ds tan(cone_half_angle)``.
Both start at 1 (in units of the light's irradiance E). A pass reads one
buffer and returns a new one (ping-pong): it never reads what it writes.

Stages (``gpu_warp/light_buffer.py`` has each under the same name):
:func:`draw_slice_light_view` (the light pass of one slice) with
:func:`draw_slice_light_view_direct` and :func:`blur_light_buffer`;
:func:`sweep_light_buffer` (the light pass of every slice, keeping the light
that reached each); :func:`lookup_indirect` (what the eye pass reads of the
indirect light).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from volgi.constants import P_INDIRECT
from volgi.frame import pattern_rotation, tap_pattern
from volgi.scene import Scene

from .backend import Backend
from .frame import Frame
from .sampling import bilinear, sample_albedo, trilinear
from .transfer import opacity, slice_opacity
from volgi.registry import register_light_model


def _light_channels(F: Frame) -> int:
    """Channels of the direct light: 3 with chromatic extinction, else 1."""
    return 3 if F.medium.extinction_light is not None else 1


@dataclass(frozen=True)
@register_light_model("cpu", "kniss")
class LightState:
    """Kniss's light model (``shadowed``, ``multiple``): the light buffers
    after some slices, direct ``D`` ``(Q, 1|3)`` and indirect ``I`` ``(Q, 3)``
    (or None), in units of ``E``.

    Every light model is a class with this interface
    (:data:`volgi.registry.LIGHT_MODEL_STAGES`; its Warp twin is the kernel set
    of the same name in the ``gpu_warp`` file of the same name):
    ``initial_light`` (the state before the first slice), ``next_slice`` (the
    light pass of slice ``i``), ``direct`` and ``in_scattered`` (what the eye
    pass reads at its samples), ``slots`` (the buffers it carries, by trace
    name) and ``modelled`` (what it adds to a render's ``modelled`` record).
    """

    D: object
    I: object

    @classmethod
    def initial_light(cls, B: Backend, F: Frame, features, params, scene: Scene):
        """Direct and (with multiple scattering) indirect light 1 everywhere."""
        xp, Q = B.xp, F.light.res_u * F.light.res_v
        return cls(xp.ones((Q, _light_channels(F)), dtype=B.dtype, device=B.device),
                   xp.ones((Q, 3), dtype=B.dtype, device=B.device)
                   if features.indirect else None)

    def direct(self, B: Backend, F: Frame, idx, t, tu, tv):
        """Direct light at eye samples: a bilinear lookup at their projection."""
        R = (F.light.res_v, F.light.res_u)
        return bilinear(B.xp, self.D, R, tu, tv, channels=self.D.shape[1])

    def in_scattered(self, B: Backend, F: Frame, i: int, idx, g, tu, tv, L_direct, albedo, p,
                     scene: Scene):
        """What the eye pass multiplies by ``albedo E`` at the samples ``idx``
        (grid coordinates ``g``, light-buffer coordinates ``(tu, tv)``): the
        phase-weighted direct light plus, with multiple scattering, the
        indirect light."""
        if self.I is None:
            return p * L_direct
        return p * L_direct + P_INDIRECT * lookup_indirect(B, F, i, self, tu, tv, scene)

    def next_slice(self, B: Backend, F: Frame, i: int, scene: Scene) -> "LightState":
        return draw_slice_light_view(B, F, i, self, scene)

    def slots(self) -> dict:
        """The buffers it carries, by trace name (``(Q, C)`` each)."""
        return {"light_buffer": self.D} if self.I is None else \
            {"light_buffer": self.D, "indirect_buffer": self.I}

    @staticmethod
    def modelled(params) -> dict:
        return {}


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
    radius_texels : float or array
        Disk radius in texels (``r / du``), one for all centres or one each.
    pattern : (K, 2) ndarray
        Unit-disk offsets (:func:`volgi.frame.tap_pattern`).
    rotation : float or (R_v, R_u) ndarray
        Rotation of the pattern (:func:`volgi.frame.pattern_rotation`),
        broadcast against ``tu``.
    """
    nv, nu, ch = I.shape
    flat = xp.reshape(I, (nv * nu, ch))
    if pattern.shape[0] == 1 or (not hasattr(radius_texels, "shape") and radius_texels <= 0.0):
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


def indirect_extinction(B: Backend, scene: Scene, sigma, albedo):
    """Chromatic extinction of the indirect light, ``(P, 3)``: ``(1 - albedo)
    sigma_t`` (chromatic absorption) or ``sigma_t (1 - transport_colour)``."""
    med = scene.medium
    if med.indirect == "transport" and med.transport_colour is not None:
        return sigma[:, None] * (1.0 - B.asarray(np.asarray(med.transport_colour)))
    return sigma[:, None] * (1.0 - albedo)


def draw_slice_light_view(B: Backend, F: Frame, i: int, light: LightState,
                          scene: Scene) -> LightState:
    """Light pass of slice ``i``: ``D_{i+1} = D_i (1 - alpha_i)`` and, with
    multiple scattering, ``I_{i+1} = blur(I_i) (1 - alpha_indirect_i)``.

    Only texels whose light ray is inside the box at this slice change; the box
    is convex, so the others are either still in front of the medium or past
    it, where no eye sample reads them.
    """
    xp, X, M = B.xp, F.texels, F.medium
    s_i = float(F.slicing.s[i])
    idx = xp.nonzero((X.s_lo <= s_i) & (X.s_hi >= s_i))[0]
    if idx.shape[0] == 0:
        return light
    g = [xp.take(X.g0[k], idx) + s_i * xp.take(X.gs[k], idx) for k in range(3)]
    sigma = trilinear(xp, M.sigma, M.shape, g[0], g[1], g[2])
    ds = F.slicing.ds_light
    alpha = slice_opacity(sigma, ds, M.extinction_light)
    D = xp.asarray(light.D, copy=True)                                  # ping-pong: new buffer
    D[idx] = draw_slice_light_view_direct(xp.take(light.D, idx, axis=0), alpha)
    I = light.I
    if light.I is not None:
        albedo = sample_albedo(xp, M.albedo, M.albedo_const, M.shape, g)
        alpha_ind = opacity(indirect_extinction(B, scene, sigma, albedo), ds)
        tu, tv = xp.take(X.uv[0], idx), xp.take(X.uv[1], idx)
        I_img = xp.reshape(light.I, (F.light.res_v, F.light.res_u, 3))
        if scene.render.blur == "propagate":
            rot = pattern_rotation(scene.render.jitter, i, F.light.res_v, F.light.res_u)
            if isinstance(rot, np.ndarray):
                rot = rot.reshape(-1)[B.to_numpy(idx)]
            blurred = blur_light_buffer(xp, I_img, tu, tv, F.slicing.blur_radius_texels,
                                        tap_pattern(scene.render.taps), rot, B.asarray)
        else:
            blurred = xp.take(light.I, idx, axis=0)
        I = xp.asarray(light.I, copy=True)
        I[idx] = blurred * (1.0 - alpha_ind)
    return LightState(D, I)


def sweep_light_buffer(B: Backend, F: Frame, light: LightState, scene: Scene, n_slots: int):
    """The light pass of slices ``0 .. n_slots - 1`` in turn; returns the
    ``(n_slots * Q, C)`` stack of the direct light reaching each slice
    (slot ``i``: ``D_i``)."""
    planes = []
    for i in range(n_slots):
        planes.append(light.D)
        light = draw_slice_light_view(B, F, i, light, scene)
    return B.xp.concat(planes, axis=0)


def lookup_indirect(B: Backend, F: Frame, i: int, light: LightState, tu, tv, scene: Scene):
    """Indirect light at eye samples of slice ``i`` projected to ``(tu, tv)``:
    bilinear, or blurred at lookup (radius growing as ``sqrt(i)``, a rotation
    per slice) when ``render.blur`` is ``lookup``."""
    xp = B.xp
    if scene.render.blur == "lookup":
        I_img = xp.reshape(light.I, (F.light.res_v, F.light.res_u, 3))
        r_tex = F.slicing.blur_radius_texels * math.sqrt(max(i, 1))
        jitter = scene.render.jitter if scene.render.jitter != "blue_noise" else "rotated"
        return blur_light_buffer(xp, I_img, tu, tv, r_tex, tap_pattern(scene.render.taps),
                                 pattern_rotation(jitter, i, 1, 1), B.asarray)
    return bilinear(xp, light.I, (F.light.res_v, F.light.res_u), tu, tv, channels=3)
