"""Lesson 1, exercise 4: opacity correction.

A transfer function's opacity ``alpha`` is defined for one sampling distance
``ds0``. When slices are spaced ``ds`` apart instead, the same medium has a
different opacity per slice: transmittances multiply along a ray, so a slice
of length ``ds`` lets through ``(1 - alpha)^(ds / ds0)``. The premultiplied
colour ``c = alpha s`` must follow the new opacity.

Check it: ``volgi lesson check 1 .`` in this folder.
"""
import numpy as np


def correct_opacity(alpha, ds, ds0):
    """Opacity ``alpha`` (defined for distance ``ds0``) corrected to distance ``ds``.

    Parameters
    ----------
    alpha : ndarray, float32
        Opacities in [0, 1], 0 and 1 included; some are tiny (1e-9).
    ds, ds0 : float
        New and original sampling distances, world units (``ds >= 0``, ``ds0 > 0``).

    Returns
    -------
    ndarray, float32, the shape of ``alpha``
        Corrected opacities, correct to float32 precision for tiny ones.
    """
    # TODO
    raise NotImplementedError("correct_opacity")


def correct_premultiplied(c, alpha, alpha_new):
    """Rescale premultiplied colour from opacity ``alpha`` to ``alpha_new``.

    Parameters
    ----------
    c : ndarray, float32, (P, 3)
        Premultiplied colour ``alpha s``.
    alpha, alpha_new : ndarray, float32, (P, 1)
        Old and new opacity; ``alpha`` may be 0 (then ``c`` is 0 too).

    Returns
    -------
    ndarray, float32, (P, 3)
        ``alpha_new s``; 0 where ``alpha`` is 0.
    """
    # TODO
    raise NotImplementedError("correct_premultiplied")
