"""Half-angle slicing: the readable reference of every stage.

``docs/ALGORITHM.md`` sections 3 and 4. One frame is:

1. :func:`calc_vectors` (geometry): half vector ``h`` and compositing order.
2. :func:`setup_frame`: slice planes, the light frame, per-pixel ray terms.
3. For each slice ``i`` in light order:
   a. :func:`draw_slice` (eye pass): intersect eye rays with slice ``i``, sample,
      read the light that reached slice ``i``, shade, composite into the eye buffer.
   b. :func:`draw_slice_light_view` (light pass): attenuate the light buffer
      by slice ``i`` (and blur + chromatically attenuate the indirect buffer).
      Reads the old buffers, returns new ones (ping-pong).
4. :func:`composite_result`: over the background.

The stage names follow the half-angle vocabulary of NVIDIA's smokeParticles
sample (``calcVectors``, ``drawSlice``, ``drawSliceLightView``,
``blurLightBuffer``, ``compositeResult``); ``gpu_warp/slicer.py`` has a kernel
of the same name for each. Every array here is made through the backend's
array namespace ``xp``, so the same code runs on NumPy and on Torch (CPU or CUDA).

Only the features in the :class:`volgi.features.Features` plan are modelled:
no light pass without shadows, one light channel unless extinction is
chromatic, no phase evaluation for isotropic media, no indirect buffer
without multiple scattering.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np
from tqdm import tqdm

from volgi.camera import camera_frame, camera_rays, ray_box
from volgi.transfer_functions import gradient_volume
from volgi.features import Features
from volgi.medium import GridMedium
from volgi.scene import Scene

from .backend import Backend
from .transfer import opacity
from .compositing import composite_over, composite_result, composite_under
from .geometry import (LightFrame, SliceVectors, calc_vectors, eye_rays_on_slice, light_frame,
                       light_rays_on_slice, light_texel_rays, project_to_light_buffer,
                       slice_planes)
from .phase import phase_eval
from .light_buffer import (blur_light_buffer, draw_slice_light_view_direct, pattern_rotation,
                           tap_pattern)
from .sampling import bilinear, trilinear
from .shading import P_INDIRECT, surface_shading


@dataclass
class Frame:
    """Everything fixed for one frame: geometry, per-pixel and per-texel terms
    (backend arrays, flattened), and the uploaded medium."""

    vectors: SliceVectors
    s: np.ndarray            # (N,) slice offsets, light order
    dh: float                # slice spacing
    light: Optional[LightFrame]
    ds_light: float          # path length of a light ray through one slice
    # eye rays, flattened over pixels (P = H * W)
    pix_s_lo: object         # (P,) first and last slice offset inside the box
    pix_s_hi: object
    pix_oh: object           # (P,) h . o
    pix_dh: object           # (P,) h . d
    pix_g0: tuple            # 3 x (P,) grid coordinates of the ray origin
    pix_gd: tuple            # 3 x (P,) grid-coordinate change per unit t
    pix_l0: tuple            # 2 x (P,) light-buffer texel coordinates of the origin
    pix_ld: tuple            # 2 x (P,) their change per unit t
    pix_ds: object           # (P,) eye path length through one slice
    pix_phase: object        # (P, 1) phase value (or None: isotropic)
    pix_dir: object          # (P, 3) ray direction (surface shading only)
    # light texels, flattened over texels (Q = R * R)
    tex_s_lo: object
    tex_s_hi: object
    tex_g0: tuple            # 3 x (Q,) grid coordinates at s = 0
    tex_gs: tuple            # 3 x (Q,) their change per unit s
    tex_uv: tuple            # 2 x (Q,) texel-centre coordinates (tu, tv)
    # medium
    sigma_flat: object       # (nz*ny*nx,)
    albedo_flat: object      # (nz*ny*nx, 3) or None
    emission_flat: object    # (nz*ny*nx, 3) or None
    grad_flat: object        # (nz*ny*nx, 3) or None
    g_ref: float
    shape: tuple
    extinction: object       # (3,) or None (achromatic): eye opacity
    extinction_light: object  # (3,) or None: light-buffer opacity
    albedo_const: object     # (3,)
    E: object                # (3,)
    ambient: object          # (3,)
    background: object       # (3,)
    shape_hw: tuple


def _interval_in_s(oh, dh_, t_near, t_far):
    """Per-ray ``[s_lo, s_hi]`` of slice offsets met inside the box (inf, -inf
    for rays that miss)."""
    sa, sb = oh + t_near * dh_, oh + t_far * dh_
    lo, hi = np.minimum(sa, sb), np.maximum(sa, sb)
    miss = ~(t_far > t_near)
    lo[miss], hi[miss] = np.inf, -np.inf
    return lo, hi


def setup_frame(B: Backend, scene: Scene, medium: GridMedium, features: Features,
                n_slices: int, slice_dir: Optional[np.ndarray] = None,
                with_light_buffer: bool = True, with_light_pass=None) -> Frame:
    """Compute the frame constants of half-angle slicing (or, with
    ``slice_dir`` given, of plain view- or light-aligned slicing)."""
    cam = scene.camera
    d_v = camera_frame(cam).forward
    w_l = np.asarray(scene.light.direction, np.float64)
    vec = calc_vectors(d_v, w_l)
    if slice_dir is not None:
        h = np.asarray(slice_dir, np.float64) / np.linalg.norm(slice_dir)
        vec = SliceVectors(h, float(h @ d_v) >= 0.0, abs(float(h @ d_v)), float(h @ w_l))
    box_min, box_max = medium.box_min, medium.box_max
    s, dh = slice_planes(vec.h, box_min, box_max, n_slices)
    vox = np.asarray(medium.voxel_size, np.float64)
    bmin = np.asarray(box_min, np.float64)

    o, d = camera_rays(cam)                       # (H, W, 3) each, float64
    o, d = o.reshape(-1, 3), d.reshape(-1, 3)     # (P, 3)
    t_near, t_far = ray_box(o, d, box_min, box_max)
    oh, dh_ = o @ vec.h, d @ vec.h
    dh_ = np.where(np.abs(dh_) < 1e-12, 1e-12, dh_)
    s_lo, s_hi = _interval_in_s(oh, dh_, t_near, t_far)
    g0 = (o - bmin) / vox - 0.5                    # (P, 3) grid coords, x y z
    gd = d / vox
    A = B.asarray
    lf = None
    l0 = ld = (None, None)
    tex = dict(tex_s_lo=None, tex_s_hi=None, tex_g0=(None,) * 3, tex_gs=(None,) * 3,
               tex_uv=(None, None))
    ds_light = dh / max(abs(vec.cos_light), 1e-12)
    if with_light_buffer:
        lf = light_frame(w_l, box_min, box_max, scene.render.light_buffer)
        # the projection is affine, so along a ray o + t d the texel coordinates
        # are l0 + t ld with l0 the origin's projection and ld the direction's part
        l0 = project_to_light_buffer(lf, o[:, 0], o[:, 1], o[:, 2])
        l1 = project_to_light_buffer(lf, o[:, 0] + d[:, 0], o[:, 1] + d[:, 1], o[:, 2] + d[:, 2])
        ld = (l1[0] - l0[0], l1[1] - l0[1])
    # the shadow-volume eye pass projects into the light frame but has no light pass
    if with_light_buffer and with_light_pass is not False:
        u, v = light_texel_rays(lf)
        u, v = u.reshape(-1), v.reshape(-1)       # (Q,)
        # light ray of a texel: x = u lu + v lv + tau w_l, crossing dot(h, x) = s at
        # tau = (s - u h.lu - v h.lv) / h.w_l: grid coords are affine in s.
        hw = float(vec.h @ lf.w_l)
        p0 = np.stack(light_rays_on_slice(lf, vec.h, u, v, 0.0), axis=1)      # (Q, 3) at s = 0
        g_tex0 = (p0 - bmin) / vox - 0.5
        g_texs = np.broadcast_to(lf.w_l / hw / vox, p0.shape)
        # slice interval of each light ray inside the box
        tn, tf = ray_box(p0 - 1e3 * lf.w_l, np.broadcast_to(lf.w_l, p0.shape), box_min, box_max)
        base = (p0 - 1e3 * lf.w_l) @ vec.h
        t_lo, t_hi = _interval_in_s(base, np.full_like(base, hw), tn, tf)
        a_idx = np.arange(lf.res_u, dtype=np.float64)
        b_idx = np.arange(lf.res_v, dtype=np.float64)
        tex = dict(tex_s_lo=A(t_lo, np.float64), tex_s_hi=A(t_hi, np.float64),
                   tex_g0=tuple(A(g_tex0[:, k]) for k in range(3)),
                   tex_gs=tuple(A(np.ascontiguousarray(g_texs[:, k])) for k in range(3)),
                   tex_uv=(A(np.broadcast_to(a_idx[None, :], (lf.res_v, lf.res_u)).reshape(-1)),
                           A(np.broadcast_to(b_idx[:, None], (lf.res_v, lf.res_u)).reshape(-1))))
        ds_light = dh / max(float(vec.h @ lf.w_l), 1e-12)

    phase = None
    if features.anisotropic:
        mu = np.clip(-(d @ w_l), -1.0, 1.0)      # cos_theta = dot(w_l, -d_v)
        phase = A(phase_eval(scene.medium.phase, mu)[:, None])
    grad_flat, g_ref = None, 1.0
    if features.surfaces:
        grad, g_ref = gradient_volume(medium.sigma_t, medium.voxel_size)
        grad_flat = A(grad.reshape(-1, 3))
    # the eye sees chromatic extinction whenever the medium has it; the light
    # buffer carries three channels only when the plan says so
    chromatic_medium = len(set(medium.extinction)) > 1
    ext = A(np.asarray(medium.extinction)) if chromatic_medium else None
    ext_light = ext if features.chromatic else None
    return Frame(
        vectors=vec, s=s, dh=dh, light=lf, ds_light=ds_light,
        pix_s_lo=A(s_lo, np.float64), pix_s_hi=A(s_hi, np.float64),
        pix_oh=A(oh, np.float64), pix_dh=A(dh_, np.float64),
        pix_g0=tuple(A(g0[:, k]) for k in range(3)), pix_gd=tuple(A(gd[:, k]) for k in range(3)),
        pix_l0=tuple(None if x is None else A(x) for x in l0),
        pix_ld=tuple(None if x is None else A(x) for x in ld),
        pix_ds=A(dh / np.abs(dh_)), pix_phase=phase,
        pix_dir=A(d) if features.surfaces else None,
        **tex,
        sigma_flat=A(medium.sigma_t.reshape(-1)),
        albedo_flat=(A(medium.albedo.reshape(-1, 3)) if medium.albedo is not None
                     and features.heterogeneous_albedo else None),
        emission_flat=(A(medium.emission.reshape(-1, 3)) if medium.emission is not None
                       and features.emission else None),
        grad_flat=grad_flat, g_ref=g_ref, shape=medium.sigma_t.shape, extinction=ext,
        extinction_light=ext_light,
        albedo_const=A(np.asarray(medium.albedo_const)), E=A(np.asarray(scene.light.irradiance)),
        ambient=A(np.asarray(scene.light.ambient)), background=A(np.asarray(scene.render.background)),
        shape_hw=(cam.height, cam.width),
    )


def slice_opacity(xp, sigma, ds, extinction):
    """Opacity of one slice, ``alpha = 1 - exp(-sigma_t ds) = -expm1(-tau)``:
    ``(P, 1)``, or ``(P, 3)`` with chromatic extinction."""
    sigma = sigma[:, None] if extinction is None else sigma[:, None] * extinction
    ds = ds[:, None] if hasattr(ds, "shape") else ds
    return opacity(sigma, ds)


@dataclass
class LightState:
    """The light buffers after some slices: direct ``D`` ``(Q, 1|3)`` and
    indirect ``I`` ``(Q, 3)`` (or None), in units of ``E``."""

    D: object
    I: object

    def direct(self, B: Backend, F: Frame, idx, t, tu, tv):
        """Direct light at eye samples: a bilinear lookup at their projection."""
        R = (F.light.res_v, F.light.res_u)
        return bilinear(B.xp, self.D, R, tu, tv, channels=self.D.shape[1])


def draw_slice(B: Backend, F: Frame, i: int, light: Optional[LightState], C, A,
               method: str, features: Features, scene: Scene, trace=None):
    """Eye pass of slice ``i``: sample, shade with the light that reached the
    slice, composite into the eye buffer ``(C, A)`` (colour and transmittance,
    see :mod:`cpu_reference.compositing`). ``light`` is None when the light
    reaches every sample unattenuated. Returns the new buffer."""
    xp = B.xp
    s_i = float(F.s[i])
    active = (F.pix_s_lo <= s_i) & (F.pix_s_hi >= s_i)
    idx = xp.nonzero(active)[0]
    if idx.shape[0] == 0:
        return C, A
    t = xp.astype(eye_rays_on_slice(xp.take(F.pix_oh, idx), xp.take(F.pix_dh, idx), s_i), B.dtype)
    g = [xp.take(F.pix_g0[k], idx) + t * xp.take(F.pix_gd[k], idx) for k in range(3)]
    sigma = trilinear(xp, F.sigma_flat, F.shape, g[0], g[1], g[2])          # (P',)
    ds = xp.take(F.pix_ds, idx)
    alpha = slice_opacity(xp, sigma, ds, F.extinction)                      # (P', 1|3)
    s = xp.zeros((idx.shape[0], 3), dtype=B.dtype, device=B.device)
    if features.scattering or method == "emission_absorption":
        albedo = (trilinear(xp, F.albedo_flat, F.shape, g[0], g[1], g[2], channels=3)
                  if F.albedo_flat is not None else F.albedo_const)
    if method == "emission_absorption":
        # local colour only: what the sample would scatter of unshadowed light,
        # isotropically; no light transport, no phase function.
        s = s + albedo * F.E * P_INDIRECT
    elif features.scattering:
        if light is not None:
            tu = xp.take(F.pix_l0[0], idx) + t * xp.take(F.pix_ld[0], idx)
            tv = xp.take(F.pix_l0[1], idx) + t * xp.take(F.pix_ld[1], idx)
            R = (F.light.res_v, F.light.res_u)
            L_direct = light.direct(B, F, idx, t, tu, tv)
        else:
            L_direct = xp.ones((idx.shape[0], 1), dtype=B.dtype, device=B.device)
        p = xp.take(F.pix_phase, idx, axis=0) if F.pix_phase is not None else P_INDIRECT
        s_vol = p * L_direct
        if light is not None and light.I is not None:
            I_img = xp.reshape(light.I, (F.light.res_v, F.light.res_u, 3))
            if scene.render.blur == "lookup":
                r_tex = _blur_radius_texels(F, scene) * math.sqrt(max(i, 1))
                rot = pattern_rotation(scene.render.jitter if scene.render.jitter != "blue_noise"
                                       else "rotated", i, 1, 1)
                L_ind = blur_light_buffer(xp, I_img, tu, tv, r_tex, tap_pattern(scene.render.taps),
                                          rot, B.asarray)
            else:
                L_ind = bilinear(xp, light.I, R, tu, tv, channels=3)
            s_vol = s_vol + P_INDIRECT * L_ind
        s = albedo * F.E * s_vol
        if features.ambient:
            s = s + albedo * F.ambient
        if features.surfaces:
            grad = trilinear(xp, F.grad_flat, F.shape, g[0], g[1], g[2], channels=3)
            d = xp.take(F.pix_dir, idx, axis=0)
            s = surface_shading(xp, grad, F.g_ref, scene.light.direction, d, albedo, F.E,
                                L_direct, scene.render.surface_shading, s)
    if features.emission and F.emission_flat is not None:
        s = s + trilinear(xp, F.emission_flat, F.shape, g[0], g[1], g[2], channels=3)
    elif features.emission and scene.medium.emission is not None:
        s = s + B.asarray(np.asarray(scene.medium.emission))
    c = alpha * s                                                           # premultiplied
    Ci, Ai = xp.take(C, idx, axis=0), xp.take(A, idx, axis=0)
    if F.vectors.front_to_back:
        Ci, Ai = composite_under(Ci, Ai, c, alpha)
    else:
        Ci, Ai = composite_over(Ci, Ai, c, alpha)
    C[idx] = Ci
    A[idx] = Ai
    return C, A


def _blur_radius_texels(F: Frame, scene: Scene) -> float:
    """Indirect-light blur radius ``r = ds tan(cone_half_angle)`` in texels."""
    r = F.ds_light * math.tan(math.radians(scene.render.cone_angle))
    return r / min(F.light.du, F.light.dv)


def indirect_extinction(B: Backend, scene: Scene, sigma, albedo):
    """Chromatic extinction of the indirect light, ``(P, 3)``: ``(1 - albedo)
    sigma_t`` (chromatic absorption) or ``sigma_t (1 - transport_colour)``."""
    med = scene.medium
    if med.indirect == "transport" and med.transport_colour is not None:
        return sigma[:, None] * (1.0 - B.asarray(np.asarray(med.transport_colour)))
    return sigma[:, None] * (1.0 - albedo)


def draw_slice_light_view(B: Backend, F: Frame, i: int, light: LightState,
                          features: Features, scene: Scene) -> LightState:
    """Light pass of slice ``i``: ``D_{i+1} = D_i (1 - alpha_i)`` and, with
    multiple scattering, ``I_{i+1} = blur(I_i) (1 - alpha_indirect_i)``.

    Only texels whose light ray is inside the box at this slice change; the box
    is convex, so the others are either still in front of the medium or past
    it, where no eye sample reads them.
    """
    xp = B.xp
    s_i = float(F.s[i])
    active = (F.tex_s_lo <= s_i) & (F.tex_s_hi >= s_i)
    idx = xp.nonzero(active)[0]
    if idx.shape[0] == 0:
        return light
    g = [xp.take(F.tex_g0[k], idx) + s_i * xp.take(F.tex_gs[k], idx) for k in range(3)]
    sigma = trilinear(xp, F.sigma_flat, F.shape, g[0], g[1], g[2])
    ds = F.ds_light
    alpha = slice_opacity(xp, sigma, ds, F.extinction_light)
    D = xp.asarray(light.D, copy=True)                                  # ping-pong: new buffer
    D[idx] = draw_slice_light_view_direct(xp.take(light.D, idx, axis=0), alpha)
    I = light.I
    if light.I is not None:
        albedo = (trilinear(xp, F.albedo_flat, F.shape, g[0], g[1], g[2], channels=3)
                  if F.albedo_flat is not None else F.albedo_const)
        alpha_ind = opacity(indirect_extinction(B, scene, sigma, albedo), ds)
        tu, tv = xp.take(F.tex_uv[0], idx), xp.take(F.tex_uv[1], idx)
        I_img = xp.reshape(light.I, (F.light.res_v, F.light.res_u, 3))
        if scene.render.blur == "propagate":
            rot = pattern_rotation(scene.render.jitter, i, F.light.res_v, F.light.res_u)
            if isinstance(rot, np.ndarray):
                rot = rot.reshape(-1)[B.to_numpy(idx)]
            blurred = blur_light_buffer(xp, I_img, tu, tv, _blur_radius_texels(F, scene),
                                        tap_pattern(scene.render.taps), rot, B.asarray)
        else:
            blurred = xp.take(light.I, idx, axis=0)
        I = xp.asarray(light.I, copy=True)
        I[idx] = blurred * (1.0 - alpha_ind)
    return LightState(D, I)


def render_half_angle(B: Backend, scene: Scene, medium: GridMedium, method: str,
                      features: Features, trace: Optional[set] = None, progress: bool = False):
    """Render one frame by half-angle slicing.

    Returns
    -------
    image : (H, W, 3) NumPy float32 linear radiance
    trace : dict of stage name -> list of NumPy arrays per slice, or None
    """
    xp = B.xp
    n = scene.render.slices
    use_light = features.light_pass
    F = setup_frame(B, scene, medium, features, n, with_light_buffer=use_light)
    H, W = F.shape_hw
    P = H * W
    ca = 3 if F.extinction is not None else 1
    cl = 3 if F.extinction_light is not None else 1
    C = xp.zeros((P, 3), dtype=B.dtype, device=B.device)                   # eye colour
    A = xp.ones((P, ca), dtype=B.dtype, device=B.device)                   # eye transmittance
    light = None
    if use_light:
        Q = F.light.res_u * F.light.res_v
        light = LightState(xp.ones((Q, cl), dtype=B.dtype, device=B.device),
                           xp.ones((Q, 3), dtype=B.dtype, device=B.device)
                           if features.indirect else None)
    rec = _Recorder(B, trace, (H, W), F)
    it = range(n)
    if progress:
        it = tqdm(it, desc=f"{method} slices", leave=False)
    for i in it:
        C, A = draw_slice(B, F, i, light, C, A, method, features, scene)
        rec.eye(C, A)
        if use_light:
            light = draw_slice_light_view(B, F, i, light, features, scene)
            rec.light(light)
    img = composite_result(C, A, F.background)
    B.synchronize()
    return B.to_numpy(xp.reshape(img, (H, W, 3))).astype(np.float32), rec.out


class _Recorder:
    """Records stage buffers per slice when a trace is asked for."""

    def __init__(self, B, trace, hw, F):
        self.B, self.hw, self.F = B, hw, F
        self.want = set(trace or ())
        self.out = {} if trace else None

    def _on(self, key):
        return "all" in self.want or key in self.want

    def eye(self, C, A):
        if self.out is None or not self._on("eye_buffer"):
            return
        H, W = self.hw
        self.out.setdefault("eye_buffer", []).append(
            (self.B.to_numpy(C).reshape(H, W, -1).copy(), self.B.to_numpy(A).reshape(H, W, -1).copy()))

    def light(self, light):
        if self.out is None:
            return
        R = (self.F.light.res_v, self.F.light.res_u)
        if self._on("light_buffer"):
            self.out.setdefault("light_buffer", []).append(
                self.B.to_numpy(light.D).reshape(*R, -1).copy())
        if light.I is not None and self._on("indirect_buffer"):
            self.out.setdefault("indirect_buffer", []).append(
                self.B.to_numpy(light.I).reshape(*R, 3).copy())
