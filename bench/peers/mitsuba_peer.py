"""Mitsuba 3 as an independent peer renderer.

:func:`mitsuba_scene_dict` maps a :class:`volgi.scene.Scene` and its prepared
:class:`volgi.medium.GridMedium` to a Mitsuba 3 scene dictionary;
:func:`render_mitsuba` renders it. Mitsuba is imported lazily (it is a
test/bench extra, not a dependency of the core).

What maps, and how (each point checked against Mitsuba 3.9.1):

- Integrator ``volpath``. **Depth**: our depth counts scattering events (1 =
  single scattering); Mitsuba's ``max_depth`` counts path vertices after the
  camera, emitter hits included (1 = directly visible emitters only, 2 =
  direct illumination). Null interfaces (the box's ``null`` BSDF) do not count.
  Hence ``mitsuba max_depth = our depth + 1`` (-1, unbounded, stays -1); see
  :func:`mitsuba_max_depth`. Verified: ``max_depth=2`` matches the slab
  single-scattering closed form and ``max_depth=3`` is brighter
  (``tests/test_peers.py``).
- Medium: a ``cube`` shape filling the box, ``null`` BSDF, ``heterogeneous``
  interior medium. ``sigma_t`` is a ``gridvolume`` whose unit cube is mapped to
  the box by ``to_world = translate(box_min) @ scale(box_max - box_min)``.
  Mitsuba's grid data are ``(z, y, x, channels)`` and cell-centred (the value of
  voxel ``i`` is reached at ``(i + 0.5) / n``, clamped at the border), exactly
  our convention, so the array is passed as is. ``filter_type = trilinear``,
  ``scale = 1`` (the GridMedium's sigma_t is already per world unit).
  Chromatic extinction maps to a 3-channel ``raw`` grid
  ``sigma_t * extinction[c]``. Albedo: constant RGB or an RGB grid with the same
  transform.
- Phase: ``isotropic``; ``hg`` natively (Mitsuba's ``g > 0`` is forward
  scattering, as ours: checked by evaluating the plugin with ``wo = -wi``);
  every other type of :data:`volgi.scene.PHASE_TYPES` (Schlick,
  Cornette-Shanks, Mie hazy/murky, mixtures) as a ``tabphase`` table of
  :data:`TABPHASE_SAMPLES` values of our ``p(mu)``: Mitsuba's table is indexed by
  ``-dot(wi, wo)``, which is our ``cos_theta = dot(w_l, -d_v)``, so the table is
  our function sampled on ``mu in [-1, 1]`` (piecewise linear; very peaked lobes
  lose their tip).
- Light: ``directional`` emitter, ``direction`` = direction of travel,
  ``irradiance`` = E. Ambient: ``constant`` emitter of that radiance.
- Background: our images composite over black, so directly visible emitters
  are hidden (``hide_emitters = True``), unless the background equals the
  ambient radiance, in which case the constant emitter is left visible (seen
  through the medium, as ours composites the background).
- Camera: ``perspective`` with ``fov_axis = 'y'`` and ``fov``, or
  ``orthographic`` with ``to_world = look_at @ scale(half_w, half_w, 1)`` (its
  local image plane spans x in [-1, 1] and y in [-1/aspect, 1/aspect]).
  ``look_at(position, target, up)``; Mitsuba's image has row 0 at the top with
  ``up`` towards it and is not mirrored (checked with an asymmetric volume).
- Film: ``hdrfilm``, ``box`` reconstruction filter, ``rgb`` float32 linear.
  Mitsuba averages over each pixel's footprint; our renderers shoot through the
  pixel centre (a difference only at edges).

What does not map (reported by :func:`unmapped_features`, warned about by
:func:`mitsuba_scene_dict`):

- emission (Mitsuba 3.9's ``heterogeneous`` medium has no emitted radiance);
- a background colour other than black or the ambient radiance;
- the slicers' own approximations (indirect blur, transport colour, cone angle,
  jitter, surface shading, float16 buffers): Mitsuba solves the exact RTE;
- label volumes are not special: they arrive already turned into a GridMedium.
"""
from __future__ import annotations

import math
import time
import warnings
from typing import Optional

import numpy as np

from volgi.camera import camera_frame
from volgi.medium import GridMedium
from volgi.scene import PhaseSpec, Scene

TABPHASE_SAMPLES = 2049
#: Samples per pixel of the bench's Mitsuba row on its CPU (scalar) variant.
BENCH_CPU_SPP = 64


