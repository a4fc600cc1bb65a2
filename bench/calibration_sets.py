"""Scene sets the fast multiple-scattering models are calibrated and tested on.

``volgi calibrate`` (:mod:`bench.calibrate`) fits a model's coefficients on a
*training* set and reports its error on sets the fit never sees. The generated
sets are written in the scene format (a TOML-shaped dict through
:func:`volgi.scene_io.scene_from_dict`, so every key is validated as a scene
file's would be) and drawn deterministically from a seeded generator:

=========  =============================================================
source     the five families of :data:`SOURCES`: cloud, slab, sphere, wax block,
           CT-like head phantom (a layered density transfer function)
albedo     ``1 - 0.5 * 0.002^u``: 0.5 to 0.999, log-uniform in ``1 - albedo``
           (multiple scattering matters near 1); wax blocks chromatic
g          Henyey-Greenstein, uniform in [-0.5, 0.9]
tau        optical thickness ``density_scale * L`` (``L`` the source's
           nominal size, :data:`NOMINAL_SIZE`), log-uniform in [0.1, 50]; a slab
           lit from behind at most as thick as lets 1% through (else it is black)
light      front (from behind the camera), side (across the view) or behind
           (towards the camera), 10 to 35 degrees off the exact direction
=========  =============================================================

Each set is stratified: the training set holds every source under every light
twice (30 scenes), the held-out set once (15 scenes), with albedo, g and tau
from a Latin hypercube, so no corner of the ranges is left out by chance. The
held-out set is drawn from another seed, with other volume seeds, other
parameters and other view angles. The built-in
scenes (``volgi/scene_files``) are a third set, rendered at their own light,
camera framing and slice count; they are never trained on.

Images and volumes are small (32 x 32 pixels, 32^3 voxels) so that a fit runs
in minutes on two CPU cores; background and ambient are 0 so the error
measures the medium alone. The slice count is the built-in scenes' own (128),
not fewer: the slicer's first-order discretisation error is part of what
the coefficients absorb (at 48 slices single scattering alone is 20-30% too
bright in the densest blocks, and a fit there would dim the multiple
scattering to pay for it), so they are fitted where they are used.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from volgi.scene import Scene
from volgi.scene_io import load_scene, scene_from_dict
from volgi.scenes import builtin_scenes, scene_path

SOURCES = ("cloud", "slab", "sphere", "wax_block", "head_phantom")
LIGHTS = ("front", "side", "behind")

#: world size ``L`` of each source's shape that its optical thickness refers to
#: (``tau = density_scale * L`` at density 1): the cloud's core, the slab's
#: thickness, the sphere's diameter, the wax block's thinnest side, the head's width
NOMINAL_SIZE = {"cloud": 1.0, "slab": 0.4, "sphere": 1.6, "wax_block": 1.2,
                "head_phantom": 1.5}

#: the head phantom's scalars (air 0, skin 0.25, brain 0.3, ventricles 0.15,
#: lesions 0.4, bone 1) to density: every tissue visible, bone densest
HEAD_DENSITY = [[0.0, 0.0], [0.1, 0.0], [0.15, 0.3], [0.25, 0.4], [0.3, 0.6],
                [0.4, 0.8], [0.7, 0.8], [1.0, 1.0]]

ALBEDO_RANGE = (0.5, 0.999)
G_RANGE = (-0.5, 0.9)
TAU_RANGE = (0.1, 50.0)

#: generator seeds and the first volume seed of each generated set
SET_SEEDS = {"train": (20261, 100), "test": (90417, 500)}
#: how often each source x light pair occurs in a generated set
SET_REPEATS = {"train": 2, "test": 1}
SET_NAMES = ("calib-train", "calib-test", "builtin")


@dataclass(frozen=True)
class Case:
    """One drawn scene: what the generator chose, before it is a scene dict."""

    name: str
    source: str
    light: str
    albedo: float
    g: float
    tau: float
    volume_seed: int
    azimuth_deg: float
    elevation_deg: float
    off_deg: float


def _albedo(u: float) -> float:
    """``u`` in [0, 1) to an albedo, log-uniform in ``1 - albedo`` over :data:`ALBEDO_RANGE`."""
    lo, hi = 1.0 - ALBEDO_RANGE[0], 1.0 - ALBEDO_RANGE[1]
    return 1.0 - lo * (hi / lo) ** u


def _tau(u: float) -> float:
    lo, hi = TAU_RANGE
    return lo * (hi / lo) ** u


#: least diffuse transmittance of a slab lit from behind (else its image is black)
MIN_TRANSMITTANCE = 1e-2


def _tau_transmitting(albedo: float, g: float) -> float:
    """The optical thickness at which a slab's diffuse transmittance falls to
    :data:`MIN_TRANSMITTANCE`: diffusion theory's ``exp(-tau sqrt(3 (1 - a)(1 - a g)))``
    (Ishimaru 1978)."""
    k = math.sqrt(3.0 * (1.0 - albedo) * (1.0 - albedo * g))
    return -math.log(MIN_TRANSMITTANCE) / k


def _latin(rng: np.random.Generator, n: int, dims: int) -> np.ndarray:
    """``(n, dims)`` Latin-hypercube samples in [0, 1): one per stratum per dimension."""
    u = (np.arange(n)[:, None] + rng.random((n, dims))) / n
    for d in range(dims):
        u[:, d] = u[rng.permutation(n), d]
    return u


def draw_cases(which: str) -> list[Case]:
    """The cases of the generated set ``which`` (``train`` or ``test``)."""
    if which not in SET_SEEDS:
        raise ValueError(f"set: expected one of {', '.join(SET_SEEDS)}, got {which!r}")
    seed, vol_seed = SET_SEEDS[which]
    rng = np.random.default_rng(seed)
    combos = [(s, li) for s in SOURCES for li in LIGHTS] * SET_REPEATS[which]
    u = _latin(rng, len(combos), 3)
    cases = []
    for i, ((source, light), (ua, ug, ut)) in enumerate(zip(combos, u)):
        albedo, g = _albedo(ua), G_RANGE[0] + (G_RANGE[1] - G_RANGE[0]) * ug
        tau = _tau(ut)
        if source == "slab" and light == "behind":
            tau = min(tau, _tau_transmitting(albedo, g))
        cases.append(Case(
            name=f"{which}{i:02d}_{source}_{light}", source=source, light=light,
            albedo=round(float(albedo), 4), g=round(float(g), 3), tau=round(float(tau), 3),
            volume_seed=vol_seed + i,
            azimuth_deg=float(rng.uniform(0.0, 360.0)),
            elevation_deg=float(rng.uniform(-15.0, 35.0)),
            off_deg=float(rng.uniform(10.0, 35.0))))
    return cases


def _unit(v) -> np.ndarray:
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v)


def _rotate_towards(d: np.ndarray, other: np.ndarray, angle_deg: float) -> np.ndarray:
    """``d`` turned by ``angle_deg`` in the plane of ``d`` and ``other``."""
    t = _unit(other - np.dot(other, d) * d)
    a = math.radians(angle_deg)
    return math.cos(a) * d + math.sin(a) * t


def light_direction(view: np.ndarray, light: str, off_deg: float, up=(0.0, 1.0, 0.0)):
    """The direction the light travels for a camera looking along ``view``:
    ``front`` travels with the view (the camera's side is lit), ``behind``
    towards the camera, ``side`` across; each turned ``off_deg`` downwards
    (the light comes from above, as a sun's does)."""
    down = -np.asarray(up, np.float64)
    base = {"front": view, "behind": -view,
            "side": _unit(np.cross(view, np.asarray(up, np.float64)))}[light]
    return _unit(_rotate_towards(_unit(base), down, off_deg))


def _albedo_rgb(case: Case) -> list[float]:
    """Grey, except wax: warm (red survives deepest), every channel >= 0.5."""
    a = case.albedo
    if case.source != "wax_block":
        return [a, a, a]
    return [a, max(0.5, 1.0 - 2.0 * (1.0 - a)), max(0.5, 1.0 - 4.0 * (1.0 - a))]


def _volume_section(case: Case, voxels: int) -> dict:
    if case.source == "slab":
        t = NOMINAL_SIZE["slab"]
        return {"source": "slab", "resolution": [16, 8, 16], "size": [3.0, t, 3.0]}
    return {"source": case.source, "resolution": voxels, "seed": case.volume_seed}


def _slab_view_light(case: Case) -> tuple[np.ndarray, np.ndarray]:
    """View and light of a slab case: the camera above at 30-60 degrees from
    the normal (below, looking up, when lit from behind), the light from above
    at ``10 + off`` degrees, travelling with the view's azimuth (front, behind)
    or across it (side)."""
    az = math.radians(case.azimuth_deg)
    th = math.radians(30.0 + 30.0 * (case.elevation_deg + 15.0) / 50.0)
    h = np.array([math.sin(az), 0.0, math.cos(az)])                 # view's azimuth
    up_y = 1.0 if case.light == "behind" else -1.0
    view = _unit(math.sin(th) * h + up_y * math.cos(th) * np.array([0.0, 1.0, 0.0]))
    h_l = np.cross(h, [0.0, 1.0, 0.0]) if case.light == "side" else h
    th0 = math.radians(10.0 + case.off_deg)
    w_l = _unit(math.sin(th0) * _unit(h_l) - math.cos(th0) * np.array([0.0, 1.0, 0.0]))
    return view, w_l


def case_dict(case: Case, size: int = 32, slices: int = 128, voxels: int = 32) -> dict:
    """``case`` as a scene-format dict (``docs/SCENE_FORMAT.md``)."""
    if case.source == "slab":   # orthographic, the slab fills the view
        view, w_l = _slab_view_light(case)
        camera = {"type": "orthographic", "extent": 1.2, "up": [0.0, 1.0, 0.0]}
    else:
        az, el = math.radians(case.azimuth_deg), math.radians(case.elevation_deg)
        view = _unit([-math.sin(az) * math.cos(el), -math.sin(el), -math.cos(az) * math.cos(el)])
        w_l = light_direction(view, case.light, case.off_deg)
        camera = {"type": "perspective", "fov": 38.0, "up": [0.0, 1.0, 0.0]}
    camera.update(position=[float(x) for x in -4.0 * view], target=[0.0, 0.0, 0.0],
                  width=size, height=size)
    return {
        "name": case.name,
        "description": f"calibration scene: {case.source}, light {case.light}, albedo "
                       f"{case.albedo}, g {case.g}, tau {case.tau}",
        "volume": _volume_section(case, voxels),
        **({"transfer": {"density": HEAD_DENSITY}} if case.source == "head_phantom" else {}),
        "medium": {"density_scale": case.tau / NOMINAL_SIZE[case.source],
                   "albedo": _albedo_rgb(case), "phase": {"type": "hg", "g": case.g}},
        "light": {"direction": [float(x) for x in w_l], "irradiance": 3.0},
        "camera": camera,
        "render": {"slices": slices, "light_buffer": size, "taps": 4},
    }


def generated_set(which: str, size: int = 32, slices: int = 128) -> list[Scene]:
    """The scenes of the generated set ``which`` (``train`` or ``test``)."""
    return [scene_from_dict(case_dict(c, size, slices)) for c in draw_cases(which)]


def builtin_set(size: int = 48) -> list[Scene]:
    """The built-in scenes at ``size`` x ``size`` pixels, with their own light,
    framing, slices and light buffer."""
    return [load_scene(path).with_camera(width=size, height=size)
            for path in builtin_scenes().values()]


def resolve_groups(spec: str, size: Optional[int] = None,
                   loose: str = "scenes") -> list[tuple[str, list[Scene]]]:
    """Scene groups named by a comma-separated ``spec``: each set name of
    :data:`SET_NAMES` is a group of its own; built-in scene names and scene
    files together form the group ``loose``. ``size`` overrides every image side.

    Examples
    --------
    >>> [(g, len(s)) for g, s in resolve_groups("calib-test,cloud,sphere")]
    [('calib-test', 15), ('scenes', 2)]
    """
    groups: dict[str, list[Scene]] = {}
    makers = {"calib-train": lambda: generated_set("train"),
              "calib-test": lambda: generated_set("test"), "builtin": builtin_set}
    for item in (x.strip() for x in spec.split(",")):
        if item in makers:
            groups.setdefault(item, []).extend(makers[item]())
        elif item:
            groups.setdefault(loose, []).append(load_scene(scene_path(item)))
    if not groups:
        raise ValueError(f"scenes: expected set names ({', '.join(SET_NAMES)}), built-in "
                         f"scene names or .toml files, got {spec!r}")
    if size is not None:
        groups = {g: [s.with_camera(width=size, height=size) for s in scs]
                  for g, scs in groups.items()}
    return list(groups.items())
