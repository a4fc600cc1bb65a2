"""Lesson 6, exercise 2, worked: Nishita's Mie approximations."""
import math

import numpy as np


def mie_hazy(mu):
    """The eighth power by three squarings (exact to a few roundings)."""
    x = 0.5 * (1.0 + mu)
    x2 = x * x
    x4 = x2 * x2
    return (0.5 + 4.5 * (x4 * x4)) / (4.0 * math.pi)


def mie_murky(mu):
    """The 32nd power by five squarings."""
    x = 0.5 * (1.0 + mu)
    for _ in range(5):
        x = x * x
    return (0.5 + 16.5 * x) / (4.0 * math.pi)
