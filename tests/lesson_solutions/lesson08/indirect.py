"""Lesson 8, exercise 1, worked: chromatic attenuation of the indirect light."""
import numpy as np


def indirect_extinction(sigma_t, albedo, transport_colour=None):
    """Absorption is the extinction the albedo does not scatter; a transport
    colour is what survives, so its complement is what is removed."""
    keep = albedo if transport_colour is None else transport_colour
    return sigma_t[:, None] * (1.0 - keep)
