"""Lesson 1, exercise 3, worked: the over operator."""
import numpy as np


def composite_over(C, T, c, alpha):
    """What lies behind shows through the new slice's transmittance; the slice
    adds its own (premultiplied) colour in front."""
    keep = 1.0 - alpha
    return c + keep * C, T * keep
