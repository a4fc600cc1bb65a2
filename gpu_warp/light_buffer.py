"""The light buffer in Warp: direct attenuation and the indirect blur of
Kniss et al. 2003 (mirrors :mod:`cpu_reference.light_buffer`, stage for stage).

- :func:`draw_slice_light_view_direct`: ``D (1 - alpha)``;
- :func:`make_blur_light_buffer`: ``blur_light_buffer``, the average of ``K``
  bilinear taps, used while propagating (light pass) and at lookup (eye pass);
- :func:`make_draw_slice_light_view_kernel`: the light pass of one slice,
  one thread per texel, ping-pong between two slots;
- :func:`make_sweep_light_buffer_kernel`: the light pass of every slice for
  one texel's light ray (direct light only: no neighbours needed), writing the
  light reaching each slice into its own slot;
- :func:`make_lookup_direct`, :func:`make_lookup_indirect`: what the eye pass
  reads of the light that reached its slice.

The tap pattern (:func:`volgi.frame.tap_pattern`) and its per-slice rotation
(:func:`volgi.frame.pattern_rotation`) are host functions; :class:`TapTables`
turns them, once per renderer, into a ``(N, K, 2)`` table of texel offsets per
slice, scaled and uploaded each frame (the radius depends on the frame). ``blue_noise`` jitter rotates the
pattern per texel; :func:`blue_noise_rotation` is the same interleaved gradient
noise, evaluated in the kernel in float64.
"""
import math
from typing import Any

import numpy as np

from volgi.frame import pattern_rotation, tap_pattern

from .device import init_warp
from .frame import LightTexels
from .geometry import FrameConsts, slice_offset
from .kernel_spec import KernelSpec, LightKernels, ModelParams, build_once
from .medium_grid import MediumGrid
from .sampling import (bilinear, bilinear3, make_sample_albedo, sample_sigma, store,
                       tile_bilinear3, trilinear_slots)
from .shading import P_INDIRECT
from .transfer import make_slice_opacity, opacity3
from volgi.registry import register_light_model

wp = init_warp()

TWO_PI64 = wp.constant(wp.float64(2.0 * math.pi))


class TapTables:
    """The blur's ``(N, K, 2)`` texel offsets per slice for one renderer
    (jitter, slices and taps fixed): the rotated unit pattern is made once,
    and a frame only scales it by its radius (:meth:`propagate`, :meth:`lookup`).

    The eye-pass blur (lookup) has radius ``r sqrt(max(i, 1))`` and a per-slice
    rotation (``blue_noise`` falls back to ``rotated``, as the reference does).
    For ``blue_noise`` while propagating the per-texel rotation is applied in
    the kernel, so that table holds the unrotated pattern.
    """

    def __init__(self, jitter: str, n_slices: int, taps: int):
        self.prop_unit = self._rotated(jitter, n_slices, taps)
        self.lookup_unit = self._rotated("rotated" if jitter == "blue_noise" else jitter,
                                         n_slices, taps)
        self.lookup_scale = np.sqrt(np.maximum(np.arange(max(n_slices, 1)), 1.0))[:, None, None]
        if n_slices < 1:
            self.lookup_unit[:] = 0.0
            self.prop_unit[:] = 0.0

    @staticmethod
    def _rotated(jitter: str, n_slices: int, taps: int) -> np.ndarray:
        """``(N, K, 2)`` float64: the unit pattern turned by each slice's angle."""
        ox, oy = tap_pattern(taps).T                                  # (K,) unit disk
        rot = np.array([0.0 if jitter == "blue_noise" else pattern_rotation(jitter, i, 1, 1)
                        for i in range(max(n_slices, 1))])[:, None]   # (N, 1)
        c, s_ = np.cos(rot), np.sin(rot)
        return np.stack([ox * c - oy * s_, ox * s_ + oy * c], axis=-1)

    def propagate(self, radius_texels: float) -> np.ndarray:
        return (radius_texels * self.prop_unit).astype(np.float32)

    def lookup(self, radius_texels: float) -> np.ndarray:
        return ((radius_texels * self.lookup_scale) * self.lookup_unit).astype(np.float32)


