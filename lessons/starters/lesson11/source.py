"""Lesson 11, exercise: the diffusion method's source.

``diffusion`` solves for the light scattered at least once; its source
``q0`` is the sun light scattered once per unit volume. The renderer cuts
each cell into strata along the light: a stratum of chord ``c`` receives
the sun's transmittance ``T_front = exp(-tau_front)`` at its front face and
passes ``exp(-sigma_t c)`` of it; a fraction ``albedo`` of what it loses is
scattered. Spread over the stratum's chord, that is the source per unit
volume (for unit irradiance). Exact for any thickness: strata in a row must
add up to ``albedo (1 - T)`` of the whole row.

Work in float64. Check it: ``volgi lesson check 11 .`` in this folder.
"""
import numpy as np


def stratum_source(sigma_t, albedo, tau_front, chord):
    """Sun light scattered once per unit volume in each stratum.

    Parameters
    ----------
    sigma_t : ndarray, (M, 3)
        Extinction per channel at the stratum (>= 0; 0 where there is no medium).
    albedo : ndarray, (M, 3)
        Scattering over extinction.
    tau_front : ndarray, (M, 3)
        Optical depth from the stratum's front face to the light.
    chord : float
        The stratum's length along the light, > 0.

    Returns
    -------
    ndarray, (M, 3)
    """
    # TODO
    raise NotImplementedError("stratum_source")
