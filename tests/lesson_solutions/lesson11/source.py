"""Lesson 11, exercise, worked: the once-scattered sun light per stratum."""
import numpy as np


def stratum_source(sigma_t, albedo, tau_front, chord):
    """``albedo T_front (1 - exp(-sigma_t c)) / c``; ``-expm1`` keeps a clear
    stratum's tiny loss exact."""
    return albedo * np.exp(-tau_front) * -np.expm1(-sigma_t * chord) / chord
