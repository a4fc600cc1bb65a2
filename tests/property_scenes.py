"""Random small scenes for the property suite (:mod:`tests.test_properties`),
and the closed forms its bounds are made of.

Scenes are drawn as the dict a TOML file parses to and validated by
:func:`volgi.scene_io.scene_from_dict`, so every example is a scene a user
could write; the knobs cover the extremes the loader accepts (density 0 and
1e30, g = +-0.9999, one slice, the smallest light buffer, light along an axis,
a direction of scale 1e200, the camera inside the box at fov 179.9,
irradiance 1e30). Volumes are the procedural built-ins at 4-12 voxels a side.

Optional ``[transfer]`` maps put albedo and emission on the grid. Two
families of strategies:

- :func:`scene_dicts`: everything the CPU reference renders, for the
  properties checked on NumPy (no compile cost per feature set);
- :func:`warp_scene_dicts`: a few feature combinations only (HG phase, grey
  or chromatic extinction, ambient on, no emission, no surfaces, one blur
  configuration), because every Warp feature set is a kernel compiled once
  per process (about half a second each on the CPU device).
"""
from __future__ import annotations

import copy
import math

import numpy as np
from hypothesis import assume
from hypothesis import strategies as st

from cpu_reference.phase import SCHLICK_K_MAX
from volgi.constants import SPECULAR
from volgi.errors import MethodError, SceneError
from volgi.registry import METHODS
from volgi.scene import PhaseSpec
from volgi.scene_io import scene_from_dict
from volgi.scene_schema import KEYS

INV_4PI = 1.0 / (4.0 * math.pi)
#: the procedural volumes a scene may name (``frog`` is a file: too big here)
SOURCES = ("sphere", "cloud", "slab", "empty", "voxel", "wax_block", "head_phantom")
G_EXTREMES = (0.0, 0.9999, -0.9999)
#: the smallest light buffer the loader accepts, its neighbour, and two usual sides
LB_MIN = int(KEYS["render.light_buffer"].lo)
LIGHT_BUFFERS = (LB_MIN, LB_MIN + 1, 8, 16)
AXES = ([0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0],
        [1e200, 1e200, 0.0])


def floats(lo: float, hi: float):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def rgb(channel):
    return st.lists(channel, min_size=3, max_size=3)


def grey_or_rgb(channel):
    """One value for the three channels, or three values."""
    return st.one_of(channel.map(lambda v: [v, v, v]), rgb(channel))


def vectors(min_norm: float = 0.1):
    """A direction of any length: an axis, a huge one, or a random one."""
    rand = st.lists(floats(-1.0, 1.0), min_size=3, max_size=3).filter(
        lambda v: math.fsum(x * x for x in v) > min_norm ** 2)
    return st.one_of(st.sampled_from(AXES), rand)


def unit(v) -> np.ndarray:
    v = np.asarray(v, np.float64)
    v = v / np.max(np.abs(v))            # no overflow for 1e200
    return v / np.linalg.norm(v)


G = st.one_of(st.sampled_from(G_EXTREMES), floats(-0.9999, 0.9999))
_LOBE = st.one_of(
    st.just({"type": "isotropic"}),
    st.builds(lambda t, g: {"type": t, "g": g},
              st.sampled_from(["hg", "schlick", "cornette_shanks"]), G),
    st.sampled_from([{"type": "mie_hazy"}, {"type": "mie_murky"}]))
PHASES = st.one_of(_LOBE, st.builds(lambda w, a, b: {"type": "mix", "weight": w, "a": a, "b": b},
                                    floats(0.0, 1.0), _LOBE, _LOBE))
DENSITY = st.one_of(st.sampled_from([0.0, 1e-6, 1e3, 1e30]), floats(0.0, 20.0))


@st.composite
def volumes(draw, n=(4, 12)):
    v = {"source": draw(st.sampled_from(SOURCES)),
         "resolution": draw(st.lists(st.integers(*n), min_size=3, max_size=3)),
         "seed": draw(st.integers(0, 3))}
    if draw(st.integers(0, 3)) == 0:                       # a non-cubic box
        v["size"] = draw(st.lists(floats(0.3, 3.0), min_size=3, max_size=3))
    return v


