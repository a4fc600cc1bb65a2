"""Lesson 2, exercise 2: transmittance by ray marching.

Along a ray, light is attenuated by ``T = exp(-tau)``, with the optical depth
``tau = integral of sigma_t(t) dt``. Ground truth marches the ray in
``n_steps`` equal steps and samples ``sigma_t`` once per step. Where in the
step decides how fast the error falls as the steps shrink: the check
measures it (the *convergence order*), and expects 2.

Precision: float64 (the inputs are float64; ground truth and closed forms
are what float32 renders are measured against), so the check allows float64
roundings only.

Check it: ``volgi lesson check 2 .`` in this folder.
"""
import numpy as np


def transmittance(sigma_t, t0, t1, n_steps):
    """Transmittance of the ray segment from ``t0`` to ``t1``.

    Parameters
    ----------
    sigma_t : callable
        ``sigma_t(t) -> ndarray``: extinction per unit length at ray
        parameters ``t`` (an array in, an array out).
    t0, t1 : float
        Segment ends, ``t0 < t1``.
    n_steps : int
        Number of equal steps.

    Returns
    -------
    float
        ``T`` in (0, 1]; exact for extinction that is constant or linear in ``t``.
    """
    # TODO
    raise NotImplementedError("transmittance")
