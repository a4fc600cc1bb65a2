"""Fast multiple-scattering models on the light buffer, in Warp (mirrors
:mod:`cpu_reference.light_models`, stage for stage).

Each of the reference's light states has a kernel set of the same name here
(:class:`OctaveLight`, :class:`ScatteredLight`; the interface and its defaults:
:class:`gpu_warp.kernel_spec.LightKernels`), whose stages (``direct``,
``in_scattered``, ``next_slice``, ...) are built for a
:class:`gpu_warp.kernel_spec.KernelSpec`. ``octaves``' eye pass reads the
per-pixel phase of each octave from ``octave_phase_table_kernel``.

The continuous coefficients (:data:`volgi.models.PARAMS`) are run-time values
in a one-element :class:`gpu_warp.kernel_spec.ModelParams` array, written per
frame by :func:`model_consts`: a new coefficient set does not recompile, and a
captured CUDA graph reads the new values. The octave count is a build-time
constant. Every stage function is differentiable (``wp.Tape`` through a kernel
built with ``enable_backward=True``; the renderers' kernels are built without).

``octaves`` (Wrenninge et al. 2013)::

    in_scattered = sum_k b^k albedo^(q k) p(mu; g c^k) exp(-a^k tau)

``multiple_ec``::

    I_{i+1} = blur_r(I_i) exp(-(sigma_a + c_s sigma_s (1 - g)) ds) + gain albedo D_i alpha_i

with the per-texel blur radius ``r = c_r min(sqrt(2 ds / (3 sigma_s (1 - g))), ds)``.
"""
import functools
import math
from dataclasses import replace
from typing import Any

import numpy as np

from volgi.models import PARAMS, model_params
from volgi.scene import PhaseSpec

from .device import init_warp
from .frame import LightTexels
from .geometry import FrameConsts, pixel_cosine_terms, slice_offset
from .kernel_spec import (MAX_COEFFICIENTS, KernelSpec, LightKernels, LightSlots, ModelParams,
                          build_once, coef_vec)
from .light_buffer import (draw_slice_light_view_direct, make_blur_light_buffer,
                           make_lookup_direct, make_product_step, make_tap_rotation,
                           make_tile_blur)
from .medium_grid import MediumGrid
from .phase import PhaseParams, eval_phase_warp, lobe_shape64, phase_eval_terms
from .sampling import bilinear3, make_load_light, make_sample_albedo, sample_sigma, store
from .shading import P_INDIRECT
from .transfer import make_slice_opacity
from volgi.registry import register_light_model

wp = init_warp()

#: Gauss-Legendre nodes for the mean cosine of a lobe with no closed form
MEAN_COSINE_NODES = 1024


@functools.lru_cache(maxsize=64)
def mean_cosine(spec: PhaseSpec) -> float:
    """The phase function's mean cosine ``g`` (exact for isotropic, HG,
    Cornette-Shanks and their mixtures, else Gauss-Legendre quadrature of Warp's
    own ``phase_eval``, clamped to [-1, 1]),
    for the similarity relation."""
    closed = spec.mean_cosine_closed_form
    if closed is not None:
        return closed
    if spec.type == "mix":
        w = float(spec.weight)
        return w * mean_cosine(spec.a) + (1.0 - w) * mean_cosine(spec.b)
    mu, weights = np.polynomial.legendre.leggauss(MEAN_COSINE_NODES)
    p = eval_phase_warp(spec, mu).astype(np.float64)
    # a lobe narrower than the nodes resolve must still give a mean cosine
    return max(-1.0, min(1.0, float(2.0 * math.pi * np.sum(weights * mu * p))))


