"""Lesson 6, exercise 1, worked: Henyey-Greenstein, stable in float32."""
import math

import numpy as np


def hg(mu, g):
    """``d = 1 + g^2 - 2 g mu`` rewritten as ``(1 - g)^2 + 2 g (1 - mu)``: for
    ``g >= 0`` both terms are non-negative, so nothing cancels, and ``1 - mu`` is
    exact in float32 for ``mu`` in [0.5, 1] (Sterbenz). For ``g < 0`` the mirror
    form ``(1 + g)^2 - 2 g (1 + mu)``. ``(1 - g)^2`` and ``(1 - g)(1 + g)`` are
    Python floats (double), which NumPy folds into float32 arrays as float32."""
    if g >= 0:
        d = (1.0 - g) ** 2 + (2.0 * g) * (1.0 - mu)
    else:
        d = (1.0 + g) ** 2 - (2.0 * g) * (1.0 + mu)
    return ((1.0 - g) * (1.0 + g) / (4.0 * math.pi)) / (d * np.sqrt(d))
