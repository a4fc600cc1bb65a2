"""Closed forms of ``docs/ALGORITHM.md`` section 6 and the slab scenes they hold for."""
from __future__ import annotations

import math

import numpy as np

from volgi.medium import GridMedium
from volgi.scene import CameraSpec, LightSpec, MediumSpec, PhaseSpec, RenderSpec, Scene, VolumeSpec


def slab_reflected(w, E, p, mu0, mu, tau):
    """Single-scattered radiance reflected by a homogeneous slab."""
    return w * E * p * mu0 / (mu0 + mu) * (1.0 - math.exp(-tau * (1.0 / mu0 + 1.0 / mu)))


def slab_transmitted(w, E, p, mu0, mu, tau):
    """Single-scattered radiance transmitted through a homogeneous slab."""
    if abs(mu - mu0) < 1e-12:
        return w * E * p * (tau / mu) * math.exp(-tau / mu)
    return w * E * p * mu0 / (mu0 - mu) * (math.exp(-tau / mu0) - math.exp(-tau / mu))


def slab_scene(tau=1.0, thickness=0.25, width=4.0, theta0_deg=30.0, theta_deg=20.0,
               albedo=0.8, g=0.0, transmitted=False, slices=64, light_buffer=64,
               pixels=8, method="shadowed", n_xz=4, n_y=4, extent=1.0):
    """A homogeneous slab, thin along y, lit from above by a directional light
    at ``theta0`` from the normal, seen by an orthographic camera at ``theta``
    (from above for reflection, from below for transmission).

    Returns ``(scene, medium, mu0, mu, cos_theta)`` where ``cos_theta`` is the
    scattering cosine ``dot(w_l, -d_v)`` the phase function sees.
    """
    t0, t1 = math.radians(theta0_deg), math.radians(theta_deg)
    w_l = np.array([math.sin(t0), -math.cos(t0), 0.0])
    if transmitted:   # camera below, looking up and slightly sideways
        d_v = np.array([math.sin(t1), math.cos(t1), 0.0])
    else:             # camera above, looking down from the other side
        d_v = np.array([math.sin(t1), -math.cos(t1), 0.0])
    mu0, mu = math.cos(t0), math.cos(t1)
    sigma_t = tau / thickness
    sig = np.full((n_y, n_xz, n_xz), sigma_t, np.float32)[:, :, :]      # (z, y, x)
    sig = np.full((n_xz, n_y, n_xz), sigma_t, np.float32)
    half = (width / 2, thickness / 2, width / 2)
    medium = GridMedium(sig, tuple(-h for h in half), half, albedo_const=(albedo,) * 3)
    pos = tuple(-3.0 * d_v)
    up = (0.0, 0.0, 1.0)
    scene = Scene(
        "slab", VolumeSpec("slab", size=(width, thickness, width)),
        MediumSpec(density_scale=sigma_t, albedo=(albedo,) * 3,
                   phase=PhaseSpec("hg", g=g) if g else PhaseSpec("isotropic")),
        LightSpec(direction=tuple(w_l), irradiance=(1.0, 1.0, 1.0)),
        CameraSpec(type="orthographic", position=pos, target=(0.0, 0.0, 0.0), up=up,
                   extent=extent, width=pixels, height=pixels),
        RenderSpec(method=method, slices=slices, light_buffer=light_buffer),
    )
    return scene, medium, mu0, mu, float(np.dot(w_l, -d_v))