@wp.func
def blue_noise_rotation(a: int, b: int, slice_index: int):
    """Per-texel rotation of ``blue_noise`` jitter (interleaved gradient noise,
    as :func:`volgi.frame.pattern_rotation`), float64."""
    sa = wp.float64(a) + wp.float64(5.588238) * wp.float64(slice_index)
    sb = wp.float64(b) + wp.float64(5.588238) * wp.float64(slice_index)
    x = wp.float64(0.06711056) * sa + wp.float64(0.00583715) * sb
    x = x - wp.floor(x)
    y = wp.float64(52.9829189) * x
    y = y - wp.floor(y)
    return TWO_PI64 * y


@build_once
def make_tap_rotation(per_texel: bool):
    """Build ``tap_rotation`` (per texel only for ``blue_noise`` while propagating)."""

    @wp.func
    def tap_rotation(a: int, b: int, slice_i: int):
        """``(cos, sin)`` of texel ``(a, b)``'s rotation of the tap pattern at
        slice ``slice_i`` (none where the offsets table holds the per-slice one)."""
        if wp.static(per_texel):
            rot = blue_noise_rotation(a, b, slice_i)
            return wp.cos(rot), wp.sin(rot)
        return wp.float64(1.0), wp.float64(0.0)

    return tap_rotation


@wp.func
def draw_slice_light_view_direct(D: float, alpha: float):
    """Attenuate the direct light by the slice's opacity: ``D (1 - alpha)``."""
    return D * (1.0 - alpha)


@wp.func
def draw_slice_light_view_direct(D: wp.vec3, alpha: wp.vec3):
    """The same, per channel."""
    return wp.cw_mul(D, wp.vec3(1.0) - alpha)


@build_once
def make_tap_coords(per_texel_rotation: bool):
    """Build ``tap_coords``: where tap ``j`` of a blur lands (shared by the
    blur over a light buffer and over a block's tile, :mod:`gpu_warp.light_fused`)."""

    @wp.func
    def tap_coords(tu: float, tv: float, offsets: wp.array3d(dtype=float), slice_i: int, j: int,
                   cos_r: wp.float64, sin_r: wp.float64, radius: float):
        """Texel coordinates of tap ``j`` around ``(tu, tv)``: row ``slice_i``
        of ``offsets`` times ``radius``, rotated by ``(cos_r, sin_r)`` for
        ``blue_noise`` while propagating (in float64)."""
        du = offsets[slice_i, j, 0] * radius
        dv = offsets[slice_i, j, 1] * radius
        u = tu + du
        v = tv + dv
        if wp.static(per_texel_rotation):
            u = float(wp.float64(tu) + (wp.float64(du) * cos_r - wp.float64(dv) * sin_r))
            v = float(wp.float64(tv) + (wp.float64(du) * sin_r + wp.float64(dv) * cos_r))
        return u, v

    return tap_coords


@build_once
def make_blur_light_buffer(taps: int, per_texel_rotation: bool):
    """Build ``blur_light_buffer`` for ``taps`` taps (per-texel rotation of the
    offsets by ``(cos_r, sin_r)`` only for ``blue_noise`` while propagating)."""
    K = max(int(taps), 1)
    INV_K = 1.0 / float(K)
    tap_coords = make_tap_coords(per_texel_rotation)

    @wp.func
    def blur_light_buffer(I: wp.array3d(dtype=Any), slot: int, res_u: int, res_v: int,
                          tu: float, tv: float, offsets: wp.array3d(dtype=float), slice_i: int,
                          cos_r: wp.float64, sin_r: wp.float64, radius: float):
        """Average ``K`` bilinear taps of slot ``slot`` of ``I`` around texel
        coordinates ``(tu, tv)``; the taps are row ``slice_i`` of ``offsets``
        (:class:`TapTables`) times ``radius`` (1 where the table holds the
        frame's radius; a per-texel radius where it holds the unit pattern)."""
        acc = wp.vec3(0.0)
        for j in range(wp.static(K)):
            u, v = tap_coords(tu, tv, offsets, slice_i, j, cos_r, sin_r, radius)
            acc = acc + bilinear3(I, slot, res_u, res_v, u, v)
        return acc * wp.static(INV_K)

    return blur_light_buffer


@build_once
def make_indirect_extinction(transport: bool):
    """Build :func:`indirect_extinction` for either parametrisation."""

    @wp.func
    def indirect_extinction(sigma_t: float, albedo: wp.vec3, one_minus_transport: wp.vec3):
        """Chromatic extinction of the indirect light: ``sigma_t (1 - transport
        colour)`` or ``(1 - albedo) sigma_t`` (chromatic absorption)."""
        if wp.static(transport):
            return sigma_t * one_minus_transport
        return sigma_t * (wp.vec3(1.0) - albedo)

    return indirect_extinction


