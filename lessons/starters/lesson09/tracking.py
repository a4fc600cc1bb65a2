"""Lesson 9, exercise 1: delta tracking and ratio tracking.

A heterogeneous medium has no closed-form free-flight distribution, but it is
bounded by a *majorant* ``sigma_bar >= sigma_t(t)``. Pretend the medium is
homogeneous at ``sigma_bar``: fly exponential distances (rate ``sigma_bar``);
at each tentative collision, the collision is *real* with probability
``sigma_t(t) / sigma_bar`` and *null* (keep flying) otherwise. That is delta
tracking: it samples the first real collision exactly. Ratio tracking
estimates the transmittance instead: fly the same tentative collisions to the
end, and at each one keep the fraction ``1 - sigma_t / sigma_bar`` of the
light (the null part of the majorant).

Vectorise over paths: ``sigma_t(t)`` takes one ``t`` per path, an array of
shape ``(n,)``, and returns the extinction there (evaluate it for all ``n``
paths, finished or not).

Check it: ``volgi lesson check 9 .`` in this folder (z-tests against exp(-tau)).
"""
import numpy as np


def delta_tracking(sigma_t, t_max, majorant, rng, n):
    """Distance to the first real collision of ``n`` paths, or ``inf`` if a path
    flies past ``t_max``.

    Parameters
    ----------
    sigma_t : callable
        ``sigma_t(t) -> (n,)`` for ``t`` of shape ``(n,)``, <= ``majorant``.
    t_max : float or ndarray (n,)
        Where each path leaves the medium.
    majorant : float
        The bound ``sigma_bar``, > 0.
    rng : numpy.random.Generator
    n : int

    Returns
    -------
    ndarray, (n,)
        Collision distances in [0, t_max), or ``inf``.
    """
    # TODO
    raise NotImplementedError("delta_tracking")


def ratio_tracking(sigma_t, t_max, majorant, rng, n):
    """Unbiased estimates of the transmittance ``exp(-int_0^t_max sigma_t)`` of ``n`` paths.

    Parameters as :func:`delta_tracking`.

    Returns
    -------
    ndarray, (n,)
        Estimates in [0, 1] whose mean is the transmittance.
    """
    # TODO
    raise NotImplementedError("ratio_tracking")