@st.composite
def cameras(draw, px=(6, 12), inside=True):
    """Outside the box at distance 2.5-6 looking near its centre, or (one in
    eight) inside it with a wide field of view."""
    is_inside = inside and draw(st.integers(0, 7)) == 0
    if is_inside:
        position = np.asarray(draw(st.lists(floats(-0.3, 0.3), min_size=3, max_size=3)))
        target = position + unit(draw(vectors()))
        fov = draw(st.one_of(st.just(179.9), floats(30.0, 170.0)))
    else:
        position = unit(draw(vectors())) * draw(floats(2.5, 6.0))
        target = np.asarray(draw(st.lists(floats(-0.3, 0.3), min_size=3, max_size=3)))
        fov = draw(floats(5.0, 90.0))
    forward = unit(target - position)
    up = [0.0, 1.0, 0.0] if abs(forward[1]) < 0.9 else [1.0, 0.0, 0.0]
    cam = {"position": position.tolist(), "target": target.tolist(), "up": up,
           "width": draw(st.integers(*px)), "height": draw(st.integers(*px))}
    if not is_inside and draw(st.integers(0, 3)) == 0:
        cam.update(type="orthographic", extent=draw(floats(0.5, 4.0)))
    else:
        cam.update(type="perspective", fov=fov)
    return cam


@st.composite
def control_points(draw, width: int, hi: float):
    """2-4 points ``[s, v...]`` of a piecewise-linear map, sorted by ``s``."""
    n = draw(st.integers(2, 4))
    s = sorted(draw(st.lists(floats(0.0, 1.0), min_size=n, max_size=n, unique=True)))
    return [[x] + draw(st.lists(floats(0.0, hi), min_size=width, max_size=width)) for x in s]


@st.composite
def transfers(draw):
    """Optional density, albedo and emission maps of the volume's scalar."""
    t = {}
    for key, width, hi in (("density", 1, 3.0), ("albedo", 3, 1.0), ("emission", 3, 3.0)):
        if draw(st.integers(0, 3)) == 0:
            t[key] = draw(control_points(width, hi))
    return t


@st.composite
def scene_dicts(draw, sun=True, px=(6, 12)):
    """A scene the CPU reference renders; ``sun=False``: irradiance 0."""
    emission = draw(st.one_of(st.none(), grey_or_rgb(floats(0.0, 5.0)),
                              st.just([1e30, 0.0, 1.0])))
    medium = {"density_scale": draw(DENSITY),
              "albedo": draw(grey_or_rgb(st.one_of(st.sampled_from([0.0, 1.0]),
                                                   floats(0.0, 1.0)))),
              "extinction": draw(st.one_of(st.just([1.0, 1.0, 1.0]), rgb(floats(0.05, 3.0)))),
              "phase": draw(PHASES)}
    if emission is not None:
        medium["emission"] = emission
    if draw(st.booleans()):
        medium.update(indirect="transport", transport_colour=draw(rgb(floats(0.0, 1.0))))
    irradiance = draw(grey_or_rgb(st.one_of(st.sampled_from([0.0, 1e30]), floats(0.0, 10.0))))
    light = {"direction": draw(vectors()),
             "irradiance": irradiance if sun else [0.0, 0.0, 0.0],
             "ambient": draw(st.one_of(st.just([0.0, 0.0, 0.0]), grey_or_rgb(floats(0.0, 2.0))))}
    render = {"slices": draw(st.one_of(st.sampled_from([1, 2, 3]), st.integers(4, 24))),
              "light_buffer": draw(st.sampled_from(LIGHT_BUFFERS)),
              "taps": draw(st.integers(1, 8)), "cone_angle": draw(floats(0.0, 89.0)),
              "jitter": draw(st.sampled_from(["fixed", "rotated", "blue_noise"])),
              "blur": draw(st.sampled_from(["propagate", "lookup"])),
              "surface_shading": draw(st.one_of(st.just(0.0), floats(0.0, 1.0))),
              "background": draw(grey_or_rgb(floats(0.0, 1.0)))}
    return {"volume": draw(volumes()), "medium": medium, "light": light,
            "camera": draw(cameras(px)), "render": render, "transfer": draw(transfers())}


