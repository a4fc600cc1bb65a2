"""Lesson 4, exercise 1: the light pass's attenuation.

The light buffer holds, per texel of a plane facing the light, how much of
the light's irradiance has reached the current slice (in units of ``E``; it
starts at 1). The light pass of slice ``i`` lets through what the slice does
not stop: its opacity ``alpha_i`` is lesson 1's.

Check it: ``volgi lesson check 4 .`` in this folder.
"""
import numpy as np


def attenuate(D, alpha):
    """The direct light behind a slice.

    Parameters
    ----------
    D : ndarray, float32, (Q, C)
        Light reaching the slice, per texel (C = 1, or 3 with chromatic extinction).
    alpha : ndarray, float32, the shape of ``D``
        The slice's opacity along each texel's light ray, in [0, 1].

    Returns
    -------
    ndarray, float32, the shape of ``D``
        The light that gets through, in [0, D].
    """
    # TODO
    raise NotImplementedError("attenuate")