def model_consts(method: str, params, phase: PhaseSpec) -> ModelParams:
    """The :class:`ModelParams` of ``method`` with ``params`` over the shipped
    defaults (:func:`volgi.models.model_params`): ``coef`` in table order, and
    the named fields of the models here."""
    P, m = model_params(method, params), ModelParams()
    names = [p.name for p in PARAMS[method]]
    if len(names) > MAX_COEFFICIENTS:
        raise ValueError(f"params: {method} has {len(names)} coefficients, ModelParams.coef "
                         f"holds {MAX_COEFFICIENTS}")
    m.coef = coef_vec(*([float(P[n]) for n in names] + [0.0] * (MAX_COEFFICIENTS - len(names))))
    for name in ("a", "b", "q", "gain", "c_s", "c_r", "c_d"):
        if name in P:
            setattr(m, name, float(P[name]))
    for name in ("c", "c_a"):
        if name in P:
            setattr(m, name, float(P[name]))
    m.one_minus_g = 1.0 - mean_cosine(phase)
    return m


# --- octaves: phase per octave, the sum at lookup ---------------------------------

@wp.func
def scaled_phase(p: PhaseParams, factor: wp.float64):
    """``p`` with every lobe's ``g`` times ``factor`` (octave anisotropy),
    the lobes re-formed in float64 (:func:`gpu_warp.phase.lobe_shape64`)."""
    s = PhaseParams()
    s.type_a = p.type_a
    s.type_b = p.type_b
    s.weight = p.weight
    s.g_a = p.g_a * factor
    s.g_b = p.g_b * factor
    s.shape_a = lobe_shape64(p.type_a, s.g_a)
    s.shape_b = lobe_shape64(p.type_b, s.g_b)
    return s


@wp.func
def octave_phase(p: PhaseParams, c: wp.float64, k: int, mu: float, one_minus_mu: float,
                 one_plus_mu: float):
    """Phase value of octave ``k``: ``p(mu; g c^k)``."""
    factor = wp.float64(1.0)
    if k > 0:
        factor = wp.pow(c, wp.float64(k))
    return phase_eval_terms(scaled_phase(p, factor), mu, one_minus_mu, one_plus_mu)


@wp.kernel(enable_backward=False)
def octave_phase_table_kernel(fcs: wp.array(dtype=FrameConsts), phase: PhaseParams,
                              models: wp.array(dtype=ModelParams),
                              table: wp.array2d(dtype=float)):
    """``(P, N)`` phase value of every pixel's ray in every octave
    (:func:`cpu_reference.light_models.octave_phase_table`); once per frame."""
    p, k = wp.tid()
    mu, one_minus_mu, one_plus_mu = pixel_cosine_terms(fcs[0], p)
    table[p, k] = octave_phase(phase, models[0].c, k, mu, one_minus_mu, one_plus_mu)


@wp.func
def octave_term(k: int, tau: wp.vec3, albedo: wp.vec3, a: float, b: float, q: float,
                p_k: float):
    """Octave ``k`` of the sum at lookup: ``b^k albedo^(q k) p_k exp(-a^k tau)``
    per channel (the reference's order of operations)."""
    if k == 0:
        return wp.vec3(p_k * wp.exp(-tau[0]), p_k * wp.exp(-tau[1]), p_k * wp.exp(-tau[2]))
    kf = float(k)
    bk = wp.pow(b, kf)
    ak = wp.pow(a, kf)
    out = wp.vec3(0.0)
    for c in range(3):
        w = bk * wp.pow(albedo[c], q * kf)
        out[c] = w * p_k * wp.exp(-ak * tau[c])
    return out


@build_once
def make_octave_direct(k: KernelSpec):
    """Build ``direct`` of ``octaves``: ``exp(-tau)`` of the optical depth at
    an eye sample (:meth:`cpu_reference.light_models.OctaveLight.direct`)."""
    LDT = k.light_dtype
    lookup_direct = make_lookup_direct(k)

    @wp.func
    def direct(fc: FrameConsts, D: wp.array3d(dtype=LDT), slot: int, t: float, tu: float,
               tv: float, dot_wl: wp.vec2):
        L = lookup_direct(fc, D, slot, t, tu, tv, dot_wl)
        return wp.vec3(wp.exp(-L[0]), wp.exp(-L[1]), wp.exp(-L[2]))

    return direct


