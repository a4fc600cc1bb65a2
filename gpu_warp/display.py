"""A frame's display images made on its device: the sRGB bytes, the error map, its L2.

The explorer shows every frame as an 8-bit sRGB image beside its error map
against the truth and the relative L2 between them. In NumPy on the host that
is about 35 ms at 512^2 (:mod:`volgi_explore.display`), seven times a CUDA
frame of ``shadowed``. :class:`Display` runs the same arithmetic per pixel on a
Warp device, in float64 as the host does, and hands back bytes:

- :meth:`Display.srgb8`: :func:`volgi.imageio.to_srgb8` (exposure, NaN to 0,
  clip, the IEC 61966-2-1 curve, round half to even);
- :meth:`Display.compare`: :func:`bench.thumbnails.error_map` through
  :func:`bench.thumbnails.heat_rgb8` (``|L(image) - L(truth)| scale``, its
  log on the fixed range, the colour map's 256-entry table indexed as
  matplotlib does, ``int(t N)`` with ``t = 1`` the last), and the sums
  ``sum (truth - image)^2`` and ``sum truth^2`` of the relative L2.

A value on a rounding boundary may land one code apart from NumPy's (a power
or a logarithm one ulp apart); ``tests/test_display_device.py`` bounds it.
"""
from __future__ import annotations

import numpy as np

from .device import init_warp

wp = init_warp()

SRGB_BREAK = wp.constant(wp.float64(0.0031308))


@wp.func
def srgb_code(v: wp.float64):
    """One channel of :func:`volgi.imageio.to_srgb8`, linear ``v`` after the exposure."""
    lin = v
    if wp.isnan(lin):
        lin = wp.float64(0.0)
    lin = wp.clamp(lin, wp.float64(0.0), wp.float64(1.0))
    e = wp.float64(12.92) * lin
    if lin > SRGB_BREAK:
        e = wp.float64(1.055) * wp.pow(lin, wp.float64(1.0) / wp.float64(2.4)) - wp.float64(0.055)
    e = wp.clamp(e, wp.float64(0.0), wp.float64(1.0))
    return wp.uint8(int(wp.rint(e * wp.float64(255.0))))


@wp.kernel(enable_backward=False)
def srgb8_kernel(img: wp.array(dtype=wp.vec3), exposure: wp.float64,
                 out: wp.array2d(dtype=wp.uint8)):
    p = wp.tid()
    v = img[p]
    for c in range(3):
        out[p, c] = srgb_code(wp.float64(v[c]) * exposure)


@wp.kernel(enable_backward=False)
def heat_kernel(img: wp.array(dtype=wp.vec3), truth: wp.array(dtype=wp.vec3d),
                scale: wp.float64, lum: wp.vec3d, lo: wp.float64, hi: wp.float64,
                lut: wp.array2d(dtype=wp.uint8), out: wp.array2d(dtype=wp.uint8),
                sums: wp.array(dtype=wp.float64)):
    """Per pixel the error map's colour, and the relative L2's two sums."""
    p = wp.tid()
    v = img[p]
    t = truth[p]
    d = wp.vec3d(wp.float64(v[0]) - t[0], wp.float64(v[1]) - t[1], wp.float64(v[2]) - t[2])
    err = wp.abs(d[0] * lum[0] + d[1] * lum[1] + d[2] * lum[2]) * scale
    if wp.isnan(err):
        err = lo
    err = wp.clamp(err, lo, hi)
    f = (wp.log10(err) - wp.log10(lo)) / wp.log10(hi / lo)
    n = lut.shape[0]
    k = wp.min(int(f * wp.float64(float(n))), n - 1)
    for c in range(3):
        out[p, c] = lut[k, c]
    wp.atomic_add(sums, 0, d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    wp.atomic_add(sums, 1, t[0] * t[0] + t[1] * t[1] + t[2] * t[2])


class Display:
    """The display kernels on one Warp ``device``, with the error map's colour
    table (``lut``: ``(N, 3)`` uint8), range ``(lo, hi)`` and luminance weights."""

    def __init__(self, device: str, lut: np.ndarray, heat_range, luminance):
        self.device = device
        self.lut = wp.array(np.ascontiguousarray(lut, np.uint8), dtype=wp.uint8, device=device)
        self.lo, self.hi = (float(v) for v in heat_range)
        self.lum = wp.vec3d(*(float(v) for v in luminance))

    def _pixels(self, image: np.ndarray):
        flat = np.ascontiguousarray(image, np.float32).reshape(-1, 3)
        return wp.array(flat, dtype=wp.vec3, device=self.device)

    def upload_truth(self, truth: np.ndarray):
        """A truth image on the device, float64 (once per truth state)."""
        flat = np.ascontiguousarray(truth, np.float64).reshape(-1, 3)
        return wp.array(flat, dtype=wp.vec3d, device=self.device)

    def srgb8(self, image: np.ndarray, exposure: float) -> np.ndarray:
        """``(H, W, 3)`` uint8 sRGB of linear ``image`` at ``exposure``."""
        h, w = image.shape[:2]
        out = wp.empty((h * w, 3), dtype=wp.uint8, device=self.device)
        wp.launch(srgb8_kernel, dim=h * w, device=self.device,
                  inputs=[self._pixels(image), wp.float64(float(exposure)), out])
        return out.numpy().reshape(h, w, 3)

    def compare(self, image: np.ndarray, truth_device, scale: float):
        """``(heat rgb8 (H, W, 3), sum (truth - image)^2, sum truth^2)`` of
        ``image`` against the uploaded truth (:meth:`upload_truth`), the map at
        ``scale``."""
        h, w = image.shape[:2]
        out = wp.empty((h * w, 3), dtype=wp.uint8, device=self.device)
        sums = wp.zeros(2, dtype=wp.float64, device=self.device)
        wp.launch(heat_kernel, dim=h * w, device=self.device,
                  inputs=[self._pixels(image), truth_device, wp.float64(float(scale)), self.lum,
                          wp.float64(self.lo), wp.float64(self.hi), self.lut, out, sums])
        d2, t2 = (float(v) for v in sums.numpy())
        return out.numpy().reshape(h, w, 3), d2, t2
