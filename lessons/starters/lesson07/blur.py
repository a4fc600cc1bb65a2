"""Lesson 7, exercise 2: the radius of the blur, and the blur itself.

Light scattered forward spreads in a cone of half angle ``cone``. After one
slice, a light path of length ``ds`` has drifted sideways by up to
``ds tan(cone)``: the disk the blur averages over, in world units; the light
buffer's texels are ``texel_size`` wide.

The blur reads the indirect light buffer ``I`` of the current slice (it never
writes it: ping-pong) at ``K`` points around each texel's position, the tap
pattern rotated (per slice, or per texel, to turn banding into noise) and
scaled by the radius, and averages them. ``bilinear_lookup(I, tu, tv)`` (from
``lessons.lesson07_blur``) reads ``I`` at any texel coordinates.

Check it: ``volgi lesson check 7 .`` in this folder.
"""
import math

import numpy as np

from lessons.lesson07_blur import bilinear_lookup


def blur_radius_texels(ds_light, cone_angle_deg, texel_size):
    """The blur's radius in texels.

    Parameters
    ----------
    ds_light : float
        The light's path through one slice, world units.
    cone_angle_deg : float
        Half angle of the scattering cone, degrees.
    texel_size : float
        Width of a light-buffer texel, world units.
    """
    # TODO
    raise NotImplementedError("blur_radius_texels")


def blur_light_buffer(I, tu, tv, radius_texels, pattern, rotation=0.0):
    """Average of ``K`` taps of ``I`` around texel coordinates ``(tu, tv)``.

    Parameters
    ----------
    I : ndarray, float32, (R_v, R_u, C)
        The light buffer read (texel ``(a, b)`` is ``I[b, a]``, centred at
        ``tu = a, tv = b``).
    tu, tv : ndarray, (P,)
        Where to blur, in texel coordinates.
    radius_texels : float
        Disk radius, texels (0: no blur).
    pattern : ndarray, (K, 2)
        Unit-disk offsets ``(x, y)``; ``x`` is along ``u``.
    rotation : float or ndarray (P,)
        Angle to rotate the pattern by (radians, counter-clockwise), one for
        all or one per point.

    Returns
    -------
    ndarray, (P, C)
    """
    # TODO
    raise NotImplementedError("blur_light_buffer")