@build_once
def make_octave_in_scattered(k: KernelSpec):
    """Build ``in_scattered`` of ``octaves``: the octave sum at lookup
    (:meth:`cpu_reference.light_models.OctaveLight.in_scattered`; the
    arguments of :func:`gpu_warp.light_buffer.make_in_scattered`)."""
    LDT, N = k.light_dtype, k.octaves
    lookup_direct = make_lookup_direct(k)

    @wp.func
    def in_scattered(fc: FrameConsts, mp: ModelParams, D: wp.array3d(dtype=LDT),
                     I: wp.array3d(dtype=LDT), slot: int, i: int, tu: float, tv: float,
                     L_direct: wp.vec3, albedo: wp.vec3, p_phase: float,
                     phase_table: wp.array2d(dtype=float), p: int,
                     tap_lookup: wp.array3d(dtype=float), g: wp.vec3,
                     volume: wp.array3d(dtype=wp.vec3)):
        tau = lookup_direct(fc, D, slot, 0.0, tu, tv, wp.vec2(0.0))
        acc = wp.vec3(0.0)
        for j in range(wp.static(N)):
            p_k = P_INDIRECT
            if wp.static(k.anisotropic):
                p_k = phase_table[p, j]
            acc = acc + octave_term(j, tau, albedo, mp.a, mp.b, mp.q, p_k)
        return acc

    return in_scattered


@build_once
def make_scattered_in_scattered(k: KernelSpec):
    """Build ``in_scattered`` of ``multiple_ec``: ``p L_direct + P_INDIRECT I``
    (:meth:`cpu_reference.light_models.ScatteredLight.in_scattered`)."""
    LDT = k.light_dtype

    @wp.func
    def in_scattered(fc: FrameConsts, mp: ModelParams, D: wp.array3d(dtype=LDT),
                     I: wp.array3d(dtype=LDT), slot: int, i: int, tu: float, tv: float,
                     L_direct: wp.vec3, albedo: wp.vec3, p_phase: float,
                     phase_table: wp.array2d(dtype=float), p: int,
                     tap_lookup: wp.array3d(dtype=float), g: wp.vec3,
                     volume: wp.array3d(dtype=wp.vec3)):
        s_vol = p_phase * L_direct
        return s_vol + P_INDIRECT * bilinear3(I, slot, fc.light.res_u, fc.light.res_v, tu, tv)

    return in_scattered


# --- the light pass -----------------------------------------------------------------

@build_once
def make_next_optical_depth(chromatic: bool):
    """Build ``next_optical_depth`` for achromatic or chromatic extinction."""

    @wp.func
    def next_optical_depth(tau: wp.vec3, sigma_t: float, extinction: wp.vec3, ds: float):
        """``tau_{i+1} = tau_i + sigma_t ds`` (per channel with chromatic extinction)."""
        if wp.static(chromatic):
            return tau + (sigma_t * extinction) * ds
        return tau + wp.vec3(sigma_t * ds)

    return next_optical_depth


@wp.func
def scatter_terms(fc: FrameConsts, sig: wp.vec3, albedo: wp.vec3, c_s: float, c_r: float,
                  one_minus_g: float):
    """Per-texel terms of ``scatter_light``: the blur radius in texels (``c_r``
    diffusion lengths of one slice, at most the slice's own path length) and
    the attenuation ``exp(-(sigma_a + c_s sigma_s (1 - g)) ds)``."""
    ds = fc.ds_light
    sigma_s = wp.cw_mul(sig, albedo)
    loss = (sig - sigma_s) + (c_s * sigma_s) * one_minus_g
    reduced = wp.max((sigma_s[0] + sigma_s[1] + sigma_s[2]) / 3.0 * one_minus_g, 1.0e-6)
    r_world = wp.min(wp.sqrt(2.0 * ds / (3.0 * reduced)), ds) * c_r
    r_tex = r_world / float(wp.min(fc.light.du, fc.light.dv))
    att = wp.vec3(wp.exp(-loss[0] * ds), wp.exp(-loss[1] * ds), wp.exp(-loss[2] * ds))
    return r_tex, att


