"""Fast multiple-scattering models on the light buffer (beside Kniss's).

Two light states the slice loop of :mod:`cpu_reference.slicer` carries instead
of Kniss's :class:`cpu_reference.light_buffer.LightState`, with its interface
(``gpu_warp/light_models.py`` has a kernel set of the same name for each, with
the same stages): ``initial_light``, ``direct`` (the sun's transmittance at eye
samples), ``in_scattered`` (what the eye pass multiplies by ``albedo E``),
``next_slice`` (the light pass), ``slots`` and ``modelled``.
Their coefficients come from :func:`volgi.models.model_params`; every one of
them enters through array operations, so on the Torch backend a calibration
can differentiate the image with respect to them.

``octaves`` (Wrenninge et al. 2013, the film and game standard for clouds):
the light buffer keeps the optical depth ``tau`` along each light ray, and the
eye sums ``N`` octaves, octave ``k`` with extinction ``a^k``, weight ``b^k``,
anisotropy ``g c^k`` and, per scattering order, ``albedo^(q k)``::

    in_scattered = sum_k b^k albedo^(q k) p(mu; g c^k) exp(-a^k tau)

Octave 0 is single scattering with shadows; the others stand for light that
scattered more often, so it went deeper (less extinction), lost its
direction (less anisotropy) and was absorbed more (the albedo power).

``multiple_ec`` (energy-consistent light buffer): the indirect buffer ``I``
starts at zero and carries light scattered out of the direct beam, so nothing
is counted twice at the lit surface::

    I_{i+1} = blur_r(I_i) exp(-(sigma_a + c_s sigma_s (1 - g)) ds) + gain albedo D_i alpha_i

``alpha_i D_i`` is what slice ``i`` takes from the direct beam, ``albedo`` of it
is scattered rather than absorbed. The loss uses the reduced (similarity
relation) scattering coefficient ``sigma_s (1 - g)``, and the blur radius is
``c_r`` times the diffusion length of one slice, ``sqrt(2 ds / (3 sigma_s
(1 - g)))``, capped at ``ds`` (light does not spread faster than it travels),
per texel. Channels attenuate separately (chromatic).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from volgi.camera import camera_rays
from volgi.constants import P_INDIRECT
from volgi.frame import pattern_rotation, tap_pattern
from volgi.scene import PhaseSpec, Scene

from .backend import Backend
from .frame import Frame
from .light_buffer import (LightState, _light_channels, blur_light_buffer,
                           draw_slice_light_view_direct)
from .phase import cosine_terms, phase_eval, phase_mean_cosine
from .sampling import bilinear, sample_albedo, trilinear
from .transfer import slice_opacity
from volgi.registry import register_light_model

_G_TYPES = ("hg", "schlick", "cornette_shanks")


@lru_cache(maxsize=64)
def mean_cosine(spec: PhaseSpec) -> float:
    """The phase function's mean cosine ``g`` for the similarity relation
    (:func:`cpu_reference.phase.phase_mean_cosine`: closed forms where they
    exist, else a quadrature that resolves narrow lobes)."""
    return phase_mean_cosine(spec)


def scaled_phase(spec: PhaseSpec, factor):
    """``spec`` with every lobe's ``g`` times ``factor`` (octave anisotropy);
    ``factor`` may be a tensor, so the lobes are evaluated with it directly."""
    if spec.type == "mix":
        return replace(spec, a=scaled_phase(spec.a, factor), b=scaled_phase(spec.b, factor))
    if spec.type in _G_TYPES:
        return replace(spec, g=spec.g * factor)
    return spec


def _pixel_cosines(B: Backend, scene: Scene):
    """``(mu, 1 - mu, 1 + mu)`` of every pixel's ray against the light, on the backend."""
    _, d = camera_rays(scene.camera)
    w_l = np.asarray(scene.light.direction, np.float64)
    return tuple(B.asarray(x) for x in cosine_terms(w_l[None, :], d.reshape(-1, 3)))


def octave_phase_table(B: Backend, scene: Scene, params: dict):
    """``(P, N)`` phase value of every pixel's ray in every octave, or None for
    an isotropic medium (every octave then has ``1 / (4 pi)``)."""
    ph = scene.medium.phase
    if ph.is_isotropic:
        return None
    mu, omm, opm = _pixel_cosines(B, scene)
    cols = [phase_eval(scaled_phase(ph, params["c"] ** k), mu, omm, opm)
            for k in range(params["octaves"])]
    return B.xp.stack(cols, axis=1)


def _active(B: Backend, F: Frame, i: int):
    """Texels whose light ray is in the box at slice ``i``, and their grid coordinates."""
    xp, X = B.xp, F.texels
    s_i = float(F.slicing.s[i])
    idx = xp.nonzero((X.s_lo <= s_i) & (X.s_hi >= s_i))[0]
    g = [xp.take(X.g0[k], idx) + s_i * xp.take(X.gs[k], idx) for k in range(3)]
    return idx, g


