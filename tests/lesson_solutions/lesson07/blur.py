"""Lesson 7, exercise 2, worked: the blur radius and the blur."""
import math

import numpy as np

from lessons.lesson07_blur import bilinear_lookup


def blur_radius_texels(ds_light, cone_angle_deg, texel_size):
    """The cone's half angle in radians, its sideways drift over one slice, in texels."""
    return ds_light * math.tan(math.radians(cone_angle_deg)) / texel_size


def blur_light_buffer(I, tu, tv, radius_texels, pattern, rotation=0.0):
    """Rotate each offset, scale it by the radius, look up, average."""
    if radius_texels <= 0 or len(pattern) == 1:
        return bilinear_lookup(I, tu, tv)
    c, s = np.cos(rotation), np.sin(rotation)
    total = 0.0
    for ox, oy in pattern:
        du = radius_texels * (ox * c - oy * s)
        dv = radius_texels * (ox * s + oy * c)
        total = total + bilinear_lookup(I, tu + du, tv + dv)
    return total / len(pattern)