@build_once
def make_scatter_light(k: KernelSpec):
    """Build ``scatter_light`` (:func:`cpu_reference.light_models.scatter_light`)."""
    LDT = k.light_dtype
    blur_light_buffer = make_blur_light_buffer(k.n_taps, k.blue_noise)
    tap_rotation = make_tap_rotation(k.blue_noise)

    @wp.func
    def scatter_light(fc: FrameConsts, I: wp.array3d(dtype=LDT), src: int, q: int, i: int,
                      sig: wp.vec3, albedo: wp.vec3, removed: wp.vec3, gain: float, c_s: float,
                      c_r: float, one_minus_g: float, tap_prop: wp.array3d(dtype=float)):
        """Scattered light of texel ``q`` after slice ``i``: slot ``src`` blurred
        over the diffusion radius, attenuated by ``sigma_a + c_s sigma_s (1 - g)``,
        plus ``gain albedo`` times the ``removed`` direct light. ``sig``:
        ``sigma_t`` per channel; ``tap_prop``: the unit tap pattern per slice."""
        r_tex, att = scatter_terms(fc, sig, albedo, c_s, c_r, one_minus_g)
        b = q // fc.light.res_u
        a = q - b * fc.light.res_u
        cos_r, sin_r = tap_rotation(a, b, i)
        blurred = blur_light_buffer(I, src, fc.light.res_u, fc.light.res_v, float(a), float(b),
                                    tap_prop, i, cos_r, sin_r, r_tex)
        return wp.cw_mul(blurred, att) + wp.cw_mul(gain * albedo, removed)

    return scatter_light


@build_once
def make_octave_next_slice_kernel(k: KernelSpec):
    """Build ``next_slice_kernel`` of ``octaves``, the light pass of one slice
    (:meth:`cpu_reference.light_models.OctaveLight.next_slice`)."""
    LDT, CH = k.light_dtype, k.light_channels
    next_optical_depth = make_next_optical_depth(k.chromatic)
    load_light = make_load_light(CH)

    @wp.kernel(enable_backward=False, module="unique")
    def next_slice_kernel(fcs: wp.array(dtype=FrameConsts), slice_i: int, src: int, dst: int,
                          sigma: k.sigma_type, medium: MediumGrid, tex: LightTexels,
                          D: wp.array3d(dtype=LDT), I: wp.array3d(dtype=LDT),
                          tap_prop: wp.array3d(dtype=float), models: wp.array(dtype=ModelParams)):
        """``tau_{i+1} = tau_i + sigma_t ds``: reads slot ``src``, writes slot ``dst``."""
        q = wp.tid()
        rng = tex.slice_range[q]
        Dv = load_light(D, src, q)
        Dn = Dv
        if slice_i >= rng[0] and slice_i <= rng[1]:
            fc = fcs[0]
            g = tex.g0[q] + float(slice_offset(fc, slice_i)) * tex.gs[q]
            Dn = next_optical_depth(Dv, sample_sigma(sigma, g[0], g[1], g[2]), fc.extinction,
                                    fc.ds_light)
        for c in range(wp.static(CH)):
            store(D, dst, q, c, Dn[c])

    return next_slice_kernel