@build_once
def make_lookup_direct(k: KernelSpec):
    """Build ``lookup_direct``: the direct light reaching an eye sample, in units
    of ``E`` (:meth:`cpu_reference.light_buffer.LightState.direct`,
    :meth:`cpu_reference.shadow_volume.ShadowVolume.direct`)."""
    LDT = k.light_dtype

    @wp.func
    def lookup_direct(fc: FrameConsts, D: wp.array3d(dtype=LDT), slot: int, t: float,
                      tu: float, tv: float, dot_wl: wp.vec2):
        """Bilinear in slot ``slot`` of the light buffer at ``(tu, tv)``, or
        trilinear in the swept shadow volume at the sample's light-space depth."""
        if wp.static(not k.light):
            return wp.vec3(1.0)                      # unattenuated
        res_u = fc.light.res_u
        res_v = fc.light.res_v
        if wp.static(k.shadow_volume):
            gk = (dot_wl[0] + t * dot_wl[1] - fc.sv_s0) / fc.sv_dh
            if wp.static(k.chromatic):
                return wp.vec3(trilinear_slots(D, res_u, res_v, 0, tu, tv, gk),
                               trilinear_slots(D, res_u, res_v, 1, tu, tv, gk),
                               trilinear_slots(D, res_u, res_v, 2, tu, tv, gk))
            return wp.vec3(trilinear_slots(D, res_u, res_v, 0, tu, tv, gk))
        if wp.static(k.chromatic):
            return bilinear3(D, slot, res_u, res_v, tu, tv)
        return wp.vec3(bilinear(D, slot, res_u, res_v, 0, tu, tv))

    return lookup_direct


@build_once
def make_lookup_indirect(k: KernelSpec):
    """Build ``lookup_indirect``: the indirect light at an eye sample, blurred
    at lookup when the scene says so (:func:`cpu_reference.light_buffer.lookup_indirect`)."""
    LDT = k.light_dtype
    blur_light_buffer = make_blur_light_buffer(k.n_taps, False)

    @wp.func
    def lookup_indirect(fc: FrameConsts, I: wp.array3d(dtype=LDT), slot: int, i: int,
                        tu: float, tv: float, tap_lookup: wp.array3d(dtype=float)):
        """Bilinear in slot ``slot`` of the indirect buffer at ``(tu, tv)``, or
        the average of the taps of row ``i`` of ``tap_lookup`` around it."""
        if wp.static(k.lookup_blur and k.n_taps > 1):
            return blur_light_buffer(I, slot, fc.light.res_u, fc.light.res_v, tu, tv,
                                     tap_lookup, i, wp.float64(1.0), wp.float64(0.0), 1.0)
        return bilinear3(I, slot, fc.light.res_u, fc.light.res_v, tu, tv)

    return lookup_indirect