def mitsuba_max_depth(depth: int) -> int:
    """Mitsuba ``max_depth`` for our depth (number of scattering events).

    Parameters
    ----------
    depth : int
        Scattering events; 1 is single scattering; a negative value means
        unbounded.

    Returns
    -------
    int
        ``depth + 1``, or -1 for unbounded.
    """
    return -1 if depth < 0 else int(depth) + 1


def phase_value(spec: PhaseSpec, mu: np.ndarray) -> np.ndarray:
    """Our phase function (``docs/ALGORITHM.md`` section 5) at ``mu = cos_theta``.

    Parameters
    ----------
    spec : PhaseSpec
    mu : ndarray
        Cosines in [-1, 1].

    Returns
    -------
    ndarray
        ``p(mu)`` in 1/sr (integrates to 1 over the sphere), float64.
    """
    mu = np.asarray(mu, dtype=np.float64)
    t = spec.type
    inv4pi = 1.0 / (4.0 * math.pi)
    if t == "isotropic":
        return np.full_like(mu, inv4pi)
    if t in ("hg", "cornette_shanks"):
        g = spec.g
        d = (1.0 - g) ** 2 + 2.0 * g * (1.0 - mu)
        if t == "hg":
            return (1.0 - g * g) * inv4pi / d ** 1.5
        return 3.0 * (1.0 - g * g) * (1.0 + mu * mu) / (8.0 * math.pi * (2.0 + g * g) * d ** 1.5)
    if t == "schlick":
        k = 1.55 * spec.g - 0.55 * spec.g ** 3
        return (1.0 - k * k) * inv4pi / (1.0 - k * mu) ** 2
    if t == "mie_hazy":
        return (0.5 + 4.5 * ((1.0 + mu) / 2.0) ** 8) * inv4pi
    if t == "mie_murky":
        return (0.5 + 16.5 * ((1.0 + mu) / 2.0) ** 32) * inv4pi
    if t == "mix":
        if spec.a is None or spec.b is None:
            raise ValueError("phase 'mix' needs both lobes a and b")
        return spec.weight * phase_value(spec.a, mu) + (1.0 - spec.weight) * phase_value(spec.b, mu)
    raise ValueError(f"phase type {t!r} has no Mitsuba mapping")


def _phase_dict(spec: PhaseSpec) -> dict:
    if spec.type == "isotropic" or (spec.type in ("hg", "schlick") and spec.g == 0.0):
        return {"type": "isotropic"}
    if spec.type == "hg":
        return {"type": "hg", "g": float(spec.g)}
    mu = np.linspace(-1.0, 1.0, TABPHASE_SAMPLES)   # tabphase index = -dot(wi, wo) = our mu
    values = phase_value(spec, mu)
    return {"type": "tabphase", "values": ", ".join(f"{v:.9g}" for v in values)}


def unmapped_features(scene: Scene, medium: GridMedium) -> list[str]:
    """What of ``scene`` Mitsuba cannot reproduce (empty when it maps fully).

    Parameters
    ----------
    scene : Scene
    medium : GridMedium

    Returns
    -------
    list of str
        One human-readable line per feature that is dropped.
    """
    notes = []
    if medium.emission is not None or scene.medium.emission is not None:
        notes.append("emission: Mitsuba 3.9 heterogeneous media have no emitted radiance; dropped")
    bg = tuple(scene.render.background)
    if any(c != 0.0 for c in bg) and bg != tuple(scene.light.ambient):
        notes.append(f"background {bg}: only black or the ambient radiance maps; rendered black")
    if scene.light.type != "directional":
        notes.append(f"light type {scene.light.type!r}: only directional lights map")
    return notes


def _rgb(c) -> dict:
    return {"type": "rgb", "value": [float(v) for v in c]}