@build_once
def make_scattered_next_slice_kernel(k: KernelSpec):
    """Build ``next_slice_kernel`` of ``multiple_ec``, the light pass of one
    slice (:meth:`cpu_reference.light_models.ScatteredLight.next_slice`)."""
    LDT, CH = k.light_dtype, k.light_channels
    slice_opacity = make_slice_opacity(k.chromatic)
    sample_albedo = make_sample_albedo(k.het_albedo)
    scatter_light = make_scatter_light(k)
    load_light, load_light3 = make_load_light(CH), make_load_light(3)

    @wp.kernel(enable_backward=False, module="unique")
    def next_slice_kernel(fcs: wp.array(dtype=FrameConsts), slice_i: int, src: int, dst: int,
                          sigma: k.sigma_type, medium: MediumGrid, tex: LightTexels,
                          D: wp.array3d(dtype=LDT), I: wp.array3d(dtype=LDT),
                          tap_prop: wp.array3d(dtype=float), models: wp.array(dtype=ModelParams)):
        """``D (1 - alpha)`` and ``scatter_light``: reads slot ``src``, writes slot ``dst``."""
        q = wp.tid()
        rng = tex.slice_range[q]
        Dv = load_light(D, src, q)
        Dn = Dv
        Iv = load_light3(I, src, q)
        if slice_i >= rng[0] and slice_i <= rng[1]:
            fc = fcs[0]
            g = tex.g0[q] + float(slice_offset(fc, slice_i)) * tex.gs[q]
            sig = sample_sigma(sigma, g[0], g[1], g[2])
            mp = models[0]
            alpha = slice_opacity(sig, fc.ds_light, fc.extinction)
            sig3 = wp.vec3(sig)
            if wp.static(k.chromatic):
                sig3 = sig * fc.extinction
            Dn = draw_slice_light_view_direct(Dv, alpha)
            Iv = scatter_light(fc, I, src, q, slice_i, sig3,
                               sample_albedo(medium.albedo, fc.albedo_const, g),
                               wp.cw_mul(Dv, alpha), mp.gain, mp.c_s, mp.c_r, mp.one_minus_g,
                               tap_prop)
        for c in range(wp.static(CH)):
            store(D, dst, q, c, Dn[c])
        for c in range(3):
            store(I, dst, q, c, Iv[c])

    return next_slice_kernel


@build_once
def make_octave_step(k: KernelSpec):
    """Build ``light_step``, ``light_identity`` and ``light_combine`` of the
    optical depth: ``tau + sigma_t ds``, 0, a sum (the monoid of
    :mod:`gpu_warp.light_scan`; a product for the others:
    :func:`gpu_warp.light_buffer.make_product_step`)."""
    next_optical_depth = make_next_optical_depth(k.chromatic)

    @wp.func
    def light_step(fc: FrameConsts, L: wp.vec3, sigma_t: float):
        return next_optical_depth(L, sigma_t, fc.extinction, fc.ds_light)

    @wp.func
    def light_identity():
        return wp.vec3(0.0)

    @wp.func
    def light_combine(a: wp.vec3, b: wp.vec3):
        return a + b

    return light_step, light_identity, light_combine


@build_once
def make_scattered_indirect_step(k: KernelSpec):
    """Build ``indirect_step`` of ``multiple_ec`` for the fused indirect pass
    of :mod:`gpu_warp.light_fused` (``scatter_light`` reading the block's tile;
    Kniss's: :func:`gpu_warp.light_buffer.make_indirect_step`)."""
    LDT = k.light_dtype
    load_light = make_load_light(k.light_channels)
    slice_opacity = make_slice_opacity(k.chromatic)
    sample_albedo = make_sample_albedo(k.het_albedo)
    tile_blur = make_tile_blur(k.n_taps, k.blue_noise)
    tap_rotation = make_tap_rotation(k.blue_noise)

    @wp.func
    def indirect_step(fc: FrameConsts, mp: ModelParams, t: Any, src: int, ox: int, oy: int,
                      W: int, a: int, b: int, i: int, sigma: k.sigma_type, medium: MediumGrid,
                      tex: LightTexels, D: wp.array3d(dtype=LDT),
                      tap_prop: wp.array3d(dtype=float)):
        res_u = fc.light.res_u
        res_v = fc.light.res_v
        q = b * res_u + a
        rng = tex.slice_range[q]
        old = wp.tile_extract(t, src + (b - oy) * W + (a - ox))
        if i < rng[0] or i > rng[1]:
            return old                                  # outside the box: unchanged
        g = tex.g0[q] + float(slice_offset(fc, i)) * tex.gs[q]
        sig = sample_sigma(sigma, g[0], g[1], g[2])
        albedo = sample_albedo(medium.albedo, fc.albedo_const, g)
        sig3 = wp.vec3(sig)
        if wp.static(k.chromatic):
            sig3 = sig * fc.extinction
        Dv = load_light(D, i, q)
        alpha = slice_opacity(sig, fc.ds_light, fc.extinction)
        r_tex, att = scatter_terms(fc, sig3, albedo, mp.c_s, mp.c_r, mp.one_minus_g)
        cos_r, sin_r = tap_rotation(a, b, i)
        blurred = tile_blur(t, src, ox, oy, W, res_u, res_v, float(a), float(b), tap_prop, i,
                            cos_r, sin_r, r_tex)
        return wp.cw_mul(blurred, att) + wp.cw_mul(mp.gain * albedo, wp.cw_mul(Dv, alpha))

    return indirect_step


