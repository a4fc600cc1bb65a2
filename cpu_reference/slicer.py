"""Half-angle slicing: the readable reference of every stage.

``docs/ALGORITHM.md`` sections 3 and 4. One frame is:

1. :func:`cpu_reference.frame.setup_frame`: half vector ``h`` and compositing
   order, slice planes, the light frame (:func:`volgi.frame.setup_slicing`),
   per-pixel and per-texel ray terms, the uploaded medium.
2. For each slice ``i`` in light order:
   a. :func:`draw_slice` (eye pass): intersect eye rays with slice ``i``, sample,
      read the light that reached slice ``i``, shade, composite into the eye buffer.
   b. :func:`cpu_reference.light_buffer.draw_slice_light_view` (light pass):
      attenuate the light buffer by slice ``i`` (and blur + chromatically
      attenuate the indirect buffer). Reads the old buffers, returns new ones
      (ping-pong).
3. :func:`cpu_reference.compositing.composite_result`: over the background.

The stage names follow the half-angle vocabulary of NVIDIA's smokeParticles
sample (``calcVectors``, ``drawSlice``, ``drawSliceLightView``,
``blurLightBuffer``, ``compositeResult``); ``gpu_warp/`` has each stage under
the same name in the file of the same name. Every array here is made through
the backend's array namespace ``xp``, so the same code runs on NumPy and on
Torch (CPU or CUDA).

Only the features in the :class:`volgi.features.Features` plan are modelled:
no light pass without shadows, one light channel unless extinction is
chromatic, no phase evaluation for isotropic media, no indirect buffer
without multiple scattering.
"""
from __future__ import annotations

from typing import Optional

import numpy as np
from tqdm import tqdm

from volgi.features import Features
from volgi.medium import GridMedium
from volgi.models import PARAMS as MODEL_PARAMS
from volgi.models import model_params
from volgi.scene import Scene

from .backend import Backend
from .compositing import composite_over, composite_result, composite_under
from .frame import Frame, setup_frame
from .geometry import eye_rays_on_slice, ray_forward
from .light_buffer import LightState
from .light_models import initial_light
from .two_stream import initial_two_stream
from .sampling import sample_albedo, trilinear
from .shading import P_INDIRECT, surface_shading
from .transfer import slice_opacity


def draw_slice(B: Backend, F: Frame, i: int, light: Optional[LightState], C, T,
               method: str, features: Features, scene: Scene):
    """Eye pass of slice ``i``: sample, shade with the light that reached the
    slice, composite into the eye buffer ``(C, T)`` (colour and transmittance,
    see :mod:`cpu_reference.compositing`). ``light`` is None when the light
    reaches every sample unattenuated. Returns the new buffer."""
    xp, E, M = B.xp, F.eye, F.medium
    s_i = float(F.slicing.s[i])
    idx = xp.nonzero((E.s_lo <= s_i) & (E.s_hi >= s_i))[0]
    if idx.shape[0] == 0:
        return C, T
    t = xp.astype(eye_rays_on_slice(xp.take(E.o_dot_h, idx), xp.take(E.d_dot_h, idx), s_i),
                  B.dtype)
    g = [xp.take(E.g0[k], idx) + t * xp.take(E.gd[k], idx) for k in range(3)]
    sigma = trilinear(xp, M.sigma, M.shape, g[0], g[1], g[2])               # (P',)
    alpha = slice_opacity(sigma, xp.take(E.ds, idx), M.extinction)          # (P', 1|3)
    s = xp.zeros((idx.shape[0], 3), dtype=B.dtype, device=B.device)
    if features.scattering or method == "emission_absorption":
        albedo = sample_albedo(xp, M.albedo, M.albedo_const, M.shape, g)
    if method == "emission_absorption":
        # local colour only: what the sample would scatter of unshadowed light,
        # sun and ambient, isotropically; no light transport, no phase function.
        s = s + albedo * (F.E * P_INDIRECT + F.ambient)
    elif features.scattering:
        p = xp.take(E.phase, idx, axis=0) if E.phase is not None else P_INDIRECT
        if light is not None:
            tu = xp.take(E.uv0[0], idx) + t * xp.take(E.duv[0], idx)
            tv = xp.take(E.uv0[1], idx) + t * xp.take(E.duv[1], idx)
            L_direct = light.direct(B, F, idx, t, tu, tv)
            s_vol = light.in_scattered(B, F, i, idx, tu, tv, L_direct, albedo, p, scene)
        else:
            L_direct = xp.ones((idx.shape[0], 1), dtype=B.dtype, device=B.device)
            s_vol = p * L_direct
        s = albedo * F.E * s_vol
        if features.ambient:
            s = s + albedo * F.ambient
        if features.surfaces:
            grad = trilinear(xp, M.grad, M.shape, g[0], g[1], g[2], channels=3)
            s = surface_shading(xp, grad, M.g_ref, scene.light.direction,
                                xp.take(E.dir, idx, axis=0), albedo, F.E, L_direct,
                                scene.render.surface_shading, s, F.ambient)
    if features.emission and M.emission is not None:
        s = s + trilinear(xp, M.emission, M.shape, g[0], g[1], g[2], channels=3)
    elif features.emission and scene.medium.emission is not None:
        s = s + B.asarray(np.asarray(scene.medium.emission))
    c = alpha * s                                                           # premultiplied
    Ci, Ti = xp.take(C, idx, axis=0), xp.take(T, idx, axis=0)
    forward = ray_forward(xp.take(E.d_dot_h, idx))                          # (P',) bool
    n_forward = int(xp.sum(xp.astype(forward, xp.int64)))
    if n_forward == idx.shape[0]:
        Ci, Ti = composite_under(Ci, Ti, c, alpha)
    elif n_forward == 0:
        Ci, Ti = composite_over(Ci, Ti, c, alpha)
    else:   # a wide-angle view from inside: rays meet the slices in both orders
        Cu, Tu = composite_under(Ci, Ti, c, alpha)
        Co, To = composite_over(Ci, Ti, c, alpha)
        Ci, Ti = xp.where(forward[:, None], Cu, Co), xp.where(forward[:, None], Tu, To)
    C[idx] = Ci
    T[idx] = Ti
    return C, T


