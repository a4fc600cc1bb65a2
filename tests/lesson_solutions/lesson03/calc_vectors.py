"""Lesson 3, exercise 1, worked: the half vector and the compositing order."""
import numpy as np


def calc_vectors(d_v, w_l):
    """Normalise both directions (a half vector of unequal lengths is not
    halfway), pick the view or the inverted view by the sign of their dot
    product, and normalise the sum."""
    d = np.asarray(d_v, np.float64) / np.linalg.norm(d_v)
    w = np.asarray(w_l, np.float64) / np.linalg.norm(w_l)
    front_to_back = bool(np.dot(d, w) >= 0.0)
    h = w + d if front_to_back else w - d
    return h / np.linalg.norm(h), front_to_back
