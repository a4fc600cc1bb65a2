"""Lesson 5, exercise: sweep the shadow volume.

The seed's *shadow maps for volume rendering*, before half-angle slicing: a
first pass slices the volume perpendicular to the light and stores, for every
slice, the light that reaches it: a 3-D light-attenuation volume. The eye pass
then slices perpendicular to the view and reads each sample's light from that
volume (trilinearly: between two planes and within each). Two sweeps and N
light buffers in memory, where half-angle slicing needs one sweep and two.

Check it: ``volgi lesson check 5 .`` in this folder.
"""
import numpy as np


def sweep_shadow_volume(n_slices, light_pass, light):
    """The light reaching each of ``n_slices`` planes facing the light.

    Parameters
    ----------
    n_slices : int
        Planes, >= 1, in the order the light meets them.
    light_pass : callable
        ``light_pass(i, D) -> D'``: the light behind plane ``i`` given the light
        ``D`` reaching it (a new array; ``D`` is left as it was).
    light : ndarray, (Q, C)
        The light reaching plane 0 (all ones: the light's full irradiance).

    Returns
    -------
    ndarray, (n_slices, Q, C)
        Plane ``k`` holds the light reaching plane ``k``.
    """
    # TODO
    raise NotImplementedError("sweep_shadow_volume")
