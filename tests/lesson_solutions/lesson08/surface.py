"""Lesson 8, exercise 2, worked: surface shading mixed with volume light."""
import numpy as np


def surface_blend(s_volume, s_surface, grad_norm, g_ref, weight):
    """The weight rises with the gradient's share of ``g_ref``, clamped at 1."""
    w = weight * np.clip(grad_norm / g_ref, 0.0, 1.0)
    return (1.0 - w) * s_volume + w * s_surface