@st.composite
def warp_scene_dicts(draw, chromatic=True):
    """A scene in one of few Warp feature sets per method: HG (g != 0),
    albedo > 0, sun and ambient on, grey or (``chromatic``) coloured
    extinction, no emission, no surfaces, 4 rotated taps propagated."""
    g = draw(st.one_of(st.sampled_from([0.9999, -0.9999]), floats(-0.95, 0.95)))
    assume(g != 0.0)
    ext = [1.0, 1.0, 1.0]
    if chromatic and draw(st.booleans()):
        ext = draw(rgb(floats(0.05, 3.0)))
    medium = {"density_scale": draw(DENSITY), "albedo": draw(grey_or_rgb(floats(0.05, 1.0))),
              "extinction": ext, "phase": {"type": "hg", "g": g}}
    light = {"direction": draw(vectors()), "irradiance": draw(grey_or_rgb(floats(0.1, 10.0))),
             "ambient": draw(grey_or_rgb(floats(0.01, 1.0)))}
    render = {"slices": draw(st.integers(1, 24)),
              "light_buffer": draw(st.sampled_from(LIGHT_BUFFERS)),
              "taps": 4, "jitter": "rotated", "blur": "propagate",
              "background": draw(grey_or_rgb(floats(0.0, 1.0)))}
    return {"volume": draw(volumes(n=(4, 10))), "medium": medium, "light": light,
            "camera": draw(cameras((6, 10))), "render": render}


def load(d: dict):
    """The validated scene of ``d``; a refusal (one line naming the key) makes
    the example inapplicable (hypothesis fails the test if most are)."""
    try:
        return scene_from_dict(copy.deepcopy(d), "property.toml")
    except SceneError as exc:
        assert "\n" not in str(exc), str(exc)
        assume(False)


def refused(exc: Exception) -> bool:
    """A render refused up front: a one-line MethodError/SceneError naming a key."""
    if isinstance(exc, (MethodError, SceneError)):
        msg = str(exc)
        assert "\n" not in msg and ":" in msg, msg
        return True
    return False


# --- closed forms of the bound -----------------------------------------------

def p_max(ph: PhaseSpec) -> float:
    """The phase function's maximum over mu, in closed form (float64)."""
    if ph.type == "mix":
        return ph.weight * p_max(ph.a) + (1.0 - ph.weight) * p_max(ph.b)
    g = abs(ph.g)
    if ph.type == "isotropic":
        return INV_4PI
    if ph.type == "hg":                       # at mu = sign(g)
        return (1.0 + g) * INV_4PI / (1.0 - g) ** 2
    if ph.type == "cornette_shanks":          # HG times 1.5 (1 + mu^2)/(2 + g^2), both max there
        return 3.0 / (2.0 + g * g) * (1.0 + g) * INV_4PI / (1.0 - g) ** 2
    if ph.type == "schlick":                  # (1 - k^2) / (4 pi (1 - |k|)^2), k clamped
        k = min(abs(1.55 * ph.g - 0.55 * ph.g ** 3), SCHLICK_K_MAX)
        return (1.0 + k) * INV_4PI / (1.0 - k)
    return {"mie_hazy": 5.0, "mie_murky": 17.0}[ph.type] * INV_4PI   # at mu = 1


#: what one sample can scatter per unit E, by method (see the module notes)
SUN_TERM = {
    "emission_absorption": lambda pm: INV_4PI,
    "single": lambda pm: pm, "shadowed": lambda pm: pm, "shadow_volume": lambda pm: pm,
    "raymarch_single": lambda pm: pm,
    "multiple": lambda pm: pm + INV_4PI,
}


def source_bound(scene, method: str) -> np.ndarray:
    """``S_c`` of the module notes: the most one sample's source can be, RGB."""
    m, light, tf = scene.medium, scene.light, scene.transfer
    a, E = np.asarray(m.albedo), np.asarray(light.irradiance)
    if tf.albedo is not None:                 # a map: at most its largest point
        a = np.asarray(tf.albedo)[:, 1:].max(axis=0)
    emission = np.asarray(m.emission) if m.emission is not None else np.zeros(3)
    if tf.emission is not None:
        emission = np.asarray(tf.emission)[:, 1:].max(axis=0)
    vol = a * (E * SUN_TERM[method](p_max(m.phase)) + np.asarray(light.ambient))
    if scene.render.surface_shading > 0 and METHODS[method].is_slicer and METHODS[method].lit:
        vol = np.maximum(vol, E * (a + SPECULAR) / math.pi + a * np.asarray(light.ambient))
    return vol + emission


def march_samples(scene, medium, step=None, level=0) -> int:
    """Most samples raymarch_single composites along a ray: box diagonal /
    step, with the step of ``level`` (the smallest voxel side / 2^level)."""
    if step is None:
        step = (scene.render.step or min(medium.voxel_size)) / 2 ** level
    diag = float(np.linalg.norm(np.subtract(medium.box_max, medium.box_min)))
    return int(math.ceil(diag / step)) + 1