def _interior_dict(scene: Scene, medium: GridMedium, grid_to_world, mi) -> dict:
    """The box's ``heterogeneous`` medium: sigma_t (and an albedo grid) as
    ``gridvolume`` s on the unit cube mapped to the box, and the phase."""
    sig = np.ascontiguousarray(medium.sigma_t, dtype=np.float32)       # (z, y, x)
    if len(set(medium.extinction)) > 1:
        sig = sig[..., None] * np.asarray(medium.extinction, np.float32)  # (z, y, x, 3)
        raw = True
    else:
        sig = sig[..., None] * np.float32(medium.extinction[0])          # (z, y, x, 1)
        raw = False
    sigma_t = {"type": "gridvolume", "data": mi.TensorXf(np.ascontiguousarray(sig)),
               "to_world": grid_to_world, "filter_type": "trilinear", "raw": raw}
    if medium.albedo is not None:
        albedo = {"type": "gridvolume",
                  "data": mi.TensorXf(np.ascontiguousarray(medium.albedo, dtype=np.float32)),
                  "to_world": grid_to_world, "filter_type": "trilinear", "raw": True}
    else:
        albedo = {"type": "constvolume", "value": _rgb(medium.albedo_const)}
    return {"type": "heterogeneous", "sigma_t": sigma_t, "albedo": albedo,
            "scale": 1.0, "phase": _phase_dict(scene.medium.phase)}


def _sensor_dict(scene: Scene, spp: int, seed: int, T) -> dict:
    """Perspective (``fov`` on y) or orthographic sensor looking as our camera,
    with a box-filtered float32 RGB film and an ``independent`` sampler."""
    cam = scene.camera
    frame = camera_frame(cam)
    look = T().look_at(origin=list(map(float, cam.position)),
                       target=list(map(float, cam.target)),
                       up=list(map(float, cam.up)))
    film = {"type": "hdrfilm", "width": int(cam.width), "height": int(cam.height),
            "rfilter": {"type": "box"}, "pixel_format": "rgb",
            "component_format": "float32"}
    sampler = {"type": "independent", "sample_count": int(spp), "seed": int(seed)}
    if cam.type == "orthographic":
        sensor = {"type": "orthographic",
                  "to_world": look.scale([frame.half_w, frame.half_w, 1.0])}
    else:
        sensor = {"type": "perspective", "fov_axis": "y", "fov": float(cam.fov),
                  "to_world": look}
    sensor.update(film=film, sampler=sampler)
    return sensor


def mitsuba_scene_dict(scene: Scene, medium: GridMedium, max_depth: int = 1,
                       spp: int = 64, seed: int = 0, variant: str = "scalar_rgb",
                       rr_depth: Optional[int] = None) -> dict:
    """Mitsuba 3 scene dictionary equivalent to ``scene`` with ``medium``.

    Parameters
    ----------
    scene : Scene
        Light, camera, phase function and background are read from it.
    medium : GridMedium
        sigma_t, albedo and the box.
    max_depth : int
        *Our* depth: scattering events (1 = single scattering, -1 = unbounded).
        Converted with :func:`mitsuba_max_depth`.
    spp : int
        Samples per pixel (``independent`` sampler).
    seed : int
        Sampler seed.
    variant : str
        Mitsuba variant; it is set (``mi.set_variant``) before building
        transforms and tensors.
    rr_depth : int, optional
        Mitsuba's Russian-roulette start depth (in Mitsuba's vertex count);
        default: after the last vertex (no roulette) for a bounded depth, 5 otherwise.

    Returns
    -------
    dict
        Ready for ``mi.load_dict``. Unmappable features are warned about
        (:func:`unmapped_features`).
    """
    import mitsuba as mi
    mi.set_variant(variant)
    for note in unmapped_features(scene, medium):
        warnings.warn(f"mitsuba peer: {note}", stacklevel=2)

    T = mi.ScalarTransform4f
    bmin = np.asarray(medium.box_min, dtype=np.float64)
    bmax = np.asarray(medium.box_max, dtype=np.float64)
    size = bmax - bmin
    centre = 0.5 * (bmin + bmax)
    grid_to_world = T().translate(bmin.tolist()).scale(size.tolist())   # [0,1]^3 -> box

    mdepth = mitsuba_max_depth(max_depth)
    if rr_depth is None:
        rr_depth = (mdepth + 1) if mdepth > 0 else 5
    light = scene.light
    ambient = tuple(float(c) for c in light.ambient)
    bg = tuple(float(c) for c in scene.render.background)
    show_ambient = light.has_ambient and bg == ambient
    d = {
        "type": "scene",
        "integrator": {"type": "volpath", "max_depth": mdepth, "rr_depth": int(rr_depth),
                       "hide_emitters": not show_ambient},
        "sensor": _sensor_dict(scene, spp, seed, T),
        "box": {"type": "cube",
                "to_world": T().translate(centre.tolist()).scale((0.5 * size).tolist()),
                "bsdf": {"type": "null"},
                "interior": _interior_dict(scene, medium, grid_to_world, mi)},
        "sun": {"type": "directional", "direction": list(map(float, light.direction)),
                "irradiance": _rgb(light.irradiance)},
    }
    if light.has_ambient:
        d["ambient"] = {"type": "constant", "radiance": _rgb(ambient)}
    return d


