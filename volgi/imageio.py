"""Display encoding and atomic image files.

Renders are linear radiance, ``(H, W, 3)`` float32 (``docs/ALGORITHM.md``
section 2). For display they are scaled by a stated ``exposure``, clipped to
[0, 1] and sRGB-encoded (:func:`srgb_encode`, the IEC 61966-2-1 curve that
:func:`colour.cctf_encoding` applies, written out here because importing
colour-science for one curve cost 4 s of every ``volgi render``;
``tests/test_bench.py`` checks it against colour to 1e-7). PNGs are written
with Pillow. Every file is
written to a temporary name in the target folder and moved into place with
:func:`os.replace`, so a reader (or an interrupted bench run) never sees half a
file.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np


#: the sRGB curve's break point (linear) and its linear segment's slope
SRGB_BREAK = 0.0031308
SRGB_SLOPE = 12.92


def srgb_encode(lin: np.ndarray) -> np.ndarray:
    """The sRGB encoding (IEC 61966-2-1) of linear values in [0, 1]: a line near
    black, then ``1.055 L^(1/2.4) - 0.055``."""
    lin = np.asarray(lin, dtype=np.float64)
    return np.where(lin <= SRGB_BREAK, SRGB_SLOPE * lin,
                    1.055 * np.power(np.maximum(lin, SRGB_BREAK), 1.0 / 2.4) - 0.055)


def to_srgb_float(img: np.ndarray, exposure: float = 1.0) -> np.ndarray:
    """Linear radiance to display sRGB in [0, 1].

    Parameters
    ----------
    img : ndarray, shape (H, W, 3) or (H, W)
        Linear radiance.
    exposure : float
        Multiplier applied before clipping to [0, 1].

    Returns
    -------
    ndarray, same shape, float64
        sRGB-encoded values in [0, 1]. Non-finite input pixels become 0.
    """
    lin = np.nan_to_num(np.asarray(img, dtype=np.float64) * float(exposure),
                        nan=0.0, posinf=1.0, neginf=0.0)
    lin = np.clip(lin, 0.0, 1.0)
    return np.clip(srgb_encode(lin), 0.0, 1.0)


def to_srgb8(img: np.ndarray, exposure: float = 1.0) -> np.ndarray:
    """Linear radiance to 8-bit sRGB.

    Parameters
    ----------
    img : ndarray, shape (H, W, 3)
        Linear radiance.
    exposure : float
        Multiplier applied before clipping and encoding.

    Returns
    -------
    ndarray, shape (H, W, 3), uint8

    Examples
    --------
    >>> to_srgb8(np.full((1, 1, 3), 0.5, np.float32))[0, 0, 0]
    188
    """
    # to_srgb_float's operations in place (the same roundings, so the same bytes):
    # the explorer encodes a 512^2 frame with it, and its temporaries cost half
    lin = np.asarray(img, dtype=np.float64) * float(exposure)
    np.copyto(lin, 0.0, where=np.isnan(lin))
    np.clip(lin, 0.0, 1.0, out=lin)       # +-inf to 1 and 0, as nan_to_num then clip
    curve = np.maximum(lin, SRGB_BREAK)
    np.power(curve, 1.0 / 2.4, out=curve)
    curve *= 1.055
    curve -= 0.055
    out = np.where(lin <= SRGB_BREAK, SRGB_SLOPE * lin, curve)
    np.clip(out, 0.0, 1.0, out=out)
    out *= 255.0
    return np.round(out, out=out).astype(np.uint8)


def _atomic_target(path: Path, suffix: str):
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix="." + path.stem + ".", suffix=suffix + ".tmp",
                               dir=path.parent)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)        # mkstemp makes 0600; outputs are ordinary files
    return Path(tmp)


def save_png(path, img: np.ndarray, exposure: float = 1.0) -> Path:
    """Write ``img`` (linear radiance, or already uint8 sRGB) as a PNG, atomically.

    Parameters
    ----------
    path : str or Path
    img : ndarray, shape (H, W, 3) float (linear) or uint8 (display-ready)
    exposure : float
        Used only for float input.

    Returns
    -------
    Path
        The written file.
    """
    from PIL import Image   # Pillow loads only when a PNG is written

    path = Path(path)
    rgb8 = img if np.asarray(img).dtype == np.uint8 else to_srgb8(img, exposure)
    tmp = _atomic_target(path, ".png")
    try:
        Image.fromarray(np.ascontiguousarray(rgb8)).save(tmp, format="PNG")
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def save_npy(path, array: np.ndarray) -> Path:
    """Write ``array`` with :func:`numpy.save`, atomically.

    Returns
    -------
    Path
        The written file (``.npy`` is not appended: ``path`` is used as given).
    """
    path = Path(path)
    tmp = _atomic_target(path, ".npy")
    try:
        with open(tmp, "wb") as f:
            np.save(f, np.asarray(array))
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def save_npz(path, **arrays) -> Path:
    """Write ``arrays`` with :func:`numpy.savez_compressed`, atomically (``path`` as
    given)."""
    path = Path(path)
    tmp = _atomic_target(path, ".npz")
    try:
        with open(tmp, "wb") as f:
            np.savez_compressed(f, **{k: np.asarray(v) for k, v in arrays.items()})
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def write_text_atomic(path, text: str) -> Path:
    """Write a text file atomically (temporary file in the same folder + rename)."""
    path = Path(path)
    tmp = _atomic_target(path, path.suffix)
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path