@build_once
def make_draw_slice_light_view_kernel(k: KernelSpec):
    """Build ``draw_slice_light_view_kernel``, the light pass of one slice
    (:func:`cpu_reference.light_buffer.draw_slice_light_view`)."""
    LDT = k.light_dtype
    slice_opacity = make_slice_opacity(k.chromatic)
    sample_albedo = make_sample_albedo(k.het_albedo)
    indirect_extinction = make_indirect_extinction(k.transport)
    blur_light_buffer = make_blur_light_buffer(k.n_taps, k.blue_noise)
    tap_rotation = make_tap_rotation(k.blue_noise)
    blur_while_propagating = (not k.lookup_blur) and k.n_taps > 1

    @wp.kernel(enable_backward=False, module="unique")
    def draw_slice_light_view_kernel(fcs: wp.array(dtype=FrameConsts), slice_i: int, src: int,
                                     dst: int, sigma: k.sigma_type, medium: MediumGrid,
                                     tex: LightTexels, D: wp.array3d(dtype=LDT),
                                     I: wp.array3d(dtype=LDT), tap_prop: wp.array3d(dtype=float),
                                     models: wp.array(dtype=ModelParams)):
        """Light pass of slice ``slice_i``: reads slot ``src``, writes slot
        ``dst`` (ping-pong: never reads what it writes). ``D (1 - alpha)``; with
        multiple scattering ``blur(I) (1 - alpha_indirect)``. ``models``: the
        light models' coefficients (Kniss's has none; every ``next_slice``
        kernel takes the same arguments)."""
        q = wp.tid()
        rng = tex.slice_range[q]
        if slice_i < rng[0] or slice_i > rng[1]:
            # the ray is outside the box at this slice: its light passes
            # unchanged, but the other slot of the ping-pong must still get it
            for c in range(wp.static(k.light_channels)):
                D[dst, q, c] = D[src, q, c]
            if wp.static(k.indirect):
                for c in range(3):
                    I[dst, q, c] = I[src, q, c]
            return
        fc = fcs[0]
        g = tex.g0[q] + float(slice_offset(fc, slice_i)) * tex.gs[q]
        sig = sample_sigma(sigma, g[0], g[1], g[2])
        alpha = slice_opacity(sig, fc.ds_light, fc.extinction)
        for c in range(wp.static(k.light_channels)):
            store(D, dst, q, c, draw_slice_light_view_direct(float(D[src, q, c]), alpha[c]))
        if wp.static(k.indirect):
            albedo = sample_albedo(medium.albedo, fc.albedo_const, g)
            alpha_ind = opacity3(indirect_extinction(sig, albedo, fc.transport) * fc.ds_light)
            blurred = wp.vec3(0.0)
            if wp.static(blur_while_propagating):
                b = q // fc.light.res_u
                a = q - b * fc.light.res_u
                if fc.r_tex > wp.float64(0.0):
                    cos_r, sin_r = tap_rotation(a, b, slice_i)
                    blurred = blur_light_buffer(I, src, fc.light.res_u, fc.light.res_v, float(a),
                                                float(b), tap_prop, slice_i, cos_r, sin_r, 1.0)
                else:
                    blurred = bilinear3(I, src, fc.light.res_u, fc.light.res_v, float(a), float(b))
            else:
                blurred = wp.vec3(float(I[src, q, 0]), float(I[src, q, 1]), float(I[src, q, 2]))
            for c in range(3):
                store(I, dst, q, c, blurred[c] * (1.0 - alpha_ind[c]))

    return draw_slice_light_view_kernel


@build_once
def make_sweep_light_buffer_kernel(k: KernelSpec):
    """Build ``sweep_light_buffer_kernel``, the light pass of every slice
    (:func:`cpu_reference.light_buffer.sweep_light_buffer`)."""
    LDT = k.light_dtype
    slice_opacity = make_slice_opacity(k.chromatic)

    @wp.kernel(enable_backward=False, module="unique")
    def sweep_light_buffer_kernel(fcs: wp.array(dtype=FrameConsts), sigma: k.sigma_type,
                                  tex: LightTexels, D: wp.array3d(dtype=LDT)):
        """Direct light only: one thread per texel walks its light ray through
        all slices; slot ``i`` of ``D`` receives the light that reaches slice
        ``i`` (``D_i``; slot ``N``, if present, the light that leaves the last)."""
        q = wp.tid()
        fc = fcs[0]
        rng = tex.slice_range[q]
        g0 = tex.g0[q]
        gs = tex.gs[q]
        Dv = wp.vec3(1.0)
        for i in range(D.shape[0]):
            for c in range(wp.static(k.light_channels)):
                store(D, i, q, c, Dv[c])
            if i >= rng[0] and i <= rng[1]:
                g = g0 + float(slice_offset(fc, i)) * gs
                sig = sample_sigma(sigma, g[0], g[1], g[2])
                alpha = slice_opacity(sig, fc.ds_light, fc.extinction)
                Dv = draw_slice_light_view_direct(Dv, alpha)

    return sweep_light_buffer_kernel


@build_once
def make_tile_blur(taps: int, per_texel_rotation: bool):
    """Build ``tile_blur``: :func:`gpu_warp.light_buffer.make_blur_light_buffer`
    reading a block's tile."""
    K = max(int(taps), 1)
    INV_K = 1.0 / float(K)
    tap_coords = make_tap_coords(per_texel_rotation)

    @wp.func
    def tile_blur(t: Any, base: int, ox: int, oy: int, W: int, res_u: int, res_v: int,
                  tu: float, tv: float, offsets: wp.array3d(dtype=float), slice_i: int,
                  cos_r: wp.float64, sin_r: wp.float64, radius: float):
        acc = wp.vec3(0.0)
        for j in range(wp.static(K)):
            u, v = tap_coords(tu, tv, offsets, slice_i, j, cos_r, sin_r, radius)
            acc = acc + tile_bilinear3(t, base, ox, oy, W, res_u, res_v, u, v)
        return acc * wp.static(INV_K)

    return tile_blur


