"""Lesson 6, exercise 4, worked: sampling HG and mixtures."""
import numpy as np


def sample_hg(g, u):
    """Inverting ``F(mu) = (1 - g^2) / (2 g) (1 / sqrt(1 + g^2 - 2 g mu) - 1 / (1 + g))``
    gives the textbook ``mu = (1 + g^2 - ((1 - g^2) / (1 - g + 2 g u))^2) / (2 g)``,
    which divides by ``g``; multiplied out it is
    ``1 - mu = 2 (1 - g)^2 (1 - u)(1 + g u) / (1 - g + 2 g u)^2``:
    no division by g (g = 0 gives ``mu = 2 u - 1``) and no cancellation."""
    u = np.asarray(u, np.float64)
    s = 1.0 - g + 2.0 * g * u
    one_minus_mu = 2.0 * (1.0 - g) ** 2 * (1.0 - u) * (1.0 + g * u) / (s * s)
    return np.clip(1.0 - one_minus_mu, -1.0, 1.0)


def sample_mix(weight, sample_a, sample_b, rng, n):
    """Pick lobe a with probability ``weight``, then sample the chosen lobe."""
    pick_a = rng.random(n) < weight
    out = np.empty(n)
    out[pick_a] = sample_a(int(pick_a.sum()))
    out[~pick_a] = sample_b(int((~pick_a).sum()))
    return out
