"""The light pass of kernel versions 2 and 3: every slot of the light volume.

:class:`LightPass` fills the ``(N + 1, R*R, C)`` direct light ``D`` (and the
indirect ``I``) of a :class:`gpu_warp.slicer.HalfAngleRenderer` before its eye
sweep reads them, with the launches of its version:

- version 2: the light model's ``sweep`` kernel (one thread per texel walks
  every slice) for direct light alone; with an indirect buffer (the blur needs
  neighbours) one ``next_slice`` launch per slice;
- version 3: the scan of :mod:`gpu_warp.light_scan` for ``D`` (a model solved
  whole: its ``whole_scan``, e.g. :mod:`gpu_warp.two_stream_scan`), then, with an
  indirect buffer, :mod:`gpu_warp.light_fused`'s ``S`` slices per launch for
  ``I``; a frame whose blur reaches past the fused kernel's halo takes
  version 2's per-slice launches (:meth:`LightPass.update` says when the
  launch sequence changes, so that a captured graph is captured again).
"""
from volgi.scene import Scene

from .device import init_warp
from .frame import setup_frame
from .light_fused import FusedIndirect
from .light_scan import LightScan

wp = init_warp()


class LightPass:
    """The light pass of renderer ``rd`` (versions 2 and 3) with the kernels
    of its light model (``rd.spec.light_model``). ``fuse``: texels a side of a
    block's tile and slices per launch of the fused indirect pass;
    ``scan_chunk``: slices per chunk of the scan (None: fill the card)."""

    def __init__(self, rd, scene: Scene, fuse=(16, 8), scan_chunk=None):
        k = rd.spec
        model = k.light_model
        self.rd, self.scan, self.fused, self.fused_ok = rd, None, None, True
        if rd.version == 3 and k.light and model.solved_whole:
            # a model solved whole may scan its solve (None: its initial_light)
            self.scan = model.whole_scan and model.whole_scan(rd, scan_chunk)
        elif rd.version == 3 and k.light:
            self.scan = LightScan(k, rd.n + 1, rd.Q, rd.device, scan_chunk)
            if k.indirect:                       # the halo for the built scene's blur
                fc, _ = setup_frame(scene, rd.medium, rd.n)
                reach = FusedIndirect.reach(k, fc, rd.params, rd.tap_table(scene, fc))
                self.fused = FusedIndirect(k, rd.n, scene.render.light_buffer, rd.device,
                                           *fuse, reach=reach)

    def update(self, fc, tap_prop_host) -> bool:
        """A new frame's constants and tap table: whether the launch sequence
        changed (the fused pass's halo fits this frame's blur, or no longer)."""
        if self.fused is None:
            return False
        ok = self.fused.fits(FusedIndirect.reach(self.rd.spec, fc, self.rd.params,
                                                 tap_prop_host))
        changed, self.fused_ok = ok != self.fused_ok, ok
        return changed

    def _scanned(self) -> bool:
        return self.scan is not None and (self.fused is None or self.fused_ok)

    def launches(self) -> int:
        """Launches of the light pass of one frame (for the bench's floors)."""
        k, n = self.rd.spec, self.rd.n
        if not k.light:
            return 0
        if k.light_model.solved_whole:
            return self.scan.launches if self.scan is not None else 1
        if self._scanned():
            return self.scan.launches + (1 + self.fused.launches if self.fused else 0)
        return 2 + n if k.indirect else 1

    def launch(self):
        rd = self.rd
        k, dev = rd.spec, rd.device
        model = k.light_model
        if not k.light:
            return
        if model.solved_whole:
            if self.scan is not None:
                self.scan.launch()
            else:
                model.initial_light(rd)
            return
        if self._scanned():
            self.scan.launch(rd.fcs, rd.sigma, rd.texels, rd.D)
            if self.fused is not None:
                rd.I[0].fill_(model.indirect_start)
                self.fused.launch(rd.fcs, rd.sigma, rd.grid, rd.texels, rd.D, rd.I,
                                  rd.tap_prop, rd.models)
        elif k.indirect:
            # the blur needs neighbours: one launch per slice, slot i -> i + 1
            model.initial_light(rd)
            for i in range(rd.n):
                wp.launch(rd.kernels["next_slice"], dim=rd.Q, device=dev,
                          inputs=rd.light_args(i, i, i + 1))
        else:
            wp.launch(rd.kernels["sweep"], dim=rd.Q, device=dev,
                      inputs=[rd.fcs, rd.sigma, rd.texels, rd.D])
