"""``two_stream`` in Warp (mirrors :mod:`cpu_reference.two_stream`, stage for stage).

One thread per light texel solves the two-stream equations along the
texel's light ray through the slice positions, before the eye sweep
(``two_stream_fluxes_kernel``, kernel versions 1 and 2; version 3 scans the
same steps, ``adding_down`` and ``adding_up``, in :mod:`gpu_warp.two_stream_scan`):
``solve_two_stream`` sweeps with the light and back, each slice a layer of :func:`layer_terms`
in the medium of :func:`scaled_medium` (the forward peak of
:func:`delta_scaling` split off). The eye pass reads the result in
``in_scattered``, with the per-pixel phase of each flux from
``flux_phase_table_kernel``; :class:`TwoStreamLight` is the kernel set.
"""
from .device import init_warp
from .frame import LightTexels
from .geometry import FrameConsts, pixel_cosine_terms, slice_offset
from .kernel_spec import KernelSpec, LightKernels, LightSlots, ModelParams, build_once
from .light_buffer import make_lookup_direct
from .light_models import mean_cosine, model_consts, scaled_phase
from .medium_grid import MediumGrid
from .phase import PhaseParams, phase_eval_terms
from .sampling import bilinear3, make_load_light, make_sample_albedo, sample_sigma, store
from .shading import P_INDIRECT
from .transfer import opacity3
from volgi.registry import register_light_model

wp = init_warp()

#: the largest forward-peak share, and the smallest ``1 - R Rt`` divided by
#: (:data:`cpu_reference.two_stream.PEAK_MAX`, ``MIN_ESCAPE``)
PEAK_MAX = 0.95
MIN_ESCAPE = wp.constant(1.0e-6)


def delta_scaling(g: float):
    """The delta-Eddington split (:func:`cpu_reference.two_stream.delta_scaling`):
    the forward peak ``f = min(max(g, 0)^2, PEAK_MAX)`` and the mean cosine of the rest."""
    f = min(max(g, 0.0) ** 2, PEAK_MAX)
    return f, (g - f) / (1.0 - f)


@wp.kernel(enable_backward=False)
def flux_phase_table_kernel(fcs: wp.array(dtype=FrameConsts), phase: PhaseParams,
                            models: wp.array(dtype=ModelParams),
                            table: wp.array2d(dtype=float)):
    """``(P, 2)`` phase, with ``c_a`` of the anisotropy, of every pixel's ray for
    light with the sun and against it
    (:func:`cpu_reference.two_stream.flux_phase_table`); once per frame."""
    p = wp.tid()
    mu, one_minus_mu, one_plus_mu = pixel_cosine_terms(fcs[0], p)
    lobe = scaled_phase(phase, models[0].c_a)
    table[p, 0] = phase_eval_terms(lobe, mu, one_minus_mu, one_plus_mu)
    table[p, 1] = phase_eval_terms(lobe, -mu, one_plus_mu, one_minus_mu)


@wp.func
def scaled_medium(sig: wp.vec3, albedo: wp.vec3, f: float):
    """Extinction and albedo once the forward peak counts as unscattered:
    ``sigma_t (1 - albedo f)``, ``albedo (1 - f) / (1 - albedo f)``."""
    keep = wp.vec3(1.0) - albedo * f
    return wp.cw_mul(sig, keep), wp.cw_div(albedo * (1.0 - f), keep)


@wp.func
def layer_terms(sigma_t: float, albedo: float, ds: float, one_minus_g: float, c_d: float):
    """Diffuse reflectance and transmittance of one slice in the two-stream
    equations (:func:`cpu_reference.two_stream.layer_terms`), one channel."""
    sigma_s = sigma_t * albedo
    back = 0.5 * c_d * sigma_s * one_minus_g
    absorb = c_d * sigma_t * (1.0 - albedo)
    g1 = absorb + back
    kd = wp.sqrt(wp.max(absorb * ds, 0.0)) * wp.sqrt(wp.max((g1 + back) * ds, 0.0))
    th = ds * (1.0 - kd * kd / 3.0)
    if kd >= 1.0e-4:
        th = ds * wp.tanh(kd) / kd
    e = wp.exp(-kd)
    sech = 2.0 * e / (1.0 + e * e)
    den = 1.0 + g1 * th
    return back * th / den, sech / den


