"""A row's thumbnail and error map for ``report.html``, made when the row is saved.

The report shows every timed row as a thumbnail and an error map against the
``pathtrace`` reference. Made at report time they cost a load, a tone map, a
false-colour map and two PNG encodes a row (3.65 s of a 260-row H100 run, all of
it after the last render); the bench's writer thread makes them instead, beside
the renders, when it writes the row's own PNG and NPY (:func:`write_thumbnails`),
and the report reads the files (:func:`row_images`; a folder without them, from
an older run, is drawn as before).
"""
from __future__ import annotations

import base64
import io
import math
from pathlib import Path
from typing import Optional

import numpy as np

from measure.metrics import LUMINANCE, exposure_for
from volgi.imageio import to_srgb8

from .contact import HEAT_CMAP, HEAT_RANGE

#: Largest side of a row's thumbnail in the page (pixels).
THUMB_SIDE = 160
#: the suffixes of the two files beside a row's ``.npy``
THUMB, HEAT = ".thumb.png", ".heat.png"


def png_bytes(rgb8: np.ndarray) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(rgb8)).save(buf, format="PNG")
    return buf.getvalue()


def png_url(rgb8: np.ndarray) -> str:
    return "data:image/png;base64," + base64.b64encode(png_bytes(rgb8)).decode("ascii")


def file_url(path: Path) -> Optional[str]:
    if not path.is_file():
        return None
    return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def thumb(a: np.ndarray) -> np.ndarray:
    step = max(1, math.ceil(max(a.shape[:2]) / THUMB_SIDE))
    return a[::step, ::step]


def heat_rgb8(heat: np.ndarray) -> np.ndarray:
    """An error map in the contact sheets' false colour and log scale."""
    import matplotlib

    lo, hi = HEAT_RANGE
    t = (np.log10(np.clip(np.nan_to_num(heat, nan=lo), lo, hi)) - math.log10(lo)) / math.log10(hi / lo)
    return matplotlib.colormaps[HEAT_CMAP](t, bytes=True)[..., :3]


def error_map(image: np.ndarray, truth: np.ndarray, scale: Optional[float] = None) -> np.ndarray:
    """The contact sheets' per-pixel error: ``|L(image) - L(truth)| / L_99.5(truth)``
    (``scale``: ``1 / L_99.5(truth)`` where the caller has it already)."""
    scale = exposure_for(truth) if scale is None else scale
    return np.abs((np.asarray(image, np.float64) - truth) @ LUMINANCE) * scale


def thumbnails(img: np.ndarray, truth: Optional[np.ndarray], exposure: float) -> dict:
    """``{"image": rgb8, "heat": rgb8}`` thumbnails (no heat without a truth of
    the same shape). Both maps are per pixel, so they are made on the thumbnail's
    pixels only; the error map's scale comes from the whole truth."""
    out = {"image": to_srgb8(thumb(img), exposure)}
    if truth is not None and truth.shape == img.shape:
        truth = np.asarray(truth, np.float64)
        err = np.abs((np.asarray(thumb(img), np.float64) - thumb(truth)) @ LUMINANCE)
        out["heat"] = heat_rgb8(err * exposure_for(truth))
    return out


def _paths(npy: Path) -> dict:
    stem = npy.with_suffix("")
    return {"image": stem.with_name(stem.name + THUMB), "heat": stem.with_name(stem.name + HEAT)}


def write_thumbnails(npy: Path, img: np.ndarray, truth: Optional[np.ndarray],
                     exposure: float) -> None:
    """The two PNGs beside the row's ``npy`` (each through a temporary file)."""
    paths = _paths(npy)
    for name, rgb8 in thumbnails(img, truth, exposure).items():
        tmp = paths[name].with_name(paths[name].name + ".tmp")
        tmp.write_bytes(png_bytes(rgb8))
        tmp.replace(paths[name])


def row_images(out: Path, row: dict, truth: Optional[np.ndarray], exposure: float) -> dict:
    """A row's thumbnail and error map (against ``truth``) as data URLs: the
    writer's files where the row was saved at this exposure, else made now."""
    npy = row.get("npy")
    if not npy or not (out / npy).is_file():
        return {}
    paths = _paths(out / npy)
    made = row.get("thumb_exposure") == exposure and paths["image"].is_file() and (
        truth is None or paths["heat"].is_file())
    if made:
        return {k: file_url(p) for k, p in paths.items() if k == "image" or truth is not None}
    img = np.load(out / npy)
    return {k: png_url(v) for k, v in thumbnails(img, truth, exposure).items()}
