"""Lesson 9, exercise 2: next-event estimation and the white furnace.

**Next-event estimation.** Single scattering from a homogeneous slab of
optical thickness ``tau`` (thickness 1, so ``sigma_t = tau``), lit by a
directional light of irradiance 1 at cosine ``mu0`` from the normal, seen from
above at cosine ``mu``. A path from the eye travels down the view ray; delta
tracking finds where it scatters (the ray leaves the slab after ``1 / mu``).
There, instead of hoping a random direction hits the sun (it never will: a
directional light is a delta), connect to the light directly: the light
reaching the collision, through the slab above it along the light's slant
(ratio tracking), times the albedo and the phase value. A path that escapes
scores 0.

**The white furnace.** Paths enter the unit ball at its top, ``(0, 0, 1)``,
heading down; the ball is a medium, the world around it glows with uniform
ambient radiance. Fly (delta tracking up to ``ball_exit``), scatter with
probability the albedo's worth of throughput into a random direction, repeat;
a path that escapes scores its throughput times the ambient radiance. With
albedo 1 nothing is lost, so every estimate must average to the ambient
radiance, however thick the ball: any bias shows.

``ball_exit`` and ``random_directions`` come from ``lessons.lesson09_path_tracing``.

Check it: ``volgi lesson check 9 .`` in this folder.
"""
import numpy as np

from lessons.lesson09_path_tracing import ball_exit, random_directions


def single_scatter_nee(tau, albedo, p, mu0, mu, rng, n, delta_tracking, ratio_tracking):
    """``n`` estimates of the slab's reflected single scattering.

    Parameters
    ----------
    tau, albedo, p, mu0, mu : float
        Optical thickness, albedo, phase value (1/sr) and the cosines.
    rng : numpy.random.Generator
    n : int
    delta_tracking, ratio_tracking : callable
        Your trackers from ``tracking.py``.

    Returns
    -------
    ndarray, (n,)
    """
    # TODO
    raise NotImplementedError("single_scatter_nee")


def furnace_walk(sigma_t, majorant, albedo, ambient, rng, n, delta_tracking):
    """``n`` radiance estimates of paths entering the unit ball from the top.

    Parameters
    ----------
    sigma_t : callable
        ``sigma_t(x) -> (m,)`` at points ``x`` ``(m, 3)`` in the ball.
    majorant : float
        Bound of ``sigma_t``.
    albedo : float
        Single-scattering albedo (isotropic scattering).
    ambient : float
        The radiance of the world around the ball.
    rng : numpy.random.Generator
    n : int
    delta_tracking : callable
        Your tracker from ``tracking.py``.

    Returns
    -------
    ndarray, (n,)
    """
    # TODO
    raise NotImplementedError("furnace_walk")
