"""Lesson 2, exercise 2, worked: transmittance by the midpoint rule."""
import numpy as np


def transmittance(sigma_t, t0, t1, n_steps):
    """Sample each step at its middle: the midpoint rule is exact for linear
    extinction and its error falls as ``1 / n_steps^2`` for smooth extinction
    (the first-order terms of the two half-steps cancel)."""
    dt = (t1 - t0) / n_steps
    t = t0 + (np.arange(n_steps) + 0.5) * dt
    return float(np.exp(-np.sum(sigma_t(t)) * dt))
