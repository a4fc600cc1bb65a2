"""Lesson 4, exercise 1, worked: the light pass's attenuation."""
import numpy as np


def attenuate(D, alpha):
    """What gets through is the fraction ``1 - alpha`` of what arrives; for
    ``alpha >= 0.5`` the subtraction is exact in float32 (Sterbenz), so the
    opaque end loses nothing either."""
    return D * (1.0 - alpha)
