"""Small scenes the lessons render: a blob, slabs with closed forms, and the
built-in scenes shrunk to a size a laptop renders in a second.

Every function returns ``(scene, medium)`` (plus what a closed form needs) so
that checkers pass the medium to :func:`volgi.render.render` and nothing is
read from disk twice.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from cpu_reference.phase import phase_eval
from volgi import closed_forms
from volgi.medium import GridMedium
from volgi.scene import CameraSpec, LightSpec, MediumSpec, PhaseSpec, RenderSpec, Scene, VolumeSpec
from volgi.scene_io import load_scene
from volgi.scenes import scene_path
from volgi.transfer_functions import prepare_medium


def blob(method: str = "shadowed", *, direction=(0.6, -0.7, -0.2), position=(0.3, 0.2, 3.5),
         n: int = 16, pixels: int = 20, slices: int = 24, albedo=(0.9, 0.8, 0.7),
         phase: PhaseSpec = PhaseSpec("hg", g=0.6), scale: float = 6.0, seed: int = 3,
         **render_kw):
    """A lumpy ball of smoke (``n^3`` voxels) lit by a directional light.

    ``direction`` is the light's travel; the default is behind the viewer
    (front-to-back compositing), ``(-0.3, 0.2, 1.0)`` faces the viewer.
    """
    rng = np.random.default_rng(seed)
    z, y, x = np.meshgrid(*(np.linspace(-1, 1, n),) * 3, indexing="ij")
    ball = np.clip(1.0 - (x * x + y * y + z * z), 0.0, 1.0)
    sigma_t = (scale * ball * (0.6 + 0.4 * rng.random(ball.shape))).astype(np.float32)  # (z, y, x)
    d = np.asarray(direction, np.float64)
    d /= np.linalg.norm(d)
    medium = GridMedium(sigma_t, (-1.0, -1.0, -1.0), (1.0, 1.0, 1.0), albedo_const=tuple(albedo))
    scene = Scene("blob", VolumeSpec("blob"),
                  MediumSpec(density_scale=scale, albedo=tuple(albedo), phase=phase),
                  LightSpec(direction=tuple(d), irradiance=(1.0, 1.0, 1.0)),
                  CameraSpec(position=position, width=pixels, height=pixels, fov=45.0),
                  RenderSpec(method=method, slices=slices, light_buffer=pixels, **render_kw))
    return scene, medium


def lopsided(method: str = "shadowed", *, direction=(0.6, -0.7, -0.2), n: int = 16,
             pixels: int = 20, slices: int = 24, scale: float = 3.0, seed: int = 3, **render_kw):
    """A scene with no symmetry for an ordering mistake to hide behind: haze
    that fills the box to its faces and corners (so the first and last slices
    hold medium), a dense lump off the centre, and an albedo that runs from
    red to blue along a diagonal (so what lies in front differs from what lies
    behind, seen from any side). Camera and light as :func:`blob`'s.

    Returns ``(scene, medium)``.
    """
    rng = np.random.default_rng(seed)
    z, y, x = np.meshgrid(*(np.linspace(-1, 1, n),) * 3, indexing="ij")
    lump = np.clip(1.0 - ((x - 0.35) ** 2 + (y + 0.2) ** 2 + (z - 0.3) ** 2) / 0.3, 0.0, 1.0)
    density = 0.25 + 0.15 * rng.random(x.shape) + 1.5 * lump
    ramp = np.clip((x + 2.0 * y + 3.0 * z) / 12.0 + 0.5, 0.0, 1.0)[..., None]   # (z, y, x, 1)
    albedo = (ramp * np.array([0.95, 0.25, 0.1]) + (1 - ramp) * np.array([0.1, 0.35, 0.95]))
    d = np.asarray(direction, np.float64)
    d /= np.linalg.norm(d)
    medium = GridMedium((scale * density).astype(np.float32), (-1.0, -1.0, -1.0), (1.0, 1.0, 1.0),
                        albedo=albedo.astype(np.float32))
    scene = Scene("lopsided", VolumeSpec("lopsided"),
                  MediumSpec(density_scale=scale, albedo=(0.5, 0.3, 0.5),
                             phase=PhaseSpec("hg", g=0.4)),
                  LightSpec(direction=tuple(d), irradiance=(1.0, 1.0, 1.0)),
                  CameraSpec(position=(0.3, 0.2, 3.5), width=pixels, height=pixels, fov=45.0),
                  RenderSpec(method=method, slices=slices, light_buffer=pixels, **render_kw))
    return scene, medium


def reflecting_slab(n_slices: int, tau: float = 1.0, albedo: float = 0.8, g: float = 0.5,
                    theta0_deg: float = 30.0, theta_deg: float = 20.0, pixels: int = 16,
                    method: str = "shadowed", transmitted: bool = False):
    """The homogeneous slab of :func:`volgi.closed_forms.slab_scene` (4 x 0.25 x 4,
    optical thickness ``tau`` along y) lit from above at ``theta0`` from the
    normal, seen from above (or, ``transmitted``, from below) at ``theta``.

    Returns ``(scene, medium, expected)``: ``expected`` is the closed form of
    its single scattering (``docs/ALGORITHM.md`` section 6) with ``E = 1``.
    """
    scene, medium, mu0, mu, cos_theta = closed_forms.slab_scene(
        tau, 0.25, 4.0, theta0_deg, theta_deg, albedo, slices=n_slices, light_buffer=64,
        pixels=pixels, method=method, transmitted=transmitted, phase=PhaseSpec("hg", g=g))
    p = float(phase_eval(scene.medium.phase, np.array([cos_theta]))[0])
    form = closed_forms.slab_transmitted if transmitted else closed_forms.slab_reflected
    return scene, medium, form(albedo, 1.0, p, mu0, mu, tau)


def mirrored_slab(n_slices: int, tau: float = 0.7, tilt_deg: float = 35.0, pixels: int = 6,
                  facing: bool = False):
    """A slab that *is* the box, seen and lit at the same angle ``tilt`` from
    its normal on either side, so the half vector is the slab's normal and
    every slice lies wholly inside it. Albedo 0 and a white background: each
    pixel shows the eye's transmittance ``exp(-tau / cos(tilt))`` exactly, for
    any slice count. ``facing``: the camera looks up from below, so the light
    faces the viewer and the eye composites back to front; the half vector is
    the normal again.

    Returns ``(scene, medium, expected)``.
    """
    t = 0.5
    a = math.radians(tilt_deg)
    w_l = np.array([-math.sin(a), -math.cos(a), 0.0])       # light: down and to -x
    d_v = np.array([-math.sin(a), math.cos(a), 0.0]) if facing else \
        np.array([math.sin(a), -math.cos(a), 0.0])          # view: up to -x, or down to +x
    sig = np.full((2, 2, 2), tau / t, np.float32)
    medium = GridMedium(sig, (-2.0, -t / 2, -2.0), (2.0, t / 2, 2.0), albedo_const=(0.0,) * 3)
    scene = Scene("mirrored_slab", VolumeSpec("slab"),
                  MediumSpec(density_scale=tau / t, albedo=(0.0,) * 3),
                  LightSpec(direction=tuple(w_l)),
                  CameraSpec(type="orthographic", position=tuple(-3.0 * d_v),
                             target=(0.0, 0.0, 0.0), up=(0.0, 0.0, -1.0), extent=0.5,
                             width=pixels, height=pixels),
                  RenderSpec(method="shadowed", slices=n_slices, light_buffer=8,
                             background=(1.0, 1.0, 1.0)))
    return scene, medium, math.exp(-tau / math.cos(a))


def builtin(name: str, *, pixels: int = 64, slices: int = 64, volume: int = 48,
            light_buffer: int = 64, **render_kw):
    """A built-in scene (``volgi scenes``) at a small size: ``pixels`` square
    image, ``slices``, a ``volume``-voxel longest side (procedural volumes only).

    Returns ``(scene, medium)``.
    """
    scene = load_scene(scene_path(name))
    if scene.volume.path is None and scene.volume.source != "frog":
        res = scene.volume.resolution
        k = volume / max(res)
        scene = dataclasses.replace(scene, volume=dataclasses.replace(
            scene.volume, resolution=tuple(max(1, round(r * k)) for r in res)))
    scene = scene.with_camera(width=pixels, height=pixels)
    scene = scene.with_render(slices=slices, light_buffer=light_buffer, **render_kw)
    return scene, prepare_medium(scene)


def with_light(scene: Scene, direction) -> Scene:
    """The scene lit from another direction (travel direction, normalised here)."""
    d = np.asarray(direction, np.float64)
    d = d / np.linalg.norm(d)
    return dataclasses.replace(scene, light=dataclasses.replace(scene.light,
                                                                 direction=tuple(d.tolist())))


def with_medium(scene: Scene, medium: GridMedium, **changes):
    """The scene and its grid medium with ``[medium]`` keys changed (``albedo``,
    ``transport_colour``, ``indirect``, ``phase``); a constant albedo is
    written into both. Returns ``(scene, medium)``."""
    scene = dataclasses.replace(scene, medium=dataclasses.replace(scene.medium, **changes))
    if "albedo" in changes and medium.albedo is None:
        medium = dataclasses.replace(medium, albedo_const=tuple(changes["albedo"]))
    return scene, medium


def leaves(method: str = "shadowed", *, n: int = 32, pixels: int = 32, slices: int = 32,
           surface_shading: float = 1.0, seed: int = 5, albedo=(0.35, 0.75, 0.25)):
    """The seed's "surface shading on the leaves only": a few thin, dense leaves
    (discs of radius 0.4 and thickness 0.06, soft by one voxel) in a faint
    haze, lit from above. Gradients are strong only at the leaves' surfaces, so
    a gradient-weighted blend gives them surface light and leaves the haze
    volume-lit. Returns ``(scene, medium)``.
    """
    rng = np.random.default_rng(seed)
    z, y, x = np.meshgrid(*(np.linspace(-1, 1, n),) * 3, indexing="ij")
    pts = np.stack([x, y, z], axis=-1)                                  # (z, y, x, 3) world xyz
    soft = 2.0 / n
    density = np.full(x.shape, 0.0015)                                  # the haze
    for _ in range(6):
        c = rng.uniform(-0.55, 0.55, 3)
        nrm = rng.normal(size=3)
        nrm /= np.linalg.norm(nrm)
        rel = pts - c
        h = rel @ nrm                                                    # height above the leaf
        r = np.linalg.norm(rel - h[..., None] * nrm, axis=-1)            # distance in its plane
        inside = np.clip((0.03 + soft - np.abs(h)) / soft, 0, 1) * np.clip((0.4 - r) / soft, 0, 1)
        density = np.maximum(density, inside)
    scale = 40.0
    medium = GridMedium((scale * density).astype(np.float32), (-1.0, -1.0, -1.0), (1.0, 1.0, 1.0),
                        albedo_const=tuple(albedo))
    scene = Scene("leaves", VolumeSpec("leaves"),
                  MediumSpec(density_scale=scale, albedo=tuple(albedo), phase=PhaseSpec("hg", g=0.3)),
                  LightSpec(direction=(0.3, -1.0, -0.4), irradiance=(3.0, 3.0, 3.0)),
                  CameraSpec(position=(0.4, 0.9, 3.4), width=pixels, height=pixels, fov=40.0),
                  RenderSpec(method=method, slices=slices, light_buffer=pixels,
                             surface_shading=surface_shading))
    return scene, medium
