"""Lesson 6, exercise 1: Henyey-Greenstein, stable in float32.

A phase function ``p(mu)`` spreads scattered light over directions, as a
function of ``mu = cos_theta = dot(w_l, -d_v)``; here it integrates to 1 over
the sphere (unit 1/sr). Henyey-Greenstein has one parameter, its mean cosine
``g`` (``g > 0`` forward, ``g < 0`` backward, ``g = 0`` isotropic):

    p(mu) = (1 - g^2) / (4 pi d^(3/2)),   d = 1 + g^2 - 2 g mu.

Clouds have ``g`` near 0.9; strongly forward media go towards 1. There, at
``mu`` near 1, ``1 + g^2`` and ``2 g mu`` are nearly equal: in float32 their
difference is rounding noise (at g = 0.9999, mu = 1 it is 0 and p is inf,
though the true value is about 1.6e7). GPUs have no float64 to fall back on.

Check it: ``volgi lesson check 6 .`` in this folder. The check runs your
function on a float32 array that refuses float64 arithmetic.
"""
import numpy as np


def hg(mu, g):
    """Henyey-Greenstein phase function.

    Parameters
    ----------
    mu : ndarray, float32 or float64
        Cosines in [-1, 1].
    g : float
        Mean cosine, -1 < g < 1 (a Python float).

    Returns
    -------
    ndarray, the dtype and shape of ``mu``
        ``p(mu)`` in 1/sr, finite and accurate to float32 precision even at
        ``g = +-0.9999``, ``mu = +-1``.
    """
    # TODO: write the formula above first, run the check, then make d stable.
    raise NotImplementedError("hg")