def render_half_angle(B: Backend, scene: Scene, medium: GridMedium, method: str,
                      features: Features, trace: Optional[set] = None, progress: bool = False,
                      params: Optional[dict] = None):
    """Render one frame by half-angle slicing.

    ``params``: coefficients of a fast multiple-scattering model
    (:func:`volgi.models.model_params`; ``octaves``, ``multiple_ec``).

    Returns
    -------
    image : (H, W, 3) NumPy float32 linear radiance
    trace : dict of stage name -> list of NumPy arrays per slice, or None
    """
    img, rec = render_half_angle_array(B, scene, medium, method, features, trace, progress,
                                       params)
    H, W = scene.camera.height, scene.camera.width
    return B.to_numpy(B.xp.reshape(img, (H, W, 3))).astype(np.float32), rec


def render_half_angle_array(B: Backend, scene: Scene, medium: GridMedium, method: str,
                            features: Features, trace: Optional[set] = None,
                            progress: bool = False, params: Optional[dict] = None):
    """:func:`render_half_angle` returning the backend's ``(P, 3)`` image array
    (a Torch tensor keeps its autograd graph, for calibration)."""
    xp = B.xp
    n = scene.render.slices
    use_light = features.light_pass
    F = setup_frame(B, scene, medium, features, n, light_buffer=use_light, light_pass=use_light)
    H, W = F.shape_hw
    P = H * W
    ce = 3 if F.medium.extinction is not None else 1
    cl = 3 if F.medium.extinction_light is not None else 1
    C = xp.zeros((P, 3), dtype=B.dtype, device=B.device)                   # eye colour
    T = xp.ones((P, ce), dtype=B.dtype, device=B.device)                   # eye transmittance
    light = None
    if use_light and method in MODEL_PARAMS:
        init = initial_two_stream if method == "two_stream" else initial_light
        light = init(B, F, method, cl, model_params(method, params), scene)
    elif use_light:
        Q = F.light.res_u * F.light.res_v
        light = LightState(xp.ones((Q, cl), dtype=B.dtype, device=B.device),
                           xp.ones((Q, 3), dtype=B.dtype, device=B.device)
                           if features.indirect else None)
    rec = _Recorder(B, trace, (H, W), F)
    it = range(n)
    if progress:
        it = tqdm(it, desc=f"{method} slices", leave=False)
    for i in it:
        C, T = draw_slice(B, F, i, light, C, T, method, features, scene)
        rec.eye(C, T)
        if use_light:
            light = light.next_slice(B, F, i, scene)
            rec.light(light)
    img = composite_result(C, T, F.background)
    B.synchronize()
    return img, rec.out


class _Recorder:
    """Records stage buffers per slice when a trace is asked for."""

    def __init__(self, B, trace, hw, F):
        self.B, self.hw, self.F = B, hw, F
        self.want = set(trace or ())
        self.out = {} if trace else None

    def _on(self, key):
        return "all" in self.want or key in self.want

    def eye(self, C, T):
        if self.out is None or not self._on("eye_buffer"):
            return
        H, W = self.hw
        self.out.setdefault("eye_buffer", []).append(
            (self.B.to_numpy(C).reshape(H, W, -1).copy(),
             self.B.to_numpy(T).reshape(H, W, -1).copy()))

    def light(self, light):
        if self.out is None:
            return
        R = (self.F.light.res_v, self.F.light.res_u)
        tau = getattr(light, "tau", None)            # the octaves' light buffer
        if tau is not None and self._on("optical_depth"):
            self.out.setdefault("optical_depth", []).append(
                self.B.to_numpy(tau).reshape(*R, -1).copy())
        if tau is None and self._on("light_buffer"):
            self.out.setdefault("light_buffer", []).append(
                self.B.to_numpy(light.D).reshape(*R, -1).copy())
        if light.I is not None and self._on("indirect_buffer"):
            self.out.setdefault("indirect_buffer", []).append(
                self.B.to_numpy(light.I).reshape(*R, 3).copy())