@build_once
def make_next_slices_kernel(k: KernelSpec):
    """Build ``next_slices_kernel`` (version 2): the optical depth reaching
    every slice of one texel's light ray, slot ``i`` receiving ``tau_i``."""
    LDT, CH = k.light_dtype, k.light_channels
    next_optical_depth = make_next_optical_depth(k.chromatic)

    @wp.kernel(enable_backward=False, module="unique")
    def next_slices_kernel(fcs: wp.array(dtype=FrameConsts), sigma: k.sigma_type,
                           tex: LightTexels, D: wp.array3d(dtype=LDT)):
        q = wp.tid()
        fc = fcs[0]
        rng = tex.slice_range[q]
        tau = wp.vec3(0.0)
        for i in range(D.shape[0]):
            for c in range(wp.static(CH)):
                store(D, i, q, c, tau[c])
            if i >= rng[0] and i <= rng[1]:
                g = tex.g0[q] + float(slice_offset(fc, i)) * tex.gs[q]
                tau = next_optical_depth(tau, sample_sigma(sigma, g[0], g[1], g[2]),
                                         fc.extinction, fc.ds_light)

    return next_slices_kernel


# --- the kernel sets ------------------------------------------------------------------


@register_light_model("warp", "octaves")
class OctaveLight(LightKernels):
    """``octaves`` (:class:`cpu_reference.light_models.OctaveLight`): the light
    buffer holds the optical depth; every octave's phase per pixel."""

    name = "octaves"
    direct_start = 0.0                # optical depth before the first slice
    direct = staticmethod(make_octave_direct)
    in_scattered = staticmethod(make_octave_in_scattered)
    next_slice = staticmethod(make_octave_next_slice_kernel)
    sweep = staticmethod(make_next_slices_kernel)
    light_step = staticmethod(make_octave_step)
    indirect_step = None              # no indirect buffer

    @staticmethod
    def octaves(params) -> int:
        return int(params["octaves"])

    @classmethod
    def slots(cls, k: KernelSpec, n: int, version: int, shape: tuple) -> LightSlots:
        base = LightKernels.slots(k, n, version, shape)
        return replace(base, direct="optical_depth",
                       phase_columns=k.octaves if k.anisotropic else 0)

    @staticmethod
    def consts(method: str, params, phase) -> ModelParams:
        return model_consts(method, params, phase)

    @staticmethod
    def phase_table(rd) -> None:
        wp.launch(octave_phase_table_kernel, dim=rd.phase_table.shape, device=rd.device,
                  inputs=[rd.fcs, rd.phase, rd.models, rd.phase_table])


@register_light_model("warp", "scattered")
class ScatteredLight(LightKernels):
    """``multiple_ec`` (:class:`cpu_reference.light_models.ScatteredLight`):
    direct light and the light scattered out of it, blurred over a diffusion
    radius per texel while propagating."""

    name = "scattered"
    own_indirect = True
    indirect_start = 0.0              # nothing has scattered yet
    direct = staticmethod(make_lookup_direct)
    in_scattered = staticmethod(make_scattered_in_scattered)
    next_slice = staticmethod(make_scattered_next_slice_kernel)
    sweep = None                      # the indirect buffer needs neighbours
    light_step = staticmethod(make_product_step)
    indirect_step = staticmethod(make_scattered_indirect_step)

    @staticmethod
    def consts(method: str, params, phase) -> ModelParams:
        return model_consts(method, params, phase)

    @staticmethod
    def tap_radius(fc) -> float:
        return 1.0                    # the unit pattern, scaled per texel by its radius

    @staticmethod
    def blur_unit(k: KernelSpec, fc, params) -> float:
        return float(params["c_r"]) * fc.ds_light / min(fc.light.du, fc.light.dv)
