"""Lesson 8, exercise 2: surface shading mixed with volume light.

The seed's leaves: "surface shading on the leaves only". Where the volume has
a sharp boundary (a strong gradient of its density) a sample is lit like a
surface (Blinn-Phong with the gradient as normal); in a homogeneous interior
(no gradient) it keeps its volume light. The mix weight grows with the
gradient's strength ``|grad|`` up to a reference strength ``g_ref``, where it
saturates, times a user ``weight`` in [0, 1] (the scene's
``render.surface_shading``).

Check it: ``volgi lesson check 8 .`` in this folder.
"""
import numpy as np


def surface_blend(s_volume, s_surface, grad_norm, g_ref, weight):
    """Mix surface and volume shading by the gradient's strength.

    Parameters
    ----------
    s_volume, s_surface : ndarray, float32, (P, 3)
        A sample's volume shading and its surface (Blinn-Phong) shading.
    grad_norm : ndarray, float32, (P, 1)
        ``|grad sigma_t|`` at each sample.
    g_ref : float
        The gradient strength at which a sample is all surface (> 0).
    weight : float
        In [0, 1]: how much surface shading there is at most.

    Returns
    -------
    ndarray, (P, 3)
    """
    # TODO
    raise NotImplementedError("surface_blend")
