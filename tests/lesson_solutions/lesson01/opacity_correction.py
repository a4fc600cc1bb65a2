"""Lesson 1, exercise 4, worked: opacity correction."""
import numpy as np


def correct_opacity(alpha, ds, ds0):
    """``1 - (1 - alpha)^(ds/ds0)`` through the log of the transmittance:
    ``log1p(-alpha)`` keeps tiny opacities exact where ``1 - alpha`` would
    round them away, and ``expm1`` does the same on the way back. A zero-length
    slice is transparent whatever its opacity (``0 * log(0)`` would be NaN)."""
    a = np.clip(alpha, 0.0, 1.0)
    if ds == 0:
        return np.zeros_like(a)
    with np.errstate(divide="ignore"):          # log1p(-1) = -inf is what we want
        return -np.expm1((ds / ds0) * np.log1p(-a))


def correct_premultiplied(c, alpha, alpha_new):
    """``c alpha_new / alpha``, and 0 for a transparent sample (whose ``c`` is 0)."""
    scale = np.divide(alpha_new, alpha, out=np.zeros_like(alpha_new), where=alpha > 0)
    return c * scale
