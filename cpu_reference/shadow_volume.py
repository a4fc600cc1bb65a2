"""The shadow-volume baseline: sweep the light first, then the eye.

The slides' "shadow map for volume rendering" before half-angle slicing:

1. :func:`sweep_shadow_volume` slices the volume perpendicular to the light
   direction and stores the light that reaches every slice
   (:func:`cpu_reference.light_buffer.sweep_light_buffer`), a ``(N, R, R)``
   light-attenuation volume (memory: N times one light buffer).
2. The eye pass slices perpendicular to the view direction, front to back,
   and reads the direct light of each sample from that volume trilinearly
   (:meth:`ShadowVolume.direct`).

It needs two sweeps and a 3-D buffer where half-angle slicing needs one sweep
and a 2-D buffer; its light-space resolution along the light is exact slices.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from volgi.camera import camera_frame
from volgi.errors import MethodError
from volgi.features import Features
from volgi.medium import GridMedium
from volgi.registry import METHODS
from volgi.results import RenderResult
from volgi.scene import Scene

from .backend import Backend
from .compositing import composite_result
from .frame import Frame, setup_frame
from .light_buffer import LightState, sweep_light_buffer
from .sampling import trilinear
from .slicer import _Recorder, draw_slice


@dataclass(frozen=True)
class ShadowVolume:
    """The swept light: ``volume`` flattened ``(N * R * R, C)``; plane ``k``
    lies at ``dot(w_l, x) = s0 + k * dh`` and holds the light reaching it.
    ``I`` is None: the baseline carries no indirect light."""

    volume: object
    shape: tuple
    s0: float
    dh: float
    I: object = None

    def direct(self, B: Backend, F: Frame, idx, t, tu, tv):
        """Direct light at eye samples: trilinear in the volume at their
        projection and light-space depth ``dot(w_l, o + t d)`` (affine in ``t``)."""
        xp = B.xp
        depth = xp.take(F.eye.dot_wl[0], idx) + t * xp.take(F.eye.dot_wl[1], idx)
        gk = (depth - self.s0) / self.dh
        return trilinear(xp, self.volume, self.shape, tu, tv, gk, channels=self.volume.shape[1])

    def in_scattered(self, B: Backend, F: Frame, i: int, idx, g, tu, tv, L_direct, albedo, p,
                     scene: Scene):
        """Single scattering of the swept light: ``p L_direct``."""
        return p * L_direct


def sweep_shadow_volume(B: Backend, scene: Scene, medium: GridMedium, features: Features,
                        n_slices: int):
    """Light sweep: slices perpendicular to ``w_l``, light order; returns the
    :class:`ShadowVolume` and the light frame used."""
    xp = B.xp
    w_l = np.asarray(scene.light.direction, np.float64)
    FL = setup_frame(B, scene, medium, features, n_slices, slice_dir=w_l)
    ca = 3 if FL.medium.extinction_light is not None else 1
    Q = FL.light.res_u * FL.light.res_v
    light = LightState(xp.ones((Q, ca), dtype=B.dtype, device=B.device), None)
    vol = sweep_light_buffer(B, FL, light, scene, n_slices)            # (N * Q, C)
    sv = ShadowVolume(vol, (n_slices, FL.light.res_v, FL.light.res_u), float(FL.slicing.s[0]),
                      FL.slicing.dh)
    return sv, FL


def render_shadow_volume(scene: Scene, medium: GridMedium, B: Backend, features: Features, *,
                         method: str, trace=None, progress: bool = False, **options):
    """Render with the shadow-volume baseline; the signature and returns of
    :func:`cpu_reference.slicer.render_half_angle`."""
    if options:
        raise MethodError(f"options: the CPU reference takes none of {sorted(options)}")
    xp = B.xp
    n = scene.render.slices
    sv = None
    if features.light_pass:
        sv, _ = sweep_shadow_volume(B, scene, medium, features, n)
    d_v = camera_frame(scene.camera).forward
    F = setup_frame(B, scene, medium, features, n, slice_dir=d_v,
                    light_buffer=features.light_pass, light_pass=False)
    H, W = F.shape_hw
    ce = 3 if F.medium.extinction is not None else 1
    C = xp.zeros((H * W, 3), dtype=B.dtype, device=B.device)
    T = xp.ones((H * W, ce), dtype=B.dtype, device=B.device)     # transmittance
    rec = _Recorder(B, trace, (H, W), F)
    it = range(n)
    if progress:
        it = tqdm(it, desc="shadow_volume slices", leave=False)
    for i in it:
        C, T = draw_slice(B, F, i, sv, C, T, "shadowed", features, scene)
        rec.eye(C, T)
    img = composite_result(C, T, F.background)
    B.synchronize()
    image = B.to_numpy(xp.reshape(img, (H, W, 3))).astype(np.float32)
    return RenderResult(image, features, trace=rec.out,
                        info={"modelled": {"light_model": METHODS[method].light.name
                                                      if sv is not None else None}})
