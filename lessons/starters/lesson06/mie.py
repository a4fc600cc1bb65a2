"""Lesson 6, exercise 2: Nishita's Mie approximations.

Haze and murky water scatter with a strong forward lobe over an isotropic
floor. Nishita et al. approximate Mie scattering by

    hazy:  p(mu) = (0.5 + 4.5 ((1 + mu) / 2)^8) / (4 pi)
    murky: p(mu) = (0.5 + 16.5 ((1 + mu) / 2)^32) / (4 pi)

both normalised to 1 over the sphere, with mean cosines 2/5 and 8/17.

Check it: ``volgi lesson check 6 .`` in this folder.
"""
import numpy as np


def mie_hazy(mu):
    """Hazy Mie approximation, ``mu`` float32 or float64 in [-1, 1]; returns the dtype of ``mu``."""
    # TODO
    raise NotImplementedError("mie_hazy")


def mie_murky(mu):
    """Murky Mie approximation, ``mu`` float32 or float64 in [-1, 1]; returns the dtype of ``mu``."""
    # TODO
    raise NotImplementedError("mie_murky")
