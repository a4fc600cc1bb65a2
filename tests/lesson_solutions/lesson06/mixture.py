"""Lesson 6, exercise 3, worked: mixtures of phase functions."""


def mix(mu, weight, p_a, p_b):
    """Weights that sum to 1 keep the mixture normalised."""
    return weight * p_a(mu) + (1.0 - weight) * p_b(mu)
