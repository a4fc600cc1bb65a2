"""Lesson 6, exercise 3: mixtures of phase functions.

The seed's "Henyey-Greenstein + Mie phase function": real media mix lobes, a
forward one and a backward or isotropic one. A mixture of two normalised
phase functions with weights ``weight`` and ``1 - weight`` is normalised, and
its mean cosine is the weighted mean of the lobes'.

Precision: float64 (the inputs are float64; ground truth and closed forms
are what float32 renders are measured against), so the check allows float64
roundings only.

Check it: ``volgi lesson check 6 .`` in this folder.
"""
import numpy as np


def mix(mu, weight, p_a, p_b):
    """The mixture ``weight`` of ``p_a`` and ``1 - weight`` of ``p_b`` at ``mu``.

    Parameters
    ----------
    mu : ndarray
        Cosines in [-1, 1].
    weight : float
        In [0, 1]: the share of lobe ``p_a``.
    p_a, p_b : callable
        ``p(mu) -> ndarray``, each normalised.

    Returns
    -------
    ndarray, the shape of ``mu``
    """
    # TODO
    raise NotImplementedError("mix")
