"""Lesson 1, exercise 2: the under operator (front-to-back compositing).

The eye buffer holds, per pixel, the colour ``C`` gathered so far and the
transmittance ``T`` of everything in front (``T = 1 - A``, ``A`` the opacity
gathered so far). Slices arrive front to back; each brings a premultiplied
colour ``c = alpha s`` and an opacity ``alpha``. The new slice lies *behind*
what is already composited.

Check it: ``volgi lesson check 1 .`` in this folder.
"""
import numpy as np


def composite_under(C, T, c, alpha):
    """Composite one slice behind the eye buffer.

    Parameters
    ----------
    C : ndarray, float32, (P, 3)
        Colour gathered so far (premultiplied), per pixel.
    T : ndarray, float32, (P, 1) or (P, 3)
        Transmittance of everything in front, per pixel (per channel when
        extinction is chromatic).
    c : ndarray, float32, (P, 3)
        The slice's premultiplied colour.
    alpha : ndarray, float32, the shape of ``T``
        The slice's opacity, in [0, 1] (0 and 1 included).

    Returns
    -------
    (C, T)
        The buffer after the slice. You may update ``C`` and ``T`` in place
        and return them, or return new arrays.
    """
    # TODO: the colour the slice adds as seen from the front, then the new transmittance.
    raise NotImplementedError("composite_under")
