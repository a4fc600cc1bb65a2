"""Lesson 2, exercise 3, worked: the slab's single-scattering closed forms."""
import math


def slab_reflected(w, E, p, mu0, mu, tau):
    """``int_0^tau exp(-t (1/mu0 + 1/mu)) dt = (1 - exp(-tau (1/mu0 + 1/mu))) / (1/mu0 + 1/mu)``;
    with the ``w p E / mu`` in front this is ``w E p mu0 / (mu0 + mu) (...)``."""
    k = 1.0 / mu0 + 1.0 / mu
    return w * E * p / mu * (-math.expm1(-tau * k)) / k


def slab_transmitted(w, E, p, mu0, mu, tau):
    """``exp(-tau/mu) int_0^tau exp(-t (1/mu0 - 1/mu)) dt``: for ``mu != mu0``
    ``w E p mu0 / (mu0 - mu) (exp(-tau/mu0) - exp(-tau/mu))``; the integrand is
    1 when ``mu = mu0``, giving ``w E p (tau / mu) exp(-tau / mu)``. Written with
    ``expm1`` it needs no special case and stays exact as ``mu -> mu0``."""
    a = 1.0 / mu0 - 1.0 / mu
    if a == 0.0:
        return w * E * p * tau / mu * math.exp(-tau / mu)
    return w * E * p / mu * math.exp(-tau / mu) * (-math.expm1(-tau * a)) / a
