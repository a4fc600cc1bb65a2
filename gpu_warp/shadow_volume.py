"""The shadow-volume baseline in Warp (mirrors :mod:`cpu_reference.shadow_volume`).

1. :func:`sweep_shadow_volume`: ``sweep_light_buffer_kernel`` (one thread per
   light texel) on slices perpendicular to ``w_l`` stores the light reaching
   every plane, an ``(N, R*R, C)`` light-attenuation volume.
2. The eye pass slices perpendicular to ``d_v``, front to back, and reads the
   direct light of each sample trilinearly from that volume
   (``lookup_direct`` with ``shadow_volume=True``): ``draw_slice_kernel`` per
   slice (version 1) or the ``draw_slices_kernel`` sweep (version 2).
"""
import numpy as np

from volgi.camera import camera_frame
from volgi.features import Features
from volgi.medium import GridMedium
from volgi.scene import Scene

from .device import init_warp
from .frame import FrameStage, LightTexels, setup_frame, setup_light_texels_kernel
from .geometry import FrameConsts
from .methods import render_with_renderer
from .slicer import HalfAngleRenderer

wp = init_warp()


def sweep_shadow_volume(sweep_kernel, fcs_light, sigma, texels: LightTexels, D, device: str):
    """Light sweep: the light rays of the light frame ``fcs_light`` (slices
    perpendicular to ``w_l``) through every slice; plane ``k`` of ``D``
    receives the light reaching light-slice ``k``."""
    n_texels = texels.slice_range.shape[0]
    wp.launch(setup_light_texels_kernel, dim=n_texels, device=device, inputs=[fcs_light, texels])
    wp.launch(sweep_kernel, dim=n_texels, device=device, inputs=[fcs_light, sigma, texels, D])


class ShadowVolumeRenderer(HalfAngleRenderer):
    """Light sweep into a volume, then a view-aligned eye pass."""

    shadow_volume = True

    def __init__(self, scene: Scene, medium: GridMedium, method: str, device: str,
                 features: Features, version: int = 2, graph: bool = True, params=None,
                 state=None):
        no_indirect = Features(**{**features.as_dict(), "indirect": False})
        super().__init__(scene, medium, "shadow_volume", device, no_indirect, version=version,
                         graph=graph, params=params, state=state)
        self.fcs_light = wp.zeros(1, dtype=FrameConsts, device=device)
        self.stage_light = FrameStage()

    def _light_slots(self) -> int:
        return self.n          # plane k holds the light reaching light-slice k

    def _update_frame(self, scene: Scene):
        w_l = np.asarray(scene.light.direction, np.float64)
        _, light_slicing = setup_frame(scene, self.medium, self.n, slice_dir=w_l,
                                       stage=self.stage_light)
        d_v = camera_frame(scene.camera).forward
        fc, _ = setup_frame(scene, self.medium, self.n, slice_dir=d_v, light_pass=self.spec.light,
                            shadow_planes=(light_slicing.s[0], light_slicing.dh),
                            stage=self.stage)
        self.stage.upload(self.fcs)
        self.stage_light.upload(self.fcs_light)
        self._fc_host = fc

    def _launch_frame(self, recorder=None):
        if self.spec.light:
            sweep_shadow_volume(self.kernels["sweep"], self.fcs_light, self.sigma,
                                self.texels, self.D, self.device)
        self._setup_eye_rays()
        if self.version == 1:
            self._launch_per_slice(recorder, light_pass=False)
        else:
            self._launch_eye_sweep()


def render_shadow_volume(scene: Scene, medium: GridMedium, device: str, features: Features, *,
                         method: str, trace=None, progress=False, **options):
    """Render one frame with the shadow-volume baseline (the ``warp`` entry of
    ``shadow_volume``; mirrors :func:`cpu_reference.shadow_volume.render_shadow_volume`)."""
    return render_with_renderer(ShadowVolumeRenderer, scene, medium, device, features,
                                method=method, trace=trace, progress=progress, **options)