@build_once
def make_two_stream_layer(k: KernelSpec):
    """Build ``two_stream_layer``: slice ``i`` of texel ``q``'s light ray (zero
    medium outside the box): its true and delta-scaled opacity, per channel
    ``R``, ``T`` and the scattering of the light ``Dp`` reaching it
    (``albedo' Dp alpha'``), and the delta-scaled albedo."""
    sample_albedo = make_sample_albedo(k.het_albedo)

    @wp.func
    def two_stream_layer(fc: FrameConsts, mp: ModelParams, sigma: k.sigma_type,
                         medium: MediumGrid, tex: LightTexels, q: int, i: int, Dp: wp.vec3):
        rng = tex.slice_range[q]
        sig = wp.vec3(0.0)
        alb = wp.vec3(0.0)
        if i >= rng[0] and i <= rng[1]:
            g = tex.g0[q] + float(slice_offset(fc, i)) * tex.gs[q]
            s0 = sample_sigma(sigma, g[0], g[1], g[2])
            sig = wp.vec3(s0)
            if wp.static(k.chromatic):
                sig = s0 * fc.extinction
            alb = sample_albedo(medium.albedo, fc.albedo_const, g)
        sig_p, alb_p = scaled_medium(sig, alb, mp.peak)
        ds = fc.ds_light
        R = wp.vec3(0.0)
        T = wp.vec3(0.0)
        for c in range(3):
            r, t = layer_terms(sig_p[c], alb_p[c], ds, mp.one_minus_g_rest, mp.c_d)
            R[c] = r
            T[c] = t
        alpha_p = opacity3(sig_p * ds)
        scattered = wp.cw_mul(wp.cw_mul(alb_p, Dp), alpha_p)
        return opacity3(sig * ds), alpha_p, R, T, scattered, alb_p

    return two_stream_layer


@wp.func
def adding_down(U: wp.vec3, Rt: wp.vec3, R: wp.vec3, T: wp.vec3, sc: wp.vec3, back: float):
    """One slice of the sweep with the light: the flux ``U`` crossing the next
    boundary with nothing coming back, and the reflectance ``Rt`` of the
    layers above it (the slice scatters ``sc``, ``back`` of it towards the light)."""
    U2 = wp.vec3(0.0)
    Rt2 = wp.vec3(0.0)
    for c in range(3):
        inv = 1.0 / wp.max(1.0 - R[c] * Rt[c], MIN_ESCAPE)
        U2[c] = T[c] * (U[c] + sc[c] * (1.0 - back) + Rt[c] * (sc[c] * back)) * inv
        Rt2[c] = R[c] + T[c] * T[c] * Rt[c] * inv
    return U2, Rt2


@wp.func
def adding_up(I: wp.array3d(dtype=float), q: int, i: int, up0: int, F_up: wp.vec3,
              R: wp.vec3, T: wp.vec3, sc: wp.vec3, back: float):
    """One slice of the sweep against the light: ``F-`` at slice ``i``'s top
    from ``F_up`` at its bottom; slot ``i`` of the two flux runs (``U``,
    ``Rt`` of the first sweep) becomes ``F+ = U + Rt F-`` and ``F-``."""
    F = wp.vec3(0.0)
    for c in range(3):
        Ui = I[i, q, c]
        Rti = I[up0 + i, q, c]
        inv = 1.0 / wp.max(1.0 - R[c] * Rti, MIN_ESCAPE)
        F[c] = (T[c] * F_up[c] + R[c] * (Ui + sc[c] * (1.0 - back)) + sc[c] * back) * inv
        I[i, q, c] = Ui + Rti * F[c]
        I[up0 + i, q, c] = F[c]
    return F


