"""``two_stream``: two diffuse fluxes along each light ray, one travelling
with the light and one against it (``docs/ALGORITHM.md`` section 4a).

The light-buffer models of :mod:`cpu_reference.light_models` sweep only with
the light, so light scattered back towards it is lost to them. Here every
light texel's ray, through the slice positions, is a stack of homogeneous
layers (one per slice) for the two-stream equations, solved before the first
slice by the adding method (:func:`solve_two_stream`): a sweep with the light
and one against it. The phase function's forward peak is split off first
(delta-Eddington, :func:`delta_scaling`). The light state
(:class:`TwoStreamLight`) then only reads the solution slice by slice.
Stages, and their twins in ``gpu_warp/two_stream.py``: the light model
:class:`TwoStreamLight` (the kernel set ``TwoStreamLight``, whose
``initial_light`` launches the solve), :func:`two_stream_fluxes`
(``two_stream_fluxes_kernel``, one thread per texel), :func:`solve_two_stream`,
:func:`layer_terms`, :func:`scaled_medium` (``wp.func`` of the same names),
:func:`delta_scaling` (host, same name), :func:`flux_phase_table`
(``flux_phase_table_kernel``).
"""
from __future__ import annotations

from dataclasses import dataclass, replace

from volgi.constants import P_INDIRECT
from volgi.scene import Scene

from .backend import Backend
from .frame import Frame
from .light_buffer import LightState, _light_channels
from .light_models import _active, _pixel_cosines, mean_cosine, scaled_phase
from .phase import phase_eval
from .sampling import bilinear, sample_albedo, trilinear
from .transfer import opacity
from volgi.registry import register_light_model


#: the largest forward-peak share (g = 0.975): with albedo 1 the scaled
#: medium divides by 1 - f
PEAK_MAX = 0.95
#: the smallest 1 - R Rt the adding method divides by
MIN_ESCAPE = 1e-6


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
    absorb = P["c_d"] * sigma_t * (1.0 - albedo)               # g1 - g2, no cancellation
    g1 = absorb + back
    # k ds = sqrt(absorb ds) sqrt((g1 + g2) ds): no square of an extinction (1e30
    # squared overflows float32)
    kd = _sqrt0(xp, absorb * ds) * _sqrt0(xp, (g1 + back) * ds)
    small = kd < 1e-4
    kd_safe = xp.where(small, xp.ones_like(kd), kd)
    kd_small = xp.where(small, kd, xp.zeros_like(kd))   # where() evaluates both: no (1e30)^2
    th = ds * xp.where(small, 1.0 - kd_small * kd_small / 3.0, xp.tanh(kd) / kd_safe)
    e = xp.exp(-kd)
    sech = 2.0 * e / (1.0 + e * e)
    den = 1.0 + g1 * th
    return back * th / den, sech / den


def _sqrt0(xp, x):
    """``sqrt(x)`` with a zero derivative at 0 (autograd's would be infinite)."""
    pos = x > 0.0
    return xp.where(pos, xp.sqrt(xp.where(pos, x, xp.ones_like(x))), xp.zeros_like(x))


def solve_two_stream(xp, R, T, S_up, S_down):
    """Diffuse fluxes at every slice boundary of a stack of layers lit from
    above (the adding method): ``F+_{i+1} = T_i (F+_i + S_down_i) + R_i F-_{i+1}``,
    ``F-_i = T_i F-_{i+1} + R_i (F+_i + S_down_i) + S_up_i``, with no diffuse
    light entering at either end. Layer ``i``'s sources sit on its top face,
    where the direct light enters it: what it scatters on must still cross the
    layer (a thick slice reflects most of it back, as the converged stack
    does), and light scattered between two thick white layers cannot be
    trapped between them (the direct light reaching there is already spent).
    A sweep with the light keeps the reflectance ``Rt`` of the layers above
    each boundary and the flux ``U`` that would cross it with nothing coming
    back; a sweep against it fills in ``F-`` and ``F+ = U + Rt F-``. Lists of
    ``N`` arrays in; lists of ``N + 1`` ``F+`` and ``F-`` out."""
    n = len(R)
    U, Rt = [xp.zeros_like(R[0])], [xp.zeros_like(R[0])]
    inv = []
    for i in range(n):
        # two layers that reflect all (albedo 1, optically huge) meet only where
        # no light gets through (T = 0): the cap keeps 0 * inf out
        inv.append(1.0 / xp.clip(1.0 - R[i] * Rt[i], MIN_ESCAPE, None))
        U.append(T[i] * (U[i] + S_down[i] + Rt[i] * S_up[i]) * inv[i])
        Rt.append(R[i] + T[i] * T[i] * Rt[i] * inv[i])
    F_up = xp.zeros_like(R[0])
    down, up = [U[n]], [F_up]
    for i in range(n - 1, -1, -1):
        F_up = (T[i] * F_up + R[i] * (U[i] + S_down[i]) + S_up[i]) * inv[i]
        down.append(U[i] + Rt[i] * F_up)
        up.append(F_up)
    return down[::-1], up[::-1]


@dataclass(frozen=True)
@register_light_model("cpu", "two_stream")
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

    @classmethod
    def initial_light(cls, B: Backend, F: Frame, features, params: dict, scene: Scene):
        """The light state before the first slice, solved whole (every slice
        boundary of every light ray: :func:`two_stream_fluxes`)."""
        D_all, peak, down, up = two_stream_fluxes(B, F, _light_channels(F), params, scene)
        return cls(D_all[0], D_all, peak, down, up, flux_phase_table(B, scene, params), params)

    direct = LightState.direct
    modelled = staticmethod(LightState.modelled)

    def slots(self) -> dict:
        return {"light_buffer": self.D}

    def in_scattered(self, B: Backend, F: Frame, i: int, idx, g, tu, tv, L_direct, albedo, p,
                     scene: Scene):
        """``p (D + peak) + 2 gain (p_d(mu) F+ + p_d(-mu) F-)``: a hemisphere of
        radiance ``L`` carries flux ``pi L``, so a flux's in-scattering is twice
        the flux times the phase (``1 / (4 pi)`` when isotropic); ``p_d``
        keeps ``c_a`` of the phase function's anisotropy (``p_a`` in ``docs/ALGORITHM.md``)."""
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
    mu, omm, opm = _pixel_cosines(B, scene)
    lobe = scaled_phase(ph, params["c_a"])
    return B.xp.stack([phase_eval(lobe, mu, omm, opm), phase_eval(lobe, -mu, opm, omm)], axis=1)


def delta_scaling(g: float):
    """The delta-Eddington split of a phase function with mean cosine ``g``:
    the share ``f = g^2`` scattered into the forward peak (for ``g > 0``, at
    most :data:`PEAK_MAX`),
    which travels on with the direct light, and the mean cosine ``(g - f) /
    (1 - f)`` of the rest."""
    f = min(max(g, 0.0) ** 2, PEAK_MAX)
    return f, (g - f) / (1.0 - f)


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
