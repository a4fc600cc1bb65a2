"""Lesson 2, exercise 3: the closed forms of single scattering from a slab.

A homogeneous slab of optical thickness ``tau`` (along its normal) and albedo
``w`` is lit by a directional light of irradiance ``E`` at cosine ``mu0`` from
its normal, and seen at cosine ``mu`` by an orthographic camera, above the
slab (reflected light) or below it (transmitted light). Light that reaches
optical depth ``t`` (0 at the lit face) has been attenuated by
``exp(-t / mu0)``; a layer ``dt`` scatters ``w p E dt / mu`` towards the eye,
which sees it through ``exp(-t / mu)`` above, or ``exp(-(tau - t) / mu)``
below. Integrate over ``t`` from 0 to ``tau``. These are the closed forms
every slicer in this project is measured against.

Precision: float64 (the inputs are float64; ground truth and closed forms
are what float32 renders are measured against), so the check allows float64
roundings only.

Check it: ``volgi lesson check 2 .`` in this folder (against quadrature).
"""
import math


def slab_reflected(w, E, p, mu0, mu, tau):
    """Single-scattered radiance leaving the lit face towards the eye.

    Parameters
    ----------
    w : float
        Single-scattering albedo.
    E : float
        Irradiance of the light on a plane facing it.
    p : float
        Phase function value for the scattering angle, 1/sr.
    mu0, mu : float
        Cosines of the light and of the view from the normal, in (0, 1].
    tau : float
        Optical thickness along the normal, > 0.
    """
    # TODO
    raise NotImplementedError("slab_reflected")


def slab_transmitted(w, E, p, mu0, mu, tau):
    """Single-scattered radiance leaving the far face towards an eye below.

    Parameters as :func:`slab_reflected`; ``mu`` may equal ``mu0`` exactly.
    """
    # TODO
    raise NotImplementedError("slab_transmitted")
