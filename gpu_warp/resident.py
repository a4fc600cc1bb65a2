"""A medium resident on a Warp device (the twin of :mod:`cpu_reference.resident`).

:class:`WarpResident` uploads the medium once (:func:`gpu_warp.medium_grid.upload_medium`)
and derives on the device, from the device extinction, everything else a
frame reads: the majorant grid (:func:`gpu_warp.majorant.majorant_grid_device`),
the gradient volume, the photon grid's cell masses. Each is built on its first
use and kept (:meth:`volgi.resident.ResidentState.part`); a frame passes no
array of the medium between host and device. The host medium is read only at
the build, for its upload.
"""
from __future__ import annotations

import numpy as np

from volgi.features import Features
from volgi.medium import GridMedium
from volgi.resident import ResidentState

from .device import init_warp, warp_device
from .majorant import DEFAULT_BLOCK, REGULAR_DEPTH, MajorantGrid, block_side, upload_majorant
from .medium_grid import MediumGrid, sigma_texture, upload_medium

wp = init_warp()


class WarpResident(ResidentState):
    """The medium on Warp ``device``: the full :class:`MediumGrid` (every grid
    the medium has) and, on demand, the slicer's plan of it, the majorant grids,
    the gradient volume and the sigma texture."""

    def check_medium(self, medium: GridMedium) -> None:
        """The extinction checked where it was uploaded (one reduction on the
        device, :mod:`gpu_warp.medium_check`): the build reads the host volume
        only to copy it."""
        self.grid()

    def build_all(self, scene) -> None:
        self.grid()
        self.majorant()

    def grid(self, features: Features | None = None) -> MediumGrid:
        """The medium on the device; with ``features`` the slicer's plan: the
        same arrays, with dummies for the grids it does not sample and the
        gradient volume when it shades surfaces."""
        full = self.part(("medium",), lambda: upload_medium(self.medium, self.device,
                                                            check="device"))
        if features is None:
            return full
        key = ("plan", bool(features.heterogeneous_albedo), bool(features.emission),
               bool(features.surfaces))
        return self.part(key, lambda: self._plan(full, *key[1:]))

    def _plan(self, full: MediumGrid, albedo: bool, emission: bool, surfaces: bool):
        m = MediumGrid()
        for name in ("sigma_t", "albedo", "emission", "grad", "g_ref", "box_min", "box_max",
                     "inv_voxel", "extinction", "albedo_const", "sigma_t_max"):
            setattr(m, name, getattr(full, name))
        dummy = wp.zeros((1, 1, 1), dtype=wp.vec3, device=self.device)
        if not (albedo and self.medium.albedo is not None):
            m.albedo = dummy
        if not (emission and self.medium.emission is not None):
            m.emission = dummy
        if surfaces:
            m.grad, m.g_ref = self.gradient()
        return m

    def gradient(self):
        """``(grad, g_ref)``: the normalised gradient volume on the device
        (:func:`gradient_volume_device`)."""
        return self.part(("gradient",), lambda: gradient_volume_device(
            self.grid().sigma_t, self.medium.voxel_size))

    def majorant(self, block: int = DEFAULT_BLOCK,
                 regular_depth: float = REGULAR_DEPTH) -> MajorantGrid:
        """The majorant grid of ``block`` voxels a side, reduced on the device."""
        side = block_side(self.medium.sigma_t.shape, block)
        return self.part(("majorant", side, float(regular_depth)), lambda: upload_majorant(
            self.medium, self.device, side, regular_depth, sigma=self.grid().sigma_t))

    def texture(self):
        """``sigma_t`` as a hardware-filtered ``wp.Texture3D`` (built from the
        device array: no host copy)."""
        return self.part(("texture",), lambda: sigma_texture(self.grid().sigma_t))


@wp.func
def central_gradient(sig: wp.array3d(dtype=float), k: int, j: int, i: int, h: wp.vec3d):
    """``d sigma / d(x, y, z)`` in float64: central differences inside,
    one-sided at the border (NumPy's ``np.gradient``)."""
    nz = sig.shape[0]
    ny = sig.shape[1]
    nx = sig.shape[2]
    i0 = wp.max(i - 1, 0)
    i1 = wp.min(i + 1, nx - 1)
    j0 = wp.max(j - 1, 0)
    j1 = wp.min(j + 1, ny - 1)
    k0 = wp.max(k - 1, 0)
    k1 = wp.min(k + 1, nz - 1)
    gx = (wp.float64(sig[k, j, i1]) - wp.float64(sig[k, j, i0])) / (h[0] * wp.float64(i1 - i0))
    gy = (wp.float64(sig[k, j1, i]) - wp.float64(sig[k, j0, i])) / (h[1] * wp.float64(j1 - j0))
    gz = (wp.float64(sig[k1, j, i]) - wp.float64(sig[k0, j, i])) / (h[2] * wp.float64(k1 - k0))
    return wp.vec3d(gx, gy, gz)


@wp.kernel(enable_backward=False)
def gradient_max_kernel(sig: wp.array3d(dtype=float), h: wp.vec3d,
                        mag: wp.array(dtype=wp.float64)):
    k, j, i = wp.tid()
    wp.atomic_max(mag, 0, wp.length(central_gradient(sig, k, j, i, h)))


@wp.kernel(enable_backward=False)
def gradient_kernel(sig: wp.array3d(dtype=float), h: wp.vec3d, mag: wp.array(dtype=wp.float64),
                    out: wp.array3d(dtype=wp.vec3)):
    k, j, i = wp.tid()
    g = central_gradient(sig, k, j, i, h) / mag[0]
    out[k, j, i] = wp.vec3(float(g[0]), float(g[1]), float(g[2]))


def gradient_volume_device(sigma, voxel_size):
    """:func:`volgi.transfer_functions.gradient_volume` on the device, in
    float64 as there: ``(grad, g_ref)``, the gradient divided by its largest
    magnitude and ``g_ref`` 0.25 (1.0 and the zero gradient where the largest
    magnitude is zero or not finite, or a side has one voxel)."""
    shape = tuple(int(s) for s in sigma.shape)
    out = wp.zeros(shape, dtype=wp.vec3, device=sigma.device)
    if min(shape) < 2:
        return out, 1.0
    h = wp.vec3d(*[float(v) for v in voxel_size])
    mag = wp.zeros(1, dtype=wp.float64, device=sigma.device)
    wp.launch(gradient_max_kernel, dim=shape, inputs=[sigma, h, mag], device=sigma.device)
    gmax = float(mag.numpy()[0])
    if not gmax > 0 or not np.isfinite(gmax):
        return out, 1.0
    wp.launch(gradient_kernel, dim=shape, inputs=[sigma, h, mag, out], device=sigma.device)
    return out, 0.25


def make_resident(medium: GridMedium, backend: str) -> WarpResident:
    """The family's ``resident`` hook (:func:`volgi.registry.register_family`)."""
    return WarpResident(medium, warp_device(backend))


def memory_bytes(backend: str):
    """The device's memory: a CUDA card's total, or None on the CPU device
    (the scene loader already held the host estimate to physical memory)."""
    dev = wp.get_device(warp_device(backend))
    return int(dev.total_memory) if dev.is_cuda else None


def resident_for(medium: GridMedium, device: str, state=None) -> WarpResident:
    """``state``, or for a stage function called without one (a test, a
    study) a fresh state of ``medium`` on ``device``, built now."""
    if state is not None:
        return state
    return WarpResident(medium, device)
