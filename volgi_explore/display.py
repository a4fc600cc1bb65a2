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
from typing import Optional

import numpy as np

from bench.contact import HEAT_RANGE
from measure.metrics import rel_l2
from bench.thumbnails import error_map, heat_rgb8
from volgi.imageio import to_srgb8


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
