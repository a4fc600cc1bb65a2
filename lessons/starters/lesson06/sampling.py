"""Lesson 6, exercise 4: sampling phase functions.

A path tracer (lesson 9) picks the new direction after a scattering event by
sampling ``mu`` with density ``2 pi p(mu)`` (the azimuth is uniform). For HG,
the cumulative distribution can be inverted in closed form: for uniform
``u`` in [0, 1), ``mu = F^-1(u)``. A mixture is sampled by picking a lobe with
its weight, then sampling that lobe.

Check it: ``volgi lesson check 6 .`` in this folder. The check histograms your
samples against the *evaluation* and runs a chi-square test.
"""
import numpy as np


def sample_hg(g, u):
    """``mu`` distributed as Henyey-Greenstein with mean cosine ``g``.

    Parameters
    ----------
    g : float
        -1 < g < 1, 0 included (isotropic: no division by g).
    u : ndarray, float64
        Uniform numbers in [0, 1).

    Returns
    -------
    ndarray, float64, the shape of ``u``
        Cosines in [-1, 1].
    """
    # TODO
    raise NotImplementedError("sample_hg")


def sample_mix(weight, sample_a, sample_b, rng, n):
    """``n`` cosines from the mixture ``weight * a + (1 - weight) * b``.

    Parameters
    ----------
    weight : float
        Probability of lobe ``a``.
    sample_a, sample_b : callable
        ``sample(k) -> ndarray`` of ``k`` cosines from that lobe.
    rng : numpy.random.Generator
        For choosing lobes.
    n : int

    Returns
    -------
    ndarray, (n,)
    """
    # TODO
    raise NotImplementedError("sample_mix")
