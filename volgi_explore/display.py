"""What the page shows of a render: PNG images, the error map and its number.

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


def png_bytes(rgb8: np.ndarray) -> bytes:
    """``(H, W, 3|4)`` uint8 as PNG bytes, uncompressed: the page is local, and
    compressing costs more time than sending the bytes over loopback."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(rgb8)).save(buf, format="PNG", compress_level=0)
    return buf.getvalue()


def data_url(png: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def image_url(image: np.ndarray, exposure: float) -> str:
    """Linear radiance as an sRGB PNG data URL, at ``exposure`` (as ``volgi render``'s PNG)."""
    return data_url(png_bytes(to_srgb8(image, exposure)))


def colour_bar_url(width: int = 256, height: int = 10) -> str:
    """The error map's colour bar, left (``HEAT_RANGE[0]``) to right (``HEAT_RANGE[1]``)."""
    lo, hi = HEAT_RANGE
    row = np.logspace(np.log10(lo), np.log10(hi), width)
    return data_url(png_bytes(np.repeat(heat_rgb8(row)[None], height, axis=0)))


def compare(image: np.ndarray, truth: Optional[np.ndarray]) -> tuple[Optional[str], Optional[float]]:
    """``(error map data URL, relative L2)`` against ``truth`` (None, None without one
    of the same shape)."""
    if truth is None or truth.shape != image.shape:
        return None, None
    return data_url(png_bytes(heat_rgb8(error_map(image, truth)))), rel_l2(truth, image)
