"""Closed forms of ``docs/ALGORITHM.md`` section 6 and the one slab scene they hold for.

A homogeneous slab ``|y| <= thickness / 2``, wide in x and z, of optical
thickness ``tau`` along its normal, lit by a directional light at ``theta0``
from the normal (``mu0 = cos theta0``) and seen by an orthographic camera at
``theta`` (``mu = cos theta``), has for single scattering of albedo ``w``,
irradiance ``E`` and phase value ``p``:

- reflected  ``L = w E p mu0 / (mu0 + mu) (1 - exp(-tau (1/mu0 + 1/mu)))``;
- transmitted ``L = w E p mu0 / (mu0 - mu) (exp(-tau/mu0) - exp(-tau/mu))``,
  with the limit ``w E p (tau/mu) exp(-tau/mu)`` at ``mu = mu0``;
- transmittance along a path of optical depth ``tau``: ``exp(-tau)``.

:func:`slab_scene` builds that slab as a scene and its medium, for every test,
bench and lesson that checks a renderer against these forms. The phase value is
left to the caller (the core evaluates no phase function); the builder returns
the scattering cosine ``dot(w_l, -d_v)`` it needs.
"""
from __future__ import annotations

import math
from typing import Optional

import numpy as np

from .medium import GridMedium
from .scene import (RGB, CameraSpec, LightSpec, MediumSpec, PhaseSpec, RenderSpec, Scene,
                    VolumeSpec)

__all__ = ["transmittance", "slab_reflected", "slab_transmitted", "slab_single_scattering",
           "slab_scene"]


def transmittance(tau: float) -> float:
    """Transmittance ``exp(-tau)`` of a path of optical depth ``tau``."""
    return math.exp(-tau)


def slab_reflected(w, E, p, mu0, mu, tau):
    """Single-scattered radiance reflected by a homogeneous slab."""
    return w * E * p * mu0 / (mu0 + mu) * (1.0 - math.exp(-tau * (1.0 / mu0 + 1.0 / mu)))


def slab_transmitted(w, E, p, mu0, mu, tau):
    """Single-scattered radiance transmitted through a homogeneous slab (the
    limit ``w E p (tau/mu) exp(-tau/mu)`` when ``mu = mu0``)."""
    if abs(mu - mu0) < 1e-12:
        return w * E * p * (tau / mu) * math.exp(-tau / mu)
    return w * E * p * mu0 / (mu0 - mu) * (math.exp(-tau / mu0) - math.exp(-tau / mu))


def slab_single_scattering(side: str, mu0, mu, tau, w, p, E=1.0):
    """:func:`slab_reflected` or :func:`slab_transmitted` by ``side``
    (``"reflected"`` or ``"transmitted"``)."""
    if side == "reflected":
        return slab_reflected(w, E, p, mu0, mu, tau)
    if side == "transmitted":
        return slab_transmitted(w, E, p, mu0, mu, tau)
    raise ValueError(f"side: expected 'reflected' or 'transmitted', got {side!r}")


def _cos_sin_deg(angle_deg: float) -> tuple[float, float]:
    """``cos`` and ``sin`` of an angle in degrees, exact at multiples of 90
    (so an azimuth of 90 puts the view exactly in the y-z plane)."""
    quarter, rest = divmod(float(angle_deg), 90.0)
    if rest == 0.0:
        return ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))[int(quarter) % 4]
    a = math.radians(angle_deg)
    return math.cos(a), math.sin(a)


def slab_scene(tau=1.0, thickness=0.25, width=4.0, theta0_deg=30.0, theta_deg=20.0,
               albedo=0.8, g=0.0, transmitted=False, slices=64, light_buffer=64,
               pixels=8, method="shadowed", n_xz=4, n_y=4, extent=1.0, *,
               phase: Optional[PhaseSpec] = None, view_azimuth_deg: float = 0.0,
               distance: float = 3.0, up=(0.0, 0.0, 1.0), irradiance: RGB = (1.0, 1.0, 1.0),
               ambient: RGB = (0.0, 0.0, 0.0), background: RGB = (0.0, 0.0, 0.0),
               extinction: RGB = (1.0, 1.0, 1.0)):
    """The homogeneous slab, thin along y, lit from above by a directional light
    at ``theta0`` from the normal, seen by an orthographic camera at ``theta``.

    Parameters
    ----------
    tau : float
        Optical thickness along the normal; ``sigma_t = tau / thickness``.
    thickness, width : float
        World extent along y, and along x and z.
    theta0_deg, theta_deg : float
        Light and view angles from the normal, in degrees. The light travels in
        the x-y plane.
    albedo : float
        Grey single-scattering albedo.
    g : float
        HG asymmetry (0: isotropic), unless ``phase`` is given.
    transmitted : bool
        Camera below the slab looking up (transmission) instead of above
        looking down (reflection).
    slices, light_buffer, method : the ``[render]`` keys.
    pixels : int
        Square image side.
    n_xz, n_y : int
        Voxel counts of the medium's grid across and through the slab.
    extent : float
        Orthographic view height (world units).
    phase : PhaseSpec, optional
        Any phase function (overrides ``g``).
    view_azimuth_deg : float
        Azimuth of the view around the normal, from the light's plane (0: the
        view lies in the x-y plane with the light; 90: in the y-z plane).
    distance : float
        Camera distance from the slab's centre, which it looks at.
    up : (3,) float
        Camera up vector.
    irradiance, ambient, background, extinction : RGB
        As in the scene file.

    Returns
    -------
    scene : Scene
    medium : GridMedium
        ``sigma_t`` ``(n_xz, n_y, n_xz)`` ``(z, y, x)`` float32, the box the slab fills.
    mu0, mu : float
        Cosines of the light and view angles from the normal.
    cos_theta : float
        The scattering cosine ``dot(w_l, -d_v)`` the phase function sees.
    """
    t0, t1 = math.radians(theta0_deg), math.radians(theta_deg)
    w_l = np.array([math.sin(t0), -math.cos(t0), 0.0])
    ca, sa = _cos_sin_deg(view_azimuth_deg)
    # camera below looking up (transmitted), or above looking down
    d_y = math.cos(t1) if transmitted else -math.cos(t1)
    d_v = np.array([math.sin(t1) * ca, d_y, math.sin(t1) * sa])
    sigma_t = tau / thickness
    sig = np.full((n_xz, n_y, n_xz), sigma_t, np.float32)    # (z, y, x) per world unit
    half = (width / 2, thickness / 2, width / 2)
    medium = GridMedium(sig, tuple(-h for h in half), half, albedo_const=(albedo,) * 3,
                        extinction=tuple(extinction))
    if phase is None:
        phase = PhaseSpec("hg", g=g) if g else PhaseSpec("isotropic")
    scene = Scene(
        "slab", VolumeSpec("slab", resolution=(n_xz, n_y, n_xz), size=(width, thickness, width)),
        MediumSpec(density_scale=sigma_t, albedo=(albedo,) * 3, phase=phase,
                   extinction=tuple(extinction)),
        LightSpec(direction=tuple(w_l), irradiance=tuple(irradiance), ambient=tuple(ambient)),
        CameraSpec(type="orthographic", position=tuple(-distance * d_v),
                   target=(0.0, 0.0, 0.0), up=tuple(up), extent=extent, width=pixels,
                   height=pixels),
        RenderSpec(method=method, slices=slices, light_buffer=light_buffer,
                   background=tuple(background)),
    )
    return scene, medium, math.cos(t0), math.cos(t1), float(np.dot(w_l, -d_v))
