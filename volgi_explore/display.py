"""What the page shows of a render: its images (BMP data URLs), the error map and its number.

The error map is the contact sheets' (:mod:`bench.contact`), made by
:func:`bench.thumbnails.error_map` and :func:`bench.thumbnails.heat_rgb8`:
per pixel ``|L(test) - L(truth)| / L_99.5(truth)`` on Rec. 709 luminance, in
false colour on the fixed logarithmic :data:`bench.contact.HEAT_RANGE` (1 is
an error as large as display white). The number beside it is
:func:`measure.metrics.rel_l2` (scikit-image's ``normalized_root_mse``), the
bench's relative L2.
"""
from __future__ import annotations

import base64
import io
from collections import OrderedDict
from typing import Callable, Optional

import numpy as np

from bench.contact import HEAT_CMAP, HEAT_RANGE
from measure.metrics import LUMINANCE, rel_l2, rel_l2_from_sums
from bench.thumbnails import error_map, heat_rgb8
from gpu_warp.display import Display
from volgi.imageio import to_srgb8

#: truth states a device display keeps uploaded
MAX_TRUTHS = 4


def kept(cache: OrderedDict, key, make: Callable, limit: int):
    """``cache[key]``, made by ``make()`` when missing, the newest ``limit`` kept
    (a view's per-truth-state parts: its scale, its image, its upload)."""
    if key not in cache:
        cache[key] = make()
        while len(cache) > limit:
            cache.popitem(last=False)
    return cache[key]


def image_bytes(rgb8: np.ndarray) -> bytes:
    """``(H, W, 3)`` uint8 as a BMP: lossless, decoded by every browser, and
    written in 0.4 ms at 512^2 where an uncompressed PNG took 23 ms (its row
    filters run at any compression level) of a frame's 30 ms budget; the page
    is local, so the bytes' size does not matter."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(rgb8[..., :3])).save(buf, format="BMP")
    return buf.getvalue()


def data_url(data: bytes) -> str:
    return "data:image/bmp;base64," + base64.b64encode(data).decode("ascii")


def image_url(image: np.ndarray, exposure: float) -> str:
    """Linear radiance as an sRGB data URL, at ``exposure`` (the pixels of ``volgi render``'s PNG)."""
    return data_url(image_bytes(to_srgb8(image, exposure)))


def colour_bar_url(width: int = 256, height: int = 10) -> str:
    """The error map's colour bar, left (``HEAT_RANGE[0]``) to right (``HEAT_RANGE[1]``)."""
    lo, hi = HEAT_RANGE
    row = np.logspace(np.log10(lo), np.log10(hi), width)
    return data_url(image_bytes(np.repeat(heat_rgb8(row)[None], height, axis=0)))


def compare(image: np.ndarray, truth: Optional[np.ndarray],
            scale: Optional[float] = None) -> tuple[Optional[str], Optional[float]]:
    """``(error map data URL, relative L2)`` against ``truth`` (None, None without one
    of the same shape); ``scale`` as :func:`bench.thumbnails.error_map`'s."""
    if truth is None or truth.shape != image.shape:
        return None, None
    heat = heat_rgb8(error_map(image, truth, scale))
    return data_url(image_bytes(heat)), rel_l2(truth, image)


class DeviceDisplay:
    """The same images and number made on a Warp device
    (:class:`gpu_warp.display.Display`: 35 ms of NumPy a 512^2 frame on the
    host becomes a few kernels), for a frame rendered on CUDA; each truth state
    is uploaded once (``key``)."""

    def __init__(self, device: str):
        import matplotlib

        cmap = matplotlib.colormaps[HEAT_CMAP]
        lut = cmap(np.arange(cmap.N), bytes=True)[:, :3]
        self.kernels = Display(device, lut, HEAT_RANGE, LUMINANCE)
        self._truths: OrderedDict = OrderedDict()

    def image_url(self, image: np.ndarray, exposure: float) -> str:
        return data_url(image_bytes(self.kernels.srgb8(image, exposure)))

    def compare(self, image: np.ndarray, truth: Optional[np.ndarray], scale: float,
                key) -> tuple[Optional[str], Optional[float]]:
        if truth is None or truth.shape != image.shape:
            return None, None
        dev = kept(self._truths, key, lambda: self.kernels.upload_truth(truth), MAX_TRUTHS)
        heat, d2, t2 = self.kernels.compare(image, dev, scale)
        return data_url(image_bytes(heat)), rel_l2_from_sums(d2, t2)
