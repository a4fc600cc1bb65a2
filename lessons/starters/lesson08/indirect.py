"""Lesson 8, exercise 1: chromatic attenuation of the indirect light.

The seed: "the chromatic out-scattering term can be used to change the colour
of light as it travels through the volume". Extinction stays achromatic (the
block's shape and its direct shadows stay grey), while the *indirect* light,
scattered deep inside, is attenuated per colour channel, in one of two
parametrisations:

- reflective colour + achromatic extinction + **chromatic absorption**: the
  indirect light loses what is absorbed, the part of the extinction the albedo
  does not scatter;
- reflective colour + achromatic extinction + **transport colour**: a colour
  chosen freely says what survives transport; extinction removes the rest.

Check it: ``volgi lesson check 8 .`` in this folder.
"""
import numpy as np


def indirect_extinction(sigma_t, albedo, transport_colour=None):
    """The extinction that attenuates the indirect light, per channel.

    Parameters
    ----------
    sigma_t : ndarray, float32, (P,)
        Achromatic extinction of each sample, per world unit.
    albedo : ndarray, float32, (P, 3) or (3,)
        Single-scattering albedo (the reflective colour).
    transport_colour : ndarray (3,) or None
        The transport colour; None for chromatic absorption.

    Returns
    -------
    ndarray, float32, (P, 3)
    """
    # TODO
    raise NotImplementedError("indirect_extinction")
