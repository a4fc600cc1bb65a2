"""Lesson 7, exercise 1, worked: a Vogel (sunflower) spiral."""
import math

import numpy as np


def tap_pattern(taps):
    """Radius ``sqrt((k + 1/2) / K)`` gives each tap an equal ring of area; the
    golden angle between successive taps spreads them around without lining
    up. ``K = 1`` is the centre: no blur."""
    if taps <= 1:
        return np.zeros((1, 2))
    k = np.arange(taps)
    r = np.sqrt((k + 0.5) / taps)
    phi = k * math.pi * (3.0 - math.sqrt(5.0))
    return np.stack([r * np.cos(phi), r * np.sin(phi)], axis=1)