@dataclass(frozen=True)
@register_light_model("cpu", "octaves")
class OctaveLight:
    """Optical depth ``tau`` ``(Q, 1|3)`` reached along each light ray and the
    per-pixel octave phase table (:func:`octave_phase_table`)."""

    tau: object
    phase: object
    params: dict
    I: object = None

    @classmethod
    def initial_light(cls, B: Backend, F: Frame, features, params: dict, scene: Scene):
        """Optical depth 0 everywhere, and the octaves' phase table."""
        xp, Q = B.xp, F.light.res_u * F.light.res_v
        return cls(xp.zeros((Q, _light_channels(F)), dtype=B.dtype, device=B.device),
                   octave_phase_table(B, scene, params), params)

    def direct(self, B: Backend, F: Frame, idx, t, tu, tv):
        R = (F.light.res_v, F.light.res_u)
        return B.xp.exp(-bilinear(B.xp, self.tau, R, tu, tv, channels=self.tau.shape[1]))

    def in_scattered(self, B: Backend, F: Frame, i: int, idx, g, tu, tv, L_direct, albedo, p,
                     scene: Scene):
        xp, P = B.xp, self.params
        R = (F.light.res_v, F.light.res_u)
        tau = bilinear(xp, self.tau, R, tu, tv, channels=self.tau.shape[1])   # (P', 1|3)
        acc = 0.0
        for k in range(P["octaves"]):
            pk = P_INDIRECT if self.phase is None else xp.take(self.phase[:, k:k + 1], idx,
                                                               axis=0)
            w = (P["b"] ** k) * albedo ** (P["q"] * k)
            acc = acc + w * pk * xp.exp(-(P["a"] ** k) * tau)
        return acc

    def next_slice(self, B: Backend, F: Frame, i: int, scene: Scene) -> "OctaveLight":
        """``tau_{i+1} = tau_i + sigma_t ds`` (per channel with chromatic extinction)."""
        xp, M = B.xp, F.medium
        idx, g = _active(B, F, i)
        if idx.shape[0] == 0:
            return self
        sigma = trilinear(xp, M.sigma, M.shape, g[0], g[1], g[2])[:, None]
        if M.extinction_light is not None:
            sigma = sigma * M.extinction_light
        tau = xp.asarray(self.tau, copy=True)                                # ping-pong
        tau[idx] = xp.take(self.tau, idx, axis=0) + sigma * F.slicing.ds_light
        return replace(self, tau=tau)

    def slots(self) -> dict:
        return {"optical_depth": self.tau}

    @staticmethod
    def modelled(params) -> dict:
        return {"octaves": params["octaves"]}


@dataclass(frozen=True)
@register_light_model("cpu", "scattered")
class ScatteredLight:
    """Direct ``D`` ``(Q, 1|3)`` and the scattered light ``I`` ``(Q, 3)`` it
    has fed, in units of ``E``."""

    D: object
    I: object
    params: dict

    @classmethod
    def initial_light(cls, B: Backend, F: Frame, features, params: dict, scene: Scene):
        """Direct light 1, and no scattered light yet."""
        xp, Q = B.xp, F.light.res_u * F.light.res_v
        return cls(xp.ones((Q, _light_channels(F)), dtype=B.dtype, device=B.device),
                   xp.zeros((Q, 3), dtype=B.dtype, device=B.device), params)

    direct = LightState.direct
    slots = LightState.slots
    modelled = staticmethod(LightState.modelled)

    def in_scattered(self, B: Backend, F: Frame, i: int, idx, g, tu, tv, L_direct, albedo, p,
                     scene: Scene):
        R = (F.light.res_v, F.light.res_u)
        return p * L_direct + P_INDIRECT * bilinear(B.xp, self.I, R, tu, tv, channels=3)

    def next_slice(self, B: Backend, F: Frame, i: int, scene: Scene) -> "ScatteredLight":
        xp, M, P = B.xp, F.medium, self.params
        idx, g = _active(B, F, i)
        if idx.shape[0] == 0:
            return self
        ds = F.slicing.ds_light
        sigma = trilinear(xp, M.sigma, M.shape, g[0], g[1], g[2])
        albedo = sample_albedo(xp, M.albedo, M.albedo_const, M.shape, g)      # (P', 3) or (3,)
        alpha = slice_opacity(sigma, ds, M.extinction_light)                 # (P', 1|3)
        D_old = xp.take(self.D, idx, axis=0)
        D = xp.asarray(self.D, copy=True)
        D[idx] = draw_slice_light_view_direct(D_old, alpha)
        I = xp.asarray(self.I, copy=True)
        I[idx] = scatter_light(B, F, i, self.I, idx, sigma, albedo, D_old * alpha, P, scene)
        return replace(self, D=D, I=I)


def scatter_light(B: Backend, F: Frame, i: int, I, idx, sigma, albedo, removed, P: dict,
                  scene: Scene):
    """The scattered light after slice ``i`` at texels ``idx``: the blurred,
    attenuated buffer plus ``gain`` times what the slice scattered of the
    ``removed`` direct light."""
    xp, X = B.xp, F.texels
    ds = F.slicing.ds_light
    g = mean_cosine(scene.medium.phase)
    sig = sigma[:, None] * (F.medium.extinction_light if F.medium.extinction_light is not None
                            else 1.0)
    sigma_s = sig * albedo                                                   # (P', 3)
    loss = (sig - sigma_s) + P["c_s"] * sigma_s * (1.0 - g)
    # diffusion length of one slice, at most the slice's own path length
    reduced = xp.clip(xp.mean(sigma_s, axis=1) * (1.0 - g), 1e-6, None)     # (P',)
    r_world = xp.clip(xp.sqrt(2.0 * ds / (3.0 * reduced)), None, ds) * P["c_r"]
    r_tex = r_world / min(F.light.du, F.light.dv)
    tu, tv = xp.take(X.uv[0], idx), xp.take(X.uv[1], idx)
    rot = pattern_rotation(scene.render.jitter, i, F.light.res_v, F.light.res_u)
    if isinstance(rot, np.ndarray):
        rot = rot.reshape(-1)[B.to_numpy(idx)]
    I_img = xp.reshape(I, (F.light.res_v, F.light.res_u, 3))
    blurred = blur_light_buffer(xp, I_img, tu, tv, r_tex, tap_pattern(scene.render.taps), rot,
                                B.asarray)
    return blurred * xp.exp(-loss * ds) + P["gain"] * albedo * removed