@build_once
def make_solve_two_stream(k: KernelSpec):
    """Build ``solve_two_stream`` (:func:`cpu_reference.two_stream.solve_two_stream`
    with the sources of ``two_stream_fluxes``) for one texel's light ray.
    ``D``: the direct light of every slot; ``I``: three runs of ``N + 1``
    slots, the flux with the light, the flux against it, the forward peak.
    The sweep with the light leaves ``U`` and ``Rt`` in the two flux slots;
    the sweep against it reads them back and overwrites them with the fluxes
    (recomputing each slice's ``R``, ``T`` and sources), so it needs no
    scratch memory."""
    LDT, CH = k.light_dtype, k.light_channels
    layer = make_two_stream_layer(k)
    load_light, load_light3 = make_load_light(CH), make_load_light(3)

    @wp.func
    def solve_two_stream(fc: FrameConsts, mp: ModelParams, sigma: k.sigma_type,
                         medium: MediumGrid, tex: LightTexels, q: int,
                         D: wp.array3d(dtype=LDT), I: wp.array3d(dtype=LDT)):
        n = D.shape[0] - 1
        up0 = n + 1
        pk0 = 2 * (n + 1)
        Dv = wp.vec3(1.0)
        Dp = wp.vec3(1.0)
        U = wp.vec3(0.0)
        Rt = wp.vec3(0.0)
        for i in range(n + 1):
            for c in range(3):
                store(I, i, q, c, U[c])
                store(I, up0 + i, q, c, Rt[c])
                store(I, pk0 + i, q, c, Dp[c] - Dv[c])
            for c in range(wp.static(CH)):
                store(D, i, q, c, Dv[c])
            if i < n:
                alpha, alpha_p, R, T, sc, alb_p = layer(fc, mp, sigma, medium, tex, q, i, Dp)
                U, Rt = adding_down(U, Rt, R, T, sc, mp.back)
                Dp = wp.cw_mul(Dp, wp.vec3(1.0) - alpha_p)
                Dv = wp.cw_mul(Dv, wp.vec3(1.0) - alpha)
        for c in range(3):
            store(I, up0 + n, q, c, 0.0)       # nothing comes back from beyond the last slice
        F_up = wp.vec3(0.0)
        for j in range(n):
            i = n - 1 - j
            Dpi = load_light3(I, pk0 + i, q)
            Dvi = load_light(D, i, q)
            alpha, alpha_p, R, T, sc, alb_p = layer(fc, mp, sigma, medium, tex, q, i,
                                                    Dpi + Dvi)
            F_up = adding_up(I, q, i, up0, F_up, R, T, sc, mp.back)

    return solve_two_stream


@build_once
def make_two_stream_fluxes_kernel(k: KernelSpec):
    """Build ``two_stream_fluxes_kernel``: one thread per texel solves its light
    ray (:func:`cpu_reference.two_stream.two_stream_fluxes`)."""
    LDT = k.light_dtype
    solve_two_stream = make_solve_two_stream(k)

    @wp.kernel(enable_backward=False, module="unique")
    def two_stream_fluxes_kernel(fcs: wp.array(dtype=FrameConsts), sigma: k.sigma_type,
                                 medium: MediumGrid, tex: LightTexels,
                                 D: wp.array3d(dtype=LDT), I: wp.array3d(dtype=LDT),
                                 models: wp.array(dtype=ModelParams)):
        q = wp.tid()
        solve_two_stream(fcs[0], models[0], sigma, medium, tex, q, D, I)

    return two_stream_fluxes_kernel


@build_once
def make_in_scattered(k: KernelSpec):
    """Build ``in_scattered`` of ``two_stream``: ``p (D + peak) + 2 gain (p_d(mu)
    F+ + p_d(-mu) F-)`` (:meth:`cpu_reference.two_stream.TwoStreamLight.in_scattered`;
    the arguments of :func:`gpu_warp.light_buffer.make_in_scattered`). ``I``
    holds three runs of ``N + 1`` slots: ``F+``, ``F-`` and the forward peak."""
    LDT = k.light_dtype

    @wp.func
    def in_scattered(fc: FrameConsts, mp: ModelParams, D: wp.array3d(dtype=LDT),
                     I: wp.array3d(dtype=LDT), slot: int, i: int, tu: float, tv: float,
                     L_direct: wp.vec3, albedo: wp.vec3, p_phase: float,
                     phase_table: wp.array2d(dtype=float), p: int,
                     tap_lookup: wp.array3d(dtype=float), g: wp.vec3,
                     volume: wp.array3d(dtype=wp.vec3)):
        n1 = I.shape[0] // 3
        ru, rv = fc.light.res_u, fc.light.res_v
        peak = bilinear3(I, 2 * n1 + slot, ru, rv, tu, tv)
        down = bilinear3(I, slot, ru, rv, tu, tv)
        up = bilinear3(I, n1 + slot, ru, rv, tu, tv)
        diffuse = P_INDIRECT * (down + up)
        if wp.static(k.anisotropic):
            diffuse = phase_table[p, 0] * down + phase_table[p, 1] * up
        return p_phase * (L_direct + peak) + (2.0 * mp.gain) * diffuse

    return in_scattered


