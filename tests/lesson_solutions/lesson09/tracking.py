"""Lesson 9, exercise 1, worked: delta and ratio tracking, vectorised over paths."""
import numpy as np


def _tentative_flights(rng, n, majorant, t):
    """The next tentative collision of every path: exponential steps at the majorant."""
    return t - np.log1p(-rng.random(n)) / majorant


def delta_tracking(sigma_t, t_max, majorant, rng, n):
    """Tentative collisions at rate ``majorant``; each is real with probability
    ``sigma_t / majorant``. Paths that are done stop moving (their ``t`` stays)."""
    t_max = np.broadcast_to(np.asarray(t_max, float), (n,))
    t = np.zeros(n)
    out = np.full(n, np.inf)
    active = np.ones(n, bool)
    while active.any():
        t = np.where(active, _tentative_flights(rng, n, majorant, t), t)
        active &= t < t_max                                  # flown out: escaped (inf)
        real = active & (rng.random(n) * majorant < sigma_t(t))
        out[real] = t[real]
        active &= ~real
    return out


def ratio_tracking(sigma_t, t_max, majorant, rng, n):
    """The same tentative collisions to the end; each keeps ``1 - sigma_t / majorant``."""
    t_max = np.broadcast_to(np.asarray(t_max, float), (n,))
    t = np.zeros(n)
    T = np.ones(n)
    active = np.ones(n, bool)
    while active.any():
        t = np.where(active, _tentative_flights(rng, n, majorant, t), t)
        active &= t < t_max
        T = np.where(active, T * (1.0 - sigma_t(t) / majorant), T)
    return T
