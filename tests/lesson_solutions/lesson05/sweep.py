"""Lesson 5, exercise, worked: the shadow volume's light sweep."""
import numpy as np


def sweep_shadow_volume(n_slices, light_pass, light):
    """Store the light reaching plane ``k``, then attenuate it by plane ``k``
    for the next one; the last plane's light pass would feed nothing."""
    planes = []
    D = light
    for i in range(n_slices):
        planes.append(D)
        if i + 1 < n_slices:
            D = light_pass(i, D)
    return np.stack(planes)
