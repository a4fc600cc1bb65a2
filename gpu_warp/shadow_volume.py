"""The shadow-volume baseline in Warp (mirrors :mod:`cpu_reference.shadow_volume`).

1. ``sweep_shadow_volume``: ``sweep_light_volume_kernel`` (one thread per light
   texel) slices perpendicular to ``w_l`` and stores the light reaching every
   plane, an ``(N, R*R, C)`` light-attenuation volume.
2. The eye pass slices perpendicular to ``d_v``, front to back, and reads the
   direct light of each sample trilinearly from that volume
   (``trilinear_slots``): ``draw_slice_kernel`` per slice (version 1) or the
   ``draw_slices_kernel`` sweep (version 2), specialised with
   ``shadow_volume=True``.
"""
import numpy as np

from volgi.camera import camera_frame
from volgi.features import Features
from volgi.medium import GridMedium
from volgi.scene import Scene

from .backend import buffer_dtype, upload_medium
from .device import init_warp
from .geometry import FrameConsts, frame_consts, setup_frame_kernel, setup_light_texels_kernel
from .phase import PhaseParams, phase_params
from .methods import render_with_renderer
from .slicer import HalfAngleRenderer, _Recorder, build_kernels, kernel_spec

wp = init_warp()


class ShadowVolumeRenderer(HalfAngleRenderer):
    """Light sweep into a volume, then a view-aligned eye pass."""

    def __init__(self, scene: Scene, medium: GridMedium, method: str, device: str,
                 features: Features, version: int = 2, graph: bool = True):
        no_indirect = Features(**{**features.as_dict(), "indirect": False})
        super().__init__(scene, medium, "shadowed", device, no_indirect, version=version,
                         graph=graph)
        self.method = "shadow_volume"
        r = scene.render
        self.spec = kernel_spec(scene, medium, "shadow_volume", no_indirect, r.sampler,
                                r.precision, shadow_volume=True)
        self.kernels = build_kernels(self.spec)
        self.fcs_light = wp.zeros(1, dtype=FrameConsts, device=device)
        if self.spec.light:   # N planes: plane k holds the light reaching light-slice k
            self.D = wp.zeros((self.n, self.Q, self.CH), dtype=buffer_dtype(r.precision),
                              device=device)

    def _update_frame(self, scene: Scene):
        w_l = np.asarray(scene.light.direction, np.float64)
        fl, _, s_l, _ = frame_consts(scene, self.medium, self.n, slice_dir=w_l, with_light=True)
        d_v = camera_frame(scene.camera).forward
        fc, vec, s, lf = frame_consts(scene, self.medium, self.n, slice_dir=d_v,
                                      with_light=self.spec.light)
        fc.g_ref = self.wm.g_ref
        fc.sv_s0, fc.sv_dh = float(s_l[0]), float(fl.dh)
        self.frame_vectors = vec
        wp.copy(self.fcs, wp.array([fc], dtype=FrameConsts, device="cpu"))
        wp.copy(self.fcs_light, wp.array([fl], dtype=FrameConsts, device="cpu"))
        self._fc_host = fc

    def _launch_frame(self, recorder=None):
        kn, dev, n = self.kernels, self.device, self.n
        if self.spec.light:   # sweep_shadow_volume
            wp.launch(setup_light_texels_kernel, dim=self.Q, device=dev,
                      inputs=[self.fcs_light, self.tex["tex_range"], self.tex["tex_g0"],
                              self.tex["tex_gs"]])
            wp.launch(kn["sweep_light_volume"], dim=self.Q, device=dev,
                      inputs=[self.fcs_light, self.wm.sigma, self.tex["tex_range"],
                              self.tex["tex_g0"], self.tex["tex_gs"], self.D])
        wp.launch(setup_frame_kernel, dim=self.P, device=dev,
                  inputs=[self.fcs] + [self.pix[k] for k in ("pix_range", "pix_oh", "pix_g0",
                                                             "pix_gd", "pix_l", "pix_ds",
                                                             "pix_dir", "pix_wl")])
        if self.version == 1:
            self.C.zero_()
            self.A.fill_(1.0)
            for i in range(n):
                wp.launch(kn["draw_slice"], dim=self.P, device=dev,
                          inputs=[self.fcs, self.phase, i, 0] + self._args_eye()
                          + [self.C, self.A])
                if recorder is not None:
                    recorder.eye(self.C, self.A)
            wp.launch(kn["composite_result"], dim=self.P, device=dev,
                      inputs=[self.fcs, self.C, self.A, self.image])
            return
        wp.launch(kn["draw_slices"], dim=self.P, device=dev,
                  inputs=[self.fcs, self.phase] + self._args_eye() + [self.image])


def render_shadow_volume(scene: Scene, medium: GridMedium, device: str, features: Features, *,
                         method: str, trace=None, progress=False, **options):
    """Render one frame with the shadow-volume baseline (the ``warp`` entry of
    ``shadow_volume``; mirrors :func:`cpu_reference.shadow_volume.render_shadow_volume`)."""
    return render_with_renderer(ShadowVolumeRenderer, scene, medium, device, features,
                                method=method, trace=trace, progress=progress, **options)