def render_mitsuba(scene: Scene, medium: GridMedium, spp: int = 64, max_depth: int = 1,
                   seed: int = 0, variant: str = "scalar_rgb",
                   rr_depth: Optional[int] = None) -> tuple[np.ndarray, float]:
    """Render ``scene`` with Mitsuba 3.

    Parameters
    ----------
    scene, medium
        As for :func:`mitsuba_scene_dict`.
    spp : int
        Samples per pixel.
    max_depth : int
        Our depth (scattering events; 1 = single scattering; -1 unbounded).
    seed : int
    variant : str
        e.g. ``"scalar_rgb"``, ``"llvm_ad_rgb"``, ``"cuda_ad_rgb"``.
    rr_depth : int, optional
        See :func:`mitsuba_scene_dict`.

    Returns
    -------
    image : ndarray
        ``(H, W, 3)`` float32 linear radiance, row 0 at the top.
    seconds : float
        Wall time of scene loading plus rendering (JIT variants synchronised);
        :class:`ResidentMitsuba` times the two apart.
    """
    t0 = time.perf_counter()
    ms = ResidentMitsuba(scene, medium, max_depth=max_depth, spp=spp, seed=seed,
                         variant=variant, rr_depth=rr_depth)
    arr, _ = ms.render(spp, seed)
    return arr, time.perf_counter() - t0


class ResidentMitsuba:
    """A Mitsuba scene loaded once (``mi.load_dict``: its volume on the
    device), then frames (``mi.render``), timed apart as ours are: the build
    in ``build_seconds``, each frame by :meth:`render`."""

    def __init__(self, scene: Scene, medium: GridMedium, max_depth: int = 1, spp: int = 64,
                 seed: int = 0, variant: str = "scalar_rgb", rr_depth: Optional[int] = None):
        import drjit as dr
        import mitsuba as mi
        t0 = time.perf_counter()
        d = mitsuba_scene_dict(scene, medium, max_depth=max_depth, spp=spp, seed=seed,
                               variant=variant, rr_depth=rr_depth)
        self.scene = mi.load_dict(d)
        dr.sync_thread()
        self.build_seconds = time.perf_counter() - t0
        self.hw = (scene.camera.height, scene.camera.width)

    def render(self, spp: int, seed: int = 0) -> tuple[np.ndarray, float]:
        """``(image, seconds)``: one frame, synchronised, read back."""
        import drjit as dr
        import mitsuba as mi
        t0 = time.perf_counter()
        img = mi.render(self.scene, spp=int(spp), seed=int(seed))
        arr = np.array(img, dtype=np.float32)
        dr.sync_thread()
        seconds = time.perf_counter() - t0
        arr = arr.reshape(*self.hw, -1)[..., :3]
        return np.nan_to_num(arr, nan=0.0, posinf=0.0, neginf=0.0).astype(np.float32), seconds


def bench_render(scene: Scene, medium: GridMedium, *, spp: int, max_depth: int,
                 gpu: bool) -> tuple[np.ndarray, float, list[str]]:
    """The :data:`bench.peers.PEERS` entry: :func:`render_mitsuba` on
    ``cuda_ad_rgb`` where there is a GPU, else on ``scalar_rgb`` at no more than
    :data:`BENCH_CPU_SPP` samples per pixel (the scalar variant renders one
    path at a time); the scene's own seed.

    Returns
    -------
    image : ndarray
    seconds : float
        The render alone (``mi.render``, synchronised).
    notes : list of str
        The variant and samples, then :func:`unmapped_features`.
    build_seconds : float
        The scene's load (``mi.load_dict``), apart: the bench's build column.
    """
    variant = "cuda_ad_rgb" if gpu else "scalar_rgb"
    spp = int(spp if gpu else min(spp, BENCH_CPU_SPP))
    ms = ResidentMitsuba(scene, medium, max_depth=int(max_depth), spp=spp,
                         seed=scene.render.seed, variant=variant)
    image, seconds = ms.render(spp, scene.render.seed)
    notes = [f"variant {variant}, {spp} spp"] + unmapped_features(scene, medium)
    return image, seconds, notes, ms.build_seconds
