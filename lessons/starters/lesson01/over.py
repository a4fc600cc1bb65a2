"""Lesson 1, exercise 3: the over operator (back-to-front compositing).

When the light faces the viewer, half-angle slicing visits the slices back to
front (lesson 3 says why). Each new slice then lies *in front of* what is
already composited, and hides part of it.

Check it: ``volgi lesson check 1 .`` in this folder.
"""
import numpy as np


def composite_over(C, T, c, alpha):
    """Composite one slice in front of the eye buffer.

    Parameters
    ----------
    C : ndarray, float32, (P, 3)
        Colour gathered so far (premultiplied), from the slices behind.
    T : ndarray, float32, (P, 1) or (P, 3)
        Transmittance of the slices gathered so far.
    c : ndarray, float32, (P, 3)
        The new slice's premultiplied colour.
    alpha : ndarray, float32, the shape of ``T``
        The new slice's opacity, in [0, 1].

    Returns
    -------
    (C, T)
        The buffer after the slice (in place or new arrays).
    """
    # TODO: what lies behind shows through the new slice; the slice adds its own colour.
    raise NotImplementedError("composite_over")
