"""Fast multiple-scattering models on the light buffer (beside Kniss's).

Two light states the slice loop of :mod:`cpu_reference.slicer` carries instead
of Kniss's :class:`cpu_reference.light_buffer.LightState`; each has the same
three stages (``gpu_warp/light_models.py`` has each under the same name):
``direct`` (the sun's transmittance at eye samples), ``in_scattered`` (what
the eye pass multiplies by ``albedo E``) and ``next_slice`` (the light pass).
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
from .light_buffer import LightState, blur_light_buffer, draw_slice_light_view_direct
from .phase import cosine_terms, phase_eval, phase_mean_cosine
from .sampling import bilinear, sample_albedo, trilinear
from .transfer import opacity, slice_opacity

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


def octave_phase_table(B: Backend, scene: Scene, params: dict):
    """``(P, N)`` phase value of every pixel's ray in every octave, or None for
    an isotropic medium (every octave then has ``1 / (4 pi)``)."""
    ph = scene.medium.phase
    if ph.is_isotropic:
        return None
    _, d = camera_rays(scene.camera)
    w_l = np.asarray(scene.light.direction, np.float64)
    mu, omm, opm = (B.asarray(x) for x in cosine_terms(w_l[None, :], d.reshape(-1, 3)))
    cols = [phase_eval(scaled_phase(ph, params["c"] ** k), mu, omm, opm)
            for k in range(params["octaves"])]
    return B.xp.stack(cols, axis=1)


def initial_light(B: Backend, F: Frame, method: str, channels: int, params: dict, scene: Scene):
    """The light state before the first slice, for ``octaves`` or ``multiple_ec``."""
    xp, Q = B.xp, F.light.res_u * F.light.res_v
    if method == "octaves":
        return OctaveLight(xp.zeros((Q, channels), dtype=B.dtype, device=B.device),
                           octave_phase_table(B, scene, params), params)
    if method == "two_stream":
        D_all, peak, down, up = two_stream_fluxes(B, F, channels, params, scene)
        return TwoStreamLight(D_all[0], D_all, peak, down, up,
                              flux_phase_table(B, scene, params), params)
    return ScatteredLight(xp.ones((Q, channels), dtype=B.dtype, device=B.device),
                          xp.zeros((Q, 3), dtype=B.dtype, device=B.device), params)


def _active(B: Backend, F: Frame, i: int):
    """Texels whose light ray is in the box at slice ``i``, and their grid coordinates."""
    xp, X = B.xp, F.texels
    s_i = float(F.slicing.s[i])
    idx = xp.nonzero((X.s_lo <= s_i) & (X.s_hi >= s_i))[0]
    g = [xp.take(X.g0[k], idx) + s_i * xp.take(X.gs[k], idx) for k in range(3)]
    return idx, g


@dataclass(frozen=True)
class OctaveLight:
    """Optical depth ``tau`` ``(Q, 1|3)`` reached along each light ray and the
    per-pixel octave phase table (:func:`octave_phase_table`)."""

    tau: object
    phase: object
    params: dict
    I: object = None

    def direct(self, B: Backend, F: Frame, idx, t, tu, tv):
        R = (F.light.res_v, F.light.res_u)
        return B.xp.exp(-bilinear(B.xp, self.tau, R, tu, tv, channels=self.tau.shape[1]))

    def in_scattered(self, B: Backend, F: Frame, i: int, idx, tu, tv, L_direct, albedo, p,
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


@dataclass(frozen=True)
class ScatteredLight:
    """Direct ``D`` ``(Q, 1|3)`` and the scattered light ``I`` ``(Q, 3)`` it
    has fed, in units of ``E``."""

    D: object
    I: object
    params: dict

    direct = LightState.direct

    def in_scattered(self, B: Backend, F: Frame, i: int, idx, tu, tv, L_direct, albedo, p,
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



# --- two_stream: forward and backward diffuse fluxes along each light ray ------------

def _slice_medium(B: Backend, F: Frame, i: int):
    """``sigma_t`` ``(Q, 1|3)`` and albedo ``(Q, 3)`` of slice ``i`` at every light
    texel (zero extinction where the texel's ray is outside the box)."""
    xp, M, Q = B.xp, F.medium, F.light.res_u * F.light.res_v
    idx, g = _active(B, F, i)
    sig = xp.zeros((Q,), dtype=B.dtype, device=B.device)
    alb = xp.zeros((Q, 3), dtype=B.dtype, device=B.device)
    if idx.shape[0] > 0:
        sig = xp.asarray(sig, copy=True)
        sig[idx] = trilinear(xp, M.sigma, M.shape, g[0], g[1], g[2])
        a = sample_albedo(xp, M.albedo, M.albedo_const, M.shape, g)
        alb = xp.asarray(alb, copy=True)
        alb[idx] = a if a.ndim == 2 else xp.broadcast_to(a, (idx.shape[0], 3))
    sig = sig[:, None]
    if M.extinction_light is not None:
        sig = sig * M.extinction_light
    return sig, alb


def layer_terms(xp, sigma_t, albedo, ds: float, one_minus_g: float, P: dict):
    """Diffuse reflectance ``R`` and transmittance ``T`` of one slice (a
    homogeneous layer ``ds`` thick) in the two-stream equations

        dF+/ds = -g1 F+ + g2 F-,   -dF-/ds = -g1 F- + g2 F+,
        g1 = c_d (sigma_a + sigma_s (1 - g) / 2),   g2 = c_d sigma_s (1 - g) / 2

    (``c_d``: the diffusivity, 2 for a hemisphere of isotropic radiance), in
    the closed form ``R = g2 th / (1 + g1 th)``, ``T = sech(k ds) / (1 + g1 th)``,
    ``th = tanh(k ds) / k``, ``k^2 = g1^2 - g2^2``: exact for any thickness, so
    an optically thick slice does not need small steps."""
    sigma_s = sigma_t * albedo
    back = 0.5 * P["c_d"] * sigma_s * one_minus_g
    g1 = P["c_d"] * (sigma_t - sigma_s) + back
    k2 = (g1 - back) * (g1 + back)
    small = k2 * (ds * ds) < 1e-8
    # no square root taken at 0, where its derivative is infinite
    k = xp.where(small, xp.zeros_like(k2), xp.sqrt(xp.where(small, xp.ones_like(k2), k2)))
    kd = k * ds
    k_safe = xp.where(small, xp.ones_like(k), k)
    th = xp.where(small, ds * (1.0 - k2 * (ds * ds) / 3.0), xp.tanh(kd) / k_safe)
    e = xp.exp(-kd)
    sech = 2.0 * e / (1.0 + e * e)
    den = 1.0 + g1 * th
    return back * th / den, sech / den


def solve_two_stream(xp, R, T, S_up, S_down):
    """Diffuse fluxes at every slice boundary of a stack of layers lit from
    above (the adding method): ``F+_{i+1} = T_i F+_i + R_i F-_{i+1} + S_down_i``,
    ``F-_i = T_i F-_{i+1} + R_i F+_i + S_up_i``, with no diffuse light entering
    at either end. A sweep with the light keeps the reflectance ``Rt`` of the
    layers above each boundary and the flux ``U`` that would cross it with
    nothing coming back; a sweep against it fills in ``F-`` and ``F+ = U + Rt
    F-``. Lists of ``N`` arrays in; lists of ``N + 1`` ``F+`` and ``F-`` out."""
    n = len(R)
    U, Rt = [xp.zeros_like(R[0])], [xp.zeros_like(R[0])]
    inv = []
    for i in range(n):
        inv.append(1.0 / (1.0 - R[i] * Rt[i]))
        U.append(T[i] * (U[i] + Rt[i] * S_up[i]) * inv[i] + S_down[i])
        Rt.append(R[i] + T[i] * T[i] * Rt[i] * inv[i])
    F_up = xp.zeros_like(R[0])
    down, up = [U[n]], [F_up]
    for i in range(n - 1, -1, -1):
        F_up = (T[i] * F_up + R[i] * U[i] + S_up[i]) * inv[i]
        down.append(U[i] + Rt[i] * F_up)
        up.append(F_up)
    return down[::-1], up[::-1]


@dataclass(frozen=True)
class TwoStreamLight:
    """The direct light ``D`` ``(Q, 1|3)`` reaching slice ``i``, and at every
    slice boundary along each light ray ``(N + 1, Q, .)``, in units of ``E``:
    the direct light ``D_all``, the light scattered into the phase function's
    forward peak and still travelling with it (``peak``), and the diffuse
    fluxes with the light (``down``) and against it (``up``), solved before the
    first slice (:func:`two_stream_fluxes`); with the per-pixel phase of each
    flux (:func:`flux_phase_table`)."""

    D: object
    D_all: object
    peak: object
    down: object
    up: object
    phase: object
    params: dict
    i: int = 0
    I: object = None

    direct = LightState.direct

    def in_scattered(self, B: Backend, F: Frame, i: int, idx, tu, tv, L_direct, albedo, p,
                     scene: Scene):
        """``p (D + peak) + 2 gain (p_d(mu) F+ + p_d(-mu) F-)``: a hemisphere of
        radiance ``L`` carries flux ``pi L``, so a flux's in-scattering is twice
        the flux times the phase (``1 / (4 pi)`` when isotropic); ``p_d``
        keeps ``c_a`` of the phase function's anisotropy."""
        xp, R = B.xp, (F.light.res_v, F.light.res_u)
        peak, down, up = (bilinear(xp, a[self.i], R, tu, tv, channels=3)
                          for a in (self.peak, self.down, self.up))
        if self.phase is None:
            diffuse = P_INDIRECT * (down + up)
        else:
            ph = xp.take(self.phase, idx, axis=0)
            diffuse = ph[:, 0:1] * down + ph[:, 1:2] * up
        return p * (L_direct + peak) + (2.0 * self.params["gain"]) * diffuse

    def next_slice(self, B: Backend, F: Frame, i: int, scene: Scene) -> "TwoStreamLight":
        return replace(self, D=self.D_all[i + 1], i=i + 1)


def flux_phase_table(B: Backend, scene: Scene, params: dict):
    """``(P, 2)`` phase value, with ``c_a`` of the anisotropy, of every pixel's
    ray for light travelling with the sun (``mu``) and against it (``-mu``);
    None for an isotropic medium."""
    ph = scene.medium.phase
    if ph.is_isotropic:
        return None
    _, d = camera_rays(scene.camera)
    w_l = np.asarray(scene.light.direction, np.float64)
    mu, omm, opm = (B.asarray(x) for x in cosine_terms(w_l[None, :], d.reshape(-1, 3)))
    lobe = scaled_phase(ph, params["c_a"])
    return B.xp.stack([phase_eval(lobe, mu, omm, opm), phase_eval(lobe, -mu, opm, omm)], axis=1)


def delta_scaling(g: float):
    """The delta-Eddington split of a phase function with mean cosine ``g``:
    the share ``f = g^2`` scattered into the forward peak (for ``g > 0``),
    which travels on with the direct light, and the mean cosine ``(g - f) /
    (1 - f)`` of the rest."""
    f = max(g, 0.0) ** 2
    return f, (g - f) / (1.0 - f) if f < 1.0 else 0.0


def scaled_medium(sigma_t, albedo, f: float):
    """Extinction and albedo once the forward peak ``f`` of the scattering
    counts as unscattered: ``sigma_t (1 - albedo f)``, ``albedo (1 - f) /
    (1 - albedo f)``."""
    keep = 1.0 - albedo * f
    return sigma_t * keep, albedo * (1.0 - f) / keep


def two_stream_fluxes(B: Backend, F: Frame, channels: int, P: dict, scene: Scene):
    """The direct light, its forward peak and the diffuse fluxes at every slice
    boundary (:class:`TwoStreamLight`). Once the forward peak ``f`` counts as
    unscattered (:func:`scaled_medium`), the light travelling with the sun is
    ``D'``; ``D' - D`` is the peak. Slice ``i`` scatters ``albedo' D'_i alpha'_i``
    into the fluxes, ``c_b (1 - g') / 2`` of it back and the rest on. The eye
    sees ``D'`` through the phase function (single scattering, and the peak's
    repeats of it), so the fluxes hold the rest from the second order on."""
    xp, n = B.xp, F.slicing.s.shape[0]
    f, g = delta_scaling(mean_cosine(scene.medium.phase))
    ds = F.slicing.ds_light
    back = min(max(0.5 * (1.0 - g), 0.0), 1.0) * P["c_b"]
    Q = F.light.res_u * F.light.res_v
    D = xp.ones((Q, channels), dtype=B.dtype, device=B.device)
    Dp = xp.ones((Q, 3), dtype=B.dtype, device=B.device)
    R, T, S_up, S_down, D_all, peak = [], [], [], [], [D], [Dp - D]
    for i in range(n):
        sig_t, alb_t = _slice_medium(B, F, i)
        sig, alb = scaled_medium(sig_t, alb_t, f)
        r, t = layer_terms(xp, sig, alb, ds, 1.0 - g, P)
        alpha = opacity(sig, ds)
        scattered = alb * Dp * alpha
        R.append(r)
        T.append(t)
        S_up.append(scattered * back)
        S_down.append(scattered * (1.0 - back))
        Dp = Dp * (1.0 - alpha)
        D = D * (1.0 - opacity(sig_t, ds))
        D_all.append(D)
        peak.append(Dp - D)
    down, up = solve_two_stream(xp, R, T, S_up, S_down)
    st = lambda a: xp.stack(a, axis=0)  # noqa: E731
    return st(D_all), st(peak), st(down), st(up)