@register_light_model("warp", "two_stream")
class TwoStreamLight(LightKernels):
    """``two_stream`` (:class:`cpu_reference.two_stream.TwoStreamLight`): every
    slot solved before the first slice, one thread per texel; no light pass
    per slice."""

    name = "two_stream"
    # the flux slots carry the solve's U and Rt between its sweeps: rounded to
    # float16, 1 - R Rt is another number on the way back
    half_ok = False
    solved_whole = True
    direct = staticmethod(make_lookup_direct)
    in_scattered = staticmethod(make_in_scattered)
    next_slice = None                 # solved whole by initial_light
    sweep = light_step = indirect_step = None

    @staticmethod
    def whole_scan(rd, chunk=None):
        """Kernel version 3: the solve as chunked scans (:mod:`gpu_warp.two_stream_scan`,
        which builds on this file's stages)."""
        from .two_stream_scan import TwoStreamScan
        return TwoStreamScan(rd, chunk)

    @classmethod
    def slots(cls, k: KernelSpec, n: int, version: int, shape: tuple) -> LightSlots:
        """Every slice's slot whatever the version: the direct light, and three
        runs of ``N + 1`` for the two fluxes and the forward peak."""
        return LightSlots("light_buffer", n + 1, 3 * (n + 1), 2 if k.anisotropic else 0,
                          traced_indirect=False)

    @staticmethod
    def slice_slots(i: int, version: int):
        return i, i + 1

    @classmethod
    def initial_light(cls, rd) -> None:
        """Every slot of the light volume at once: one thread per texel solves
        its whole light ray (:meth:`cpu_reference.two_stream.TwoStreamLight.initial_light`)."""
        wp.launch(make_two_stream_fluxes_kernel(rd.spec), dim=rd.Q, device=rd.device,
                  inputs=[rd.fcs, rd.sigma, rd.grid, rd.texels, rd.D, rd.I, rd.models])

    @staticmethod
    def consts(method: str, params, phase) -> ModelParams:
        """The coefficients, the delta scaling's forward peak, the rest's
        ``1 - g'`` and the back-scattered share."""
        m = model_consts(method, params, phase)
        f, g_rest = delta_scaling(mean_cosine(phase))
        m.peak, m.one_minus_g_rest = f, 1.0 - g_rest
        m.back = min(max(0.5 * (1.0 - g_rest), 0.0), 1.0) * float(params["c_b"])
        return m

    @staticmethod
    def phase_table(rd) -> None:
        wp.launch(flux_phase_table_kernel, dim=rd.P, device=rd.device,
                  inputs=[rd.fcs, rd.phase, rd.models, rd.phase_table])

    @staticmethod
    def light_cost(rd, version: int, lb: int):
        """D, the peak and two fluxes per slot, written and read once; the
        fluxes' slots also carry U and Rt between the solve's two sweeps (one
        more write and read); one launch. Version 3's scan
        (:class:`gpu_warp.two_stream_scan.TwoStreamScan`) moves the same slots
        and, with more than one chunk, its chunk totals (written and read once);
        its launches."""
        if not rd.spec.light:
            return 0, 0
        base = rd.Q * (rd.CH + 9 + 6) * lb * (rd.n + 1) * 2
        scan = rd.light_pass.scan if version == 3 and rd.light_pass is not None else None
        if scan is None:
            return base, 1
        return base + scan.totals_bytes(), scan.launches
