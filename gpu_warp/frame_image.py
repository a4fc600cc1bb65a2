"""A frame's image kept on the device until it is asked for.

A timed frame ends with its kernels, not with a copy to the host: the image
stays where it was made, is checked for finite values there (one counter read
back), and crosses to the host on the first read of
:attr:`volgi.results.RenderResult.image` (:meth:`DeviceImage.fetch`).
"""
from __future__ import annotations

import numpy as np

from .device import init_warp

wp = init_warp()


@wp.kernel(enable_backward=False)
def count_nonfinite_kernel(img: wp.array(dtype=wp.vec3), count: wp.array(dtype=int)):
    i = wp.tid()
    v = img[i]
    if not (wp.isfinite(v[0]) and wp.isfinite(v[1]) and wp.isfinite(v[2])):
        wp.atomic_add(count, 0, 1)


@wp.kernel(enable_backward=False)
def add_images_kernel(a: wp.array(dtype=wp.vec3), b: wp.array(dtype=wp.vec3),
                      out: wp.array(dtype=wp.vec3)):
    i = wp.tid()
    out[i] = a[i] + b[i]


class DeviceImage:
    """``(H, W)`` pixels of RGB in a flat ``wp.array(dtype=wp.vec3)``."""

    def __init__(self, pixels, hw):
        self.pixels = pixels.flatten() if pixels.ndim > 1 else pixels
        self.hw = tuple(hw)

    def nonfinite(self) -> int:
        """How many pixels hold NaN or inf (counted on the device)."""
        count = wp.zeros(1, dtype=int, device=self.pixels.device)
        wp.launch(count_nonfinite_kernel, dim=self.pixels.shape[0], inputs=[self.pixels, count],
                  device=self.pixels.device)
        return int(count.numpy()[0])

    def check(self, what: str) -> "DeviceImage":
        bad = self.nonfinite()
        if bad:
            raise FloatingPointError(f"{what}: {bad} non-finite pixels")
        return self

    def __add__(self, other: "DeviceImage") -> "DeviceImage":
        out = wp.empty_like(self.pixels)
        wp.launch(add_images_kernel, dim=self.pixels.shape[0],
                  inputs=[self.pixels, other.pixels, out], device=self.pixels.device)
        return DeviceImage(out, self.hw)

    def fetch(self) -> np.ndarray:
        """The image on the host: ``(H, W, 3)`` float32."""
        return self.pixels.numpy().reshape(*self.hw, 3).astype(np.float32)
