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

import importlib
from typing import Optional

import numpy as np
from tqdm import tqdm

from volgi.features import Features
from volgi.medium import GridMedium
from volgi.errors import MethodError
from volgi.models import has_params, model_params
from volgi.registry import METHODS, light_class
from volgi.results import RenderResult
from volgi.scene import Scene

from .backend import Backend
from .compositing import composite_over, composite_result, composite_under
from .frame import Frame, setup_frame
from .geometry import eye_rays_on_slice, ray_forward
from .sampling import sample_albedo, trilinear
from .shading import P_INDIRECT, surface_shading
from .transfer import slice_opacity


def draw_slice(B: Backend, F: Frame, i: int, light, C, T, method: str, features: Features,
               scene: Scene):
    """Eye pass of slice ``i``: sample, shade with the light that reached the
    slice, composite into the eye buffer ``(C, T)`` (colour and transmittance,
    see :mod:`cpu_reference.compositing`). ``light``: the state of the
    method's light model (:func:`light_model`), None when the light reaches
    every sample unattenuated. Returns the new buffer."""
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
    local = METHODS[method].kind == "local"
    if features.scattering or local:
        albedo = sample_albedo(xp, M.albedo, M.albedo_const, M.shape, g)
    if local:
        # local colour only: what the sample would scatter of unshadowed light,
        # sun and ambient, isotropically; no light transport, no phase function.
        s = s + albedo * (F.E * P_INDIRECT + F.ambient)
    elif features.scattering:
        p = xp.take(E.phase, idx, axis=0) if E.phase is not None else P_INDIRECT
        if light is not None:
            tu = xp.take(E.uv0[0], idx) + t * xp.take(E.duv[0], idx)
            tv = xp.take(E.uv0[1], idx) + t * xp.take(E.duv[1], idx)
            L_direct = light.direct(B, F, idx, t, tu, tv)
            s_vol = light.in_scattered(B, F, i, idx, g, tu, tv, L_direct, albedo, p, scene)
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


def light_model(method: str):
    """The light-state class of ``method`` (its registry entry's ``light.cpu``,
    :class:`volgi.registry.LightModelInfo`)."""
    info = METHODS[method].light
    if info is None:
        raise MethodError(f"method: {method} has no light model")
    if info.module:
        importlib.import_module(f"{__package__}.{info.module}")   # its classes register
    return light_class("cpu", info)


def render_half_angle(scene: Scene, medium: GridMedium, B: Backend, features: Features, *,
                      method: str, trace: Optional[set] = None, progress: bool = False,
                      params: Optional[dict] = None, **options) -> RenderResult:
    """Render one frame by half-angle slicing (the ``cpu`` entry of the slicer
    methods, with the signature of every entry: :func:`gpu_warp.slicer.render_half_angle`
    takes the same, a Warp device for ``B``).

    ``params``: coefficients of the method's light model over its defaults
    (:func:`volgi.models.model_params`).

    Returns
    -------
    RenderResult
        ``image`` (H, W, 3) NumPy float32 linear radiance; ``trace``: stage
        name -> list of NumPy arrays per slice, or None; ``info["modelled"]``:
        the light model and its build-time constants.
    """
    if options:
        raise MethodError(f"options: the CPU reference takes none of {sorted(options)}")
    img, rec = render_half_angle_array(B, scene, medium, method, features, trace, progress,
                                       params)
    H, W = scene.camera.height, scene.camera.width
    image = B.to_numpy(B.xp.reshape(img, (H, W, 3))).astype(np.float32)
    return RenderResult(image, features, trace=rec,
                        info={"modelled": _modelled(method, features, params)})


def _modelled(method: str, features: Features, params) -> dict:
    light = METHODS[method].light if features.light_pass else None
    if light is None:
        return {"light_model": None}
    P = model_params(method, params) if has_params(method) else {}
    return {"light_model": light.name, **light_model(method).modelled(P)}


def render_half_angle_array(B: Backend, scene: Scene, medium: GridMedium, method: str,
                            features: Features, trace: Optional[set] = None,
                            progress: bool = False, params: Optional[dict] = None):
    """:func:`render_half_angle`'s ``(P, 3)`` image as a backend array (a Torch
    tensor keeps its autograd graph, for calibration), and its trace."""
    xp = B.xp
    n = scene.render.slices
    use_light = features.light_pass
    F = setup_frame(B, scene, medium, features, n, light_buffer=use_light, light_pass=use_light)
    H, W = F.shape_hw
    P = H * W
    ce = 3 if F.medium.extinction is not None else 1
    C = xp.zeros((P, 3), dtype=B.dtype, device=B.device)                   # eye colour
    T = xp.ones((P, ce), dtype=B.dtype, device=B.device)                   # eye transmittance
    light = None
    if use_light:
        coef = model_params(method, params) if has_params(method) else {}
        light = light_model(method).initial_light(B, F, features, coef, scene)
    rec = _Recorder(B, trace, (H, W), F)
    it = range(n)
    if progress:        # a caller that slices for another method names it (a str)
        it = tqdm(it, desc=progress if isinstance(progress, str) else f"{method} slices",
                  leave=False)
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
        for key, buf in light.slots().items():
            if self._on(key):
                self.out.setdefault(key, []).append(self.B.to_numpy(buf).reshape(*R, -1).copy())
