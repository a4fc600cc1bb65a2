"""Lesson 9, exercise 2, worked: next-event estimation and the white furnace."""
import numpy as np

from lessons.lesson09_path_tracing import ball_exit, random_directions


def single_scatter_nee(tau, albedo, p, mu0, mu, rng, n, delta_tracking, ratio_tracking):
    """Along the view ray the slab (thickness 1, ``sigma_t = tau``) ends after
    ``1 / mu``. At the collision, at depth ``t mu``, the light has crossed
    ``t mu / mu0`` of slab; the collision estimator of ``sigma_s / sigma_t`` is
    the albedo."""
    constant = lambda t: np.full(np.shape(t), float(tau))           # noqa: E731
    t = delta_tracking(constant, 1.0 / mu, float(tau), rng, n)
    hit = np.isfinite(t)
    L = np.zeros(n)
    m = int(hit.sum())
    if m:
        to_light = t[hit] * mu / mu0
        L[hit] = albedo * p * ratio_tracking(constant, to_light, float(tau), rng, m)
    return L


def furnace_walk(sigma_t, majorant, albedo, ambient, rng, n, delta_tracking):
    """Fly, and either escape (score throughput x ambient) or scatter
    isotropically with the throughput times the albedo. No depth cap: with
    albedo 1 every path ends by escaping, at albedo 0 after its first collision."""
    x = np.tile([0.0, 0.0, 1.0 - 1e-12], (n, 1))
    w = np.tile([0.0, 0.0, -1.0], (n, 1))
    throughput = np.ones(n)
    L = np.zeros(n)
    alive = np.arange(n)
    while alive.size:
        xa, wa = x[alive], w[alive]
        d = delta_tracking(lambda t: sigma_t(xa + t[:, None] * wa), ball_exit(xa, wa), majorant,
                           rng, alive.size)
        escaped = ~np.isfinite(d)
        L[alive[escaped]] += throughput[alive[escaped]] * ambient
        stay = alive[~escaped]
        x[stay] = xa[~escaped] + d[~escaped, None] * wa[~escaped]
        throughput[stay] *= albedo
        w[stay] = random_directions(rng, stay.size)
        alive = stay[throughput[stay] > 0]
    return L