@build_once
def make_indirect_step(k: KernelSpec):
    """Build ``indirect_step``: Kniss's indirect light of texel ``(a, b)`` after
    slice ``i``, ``blur(I) (1 - alpha_indirect)``, from the block's tile holding
    it before (:mod:`gpu_warp.light_fused`; ``draw_slice_light_view_kernel``
    per texel)."""
    LDT = k.light_dtype
    sample_albedo = make_sample_albedo(k.het_albedo)
    indirect_extinction = make_indirect_extinction(k.transport)
    tile_blur = make_tile_blur(k.n_taps, k.blue_noise)
    tap_rotation = make_tap_rotation(k.blue_noise)
    blur_while_propagating = (not k.lookup_blur) and k.n_taps > 1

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
        alpha_ind = opacity3(indirect_extinction(sig, albedo, fc.transport) * fc.ds_light)
        blurred = old
        if wp.static(blur_while_propagating):
            if fc.r_tex > wp.float64(0.0):
                cos_r, sin_r = tap_rotation(a, b, i)
                blurred = tile_blur(t, src, ox, oy, W, res_u, res_v, float(a), float(b),
                                    tap_prop, i, cos_r, sin_r, 1.0)
            else:
                blurred = tile_bilinear3(t, src, ox, oy, W, res_u, res_v, float(a), float(b))
        return wp.cw_mul(blurred, wp.vec3(1.0) - alpha_ind)

    return indirect_step


@build_once
def make_product_step(k: KernelSpec):
    """Build ``light_step``, ``light_identity`` and ``light_combine`` of a
    direct light attenuated slice by slice: ``D (1 - alpha)``, 1, a product
    (the monoid the scan of :mod:`gpu_warp.light_scan` folds)."""
    slice_opacity = make_slice_opacity(k.chromatic)

    @wp.func
    def light_step(fc: FrameConsts, L: wp.vec3, sigma_t: float):
        return draw_slice_light_view_direct(L, slice_opacity(sigma_t, fc.ds_light, fc.extinction))

    @wp.func
    def light_identity():
        return wp.vec3(1.0)

    @wp.func
    def light_combine(a: wp.vec3, b: wp.vec3):
        return wp.cw_mul(a, b)

    return light_step, light_identity, light_combine


@build_once
def make_in_scattered(k: KernelSpec):
    """Build Kniss's ``in_scattered`` (:meth:`cpu_reference.light_buffer.LightState.in_scattered`)."""
    LDT = k.light_dtype
    lookup_indirect = make_lookup_indirect(k)

    @wp.func
    def in_scattered(fc: FrameConsts, mp: ModelParams, D: wp.array3d(dtype=LDT),
                     I: wp.array3d(dtype=LDT), slot: int, i: int, tu: float, tv: float,
                     L_direct: wp.vec3, albedo: wp.vec3, p_phase: float,
                     phase_table: wp.array2d(dtype=float), p: int,
                     tap_lookup: wp.array3d(dtype=float), g: wp.vec3,
                     volume: wp.array3d(dtype=wp.vec3)):
        """What the eye pass multiplies by ``albedo E`` at a sample (grid
        coordinates ``g``; ``p``: the pixel, its row of ``phase_table``;
        ``volume``: the model's 3-D grid, none here): ``p L_direct``, plus
        ``P_INDIRECT`` times the indirect light with multiple scattering."""
        s_vol = p_phase * L_direct
        if wp.static(k.indirect):
            s_vol = s_vol + P_INDIRECT * lookup_indirect(fc, I, slot, i, tu, tv, tap_lookup)
        return s_vol

    return in_scattered


@register_light_model("warp", "kniss")
class LightState(LightKernels):
    """Kniss's light buffer as a kernel set (the twin of
    :class:`cpu_reference.light_buffer.LightState`; the interface and its
    defaults: :class:`gpu_warp.kernel_spec.LightKernels`)."""

    name = "kniss"
    direct = staticmethod(make_lookup_direct)
    in_scattered = staticmethod(make_in_scattered)
    next_slice = staticmethod(make_draw_slice_light_view_kernel)
    sweep = staticmethod(make_sweep_light_buffer_kernel)
    light_step = staticmethod(make_product_step)
    indirect_step = staticmethod(make_indirect_step)
