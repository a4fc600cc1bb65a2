"""Lesson 1, exercise 2, worked: the under operator, in place."""
import numpy as np


def composite_under(C, T, c, alpha):
    """The slice is seen through the transmittance in front of it; then it
    takes its own share of the transmittance. Updated in place (a GPU kernel
    writes its pixel of the buffer the same way)."""
    C += T * c
    T *= 1.0 - alpha
    return C, T
