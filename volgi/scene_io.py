"""Scene files: TOML in, a validated :class:`volgi.scene.Scene` out.

:func:`load_scene` reads a TOML file; :func:`scene_from_dict` validates the
same structure given as a dict. Every key is checked before anything large is
allocated (the volume itself is read later by :func:`volgi.volumes.load_volume`),
and every problem raises :class:`SceneError` with a one-line message::

    scenes/x.toml: medium.albedo: expected 3 numbers in [0, 1], got [1.2, 0, 0]

naming the file, the dotted key and what was expected. Unknown sections and
keys are errors, with a did-you-mean suggestion (:mod:`difflib`).

Sections (see ``docs/ALGORITHM.md`` section 2 for the conventions)::

    name, description                  optional top-level strings
    [volume]   source, resolution, size, array, seed, downsample
    [transfer] density, albedo, emission | labels
    [medium]   density_scale, albedo, extinction, phase, indirect,
               transport_colour, emission
    [light]    type, direction, irradiance, ambient
    [camera]   type, position, target, up, fov | extent, width, height
    [render]   method, slices, light_buffer, taps, cone_angle, jitter, blur,
               surface_shading, background, sampler, precision, spp,
               max_depth, seed, step

Relative file paths are resolved against the scene file's folder (the current
directory for a dict without a path).
"""
from __future__ import annotations

import difflib
import math
import os
import tomllib
from pathlib import Path
from typing import Any, Optional, Sequence

from .errors import SceneError
from .registry import METHODS, PHASE_TYPES
from .scene import (BLUR_PLACEMENTS, INDIRECT_MODELS, JITTER_PATTERNS, PRECISIONS, SAMPLERS,
                    CameraSpec, LightSpec, MediumSpec, PhaseSpec, RenderSpec, Scene, TransferSpec,
                    VolumeSpec)
from .volumes import BUILTIN_VOLUMES

#: file suffixes a ``[volume] source`` may name (``.npy`` by NumPy, the rest by pyvista)
VOLUME_SUFFIXES = (".npy", ".vti", ".vtk", ".nrrd", ".nhdr", ".mha", ".mhd")
VTK_SUFFIXES = VOLUME_SUFFIXES[1:]

_TOP_KEYS = ("name", "description", "volume", "transfer", "medium", "light", "camera", "render")
_SECTION_KEYS = {
    "volume": ("source", "resolution", "size", "array", "seed", "downsample"),
    "transfer": ("density", "albedo", "emission", "labels"),
    "medium": ("density_scale", "albedo", "extinction", "phase", "indirect",
               "transport_colour", "emission"),
    "light": ("type", "direction", "irradiance", "ambient"),
    "camera": ("type", "position", "target", "up", "fov", "extent", "width", "height"),
    "render": ("method", "slices", "light_buffer", "taps", "cone_angle", "jitter", "blur",
               "surface_shading", "background", "sampler", "precision", "spp", "max_depth",
               "seed", "step"),
}
_PHASE_KEYS = ("type", "g", "weight", "a", "b")
_PHASE_G_TYPES = ("hg", "schlick", "cornette_shanks")
_LABEL_KEYS = ("density", "albedo", "emission")


def _builtin_volume_names() -> tuple[str, ...]:
    return BUILTIN_VOLUMES


def _show(value: Any) -> str:
    """Compact TOML-like rendering of a value for error messages."""
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_show(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {_show(v)}" for k, v in value.items()) + "}"
    return repr(value)


def _did_you_mean(word: str, options: Sequence[str]) -> str:
    close = difflib.get_close_matches(word, list(options), n=1, cutoff=0.6)
    if not close:  # 'multiple_scattering' -> 'multiple'
        close = [o for o in options if len(o) >= 3 and (word.startswith(o) or o.startswith(word))]
    if close:
        return f"; did you mean {close[0]!r}?"
    return f"; expected one of {', '.join(options)}"


class _Checker:
    """Builds one-line errors for a scene file: ``file: key: message``."""

    def __init__(self, path: Optional[Path]):
        self.path = path
        self.where = str(path) if path is not None else "<scene>"
        self.root = path.parent if path is not None else Path.cwd()

    def error(self, key: str, message: str) -> SceneError:
        return SceneError(f"{self.where}: {key}: {message}")

    def fail(self, key: str, expected: str, value: Any) -> SceneError:
        return self.error(key, f"expected {expected}, got {_show(value)}")

    # ---- structure -------------------------------------------------------
    def table(self, value: Any, key: str) -> dict:
        if not isinstance(value, dict):
            raise self.fail(key, "a table", value)
        return value

    def known(self, table: dict, allowed: Sequence[str], prefix: str, what: str = "key") -> None:
        for k in table:
            if k not in allowed:
                raise self.error(f"{prefix}{k}", f"unknown {what}{_did_you_mean(str(k), allowed)}")

    # ---- scalars ---------------------------------------------------------
    def number(self, value: Any, key: str, lo: Optional[float] = None,
               hi: Optional[float] = None, lo_open: bool = False, hi_open: bool = False,
               expected: Optional[str] = None) -> float:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        if ok:
            x = float(value)
            ok = math.isfinite(x)
            if ok and lo is not None:
                ok = x > lo if lo_open else x >= lo
            if ok and hi is not None:
                ok = x < hi if hi_open else x <= hi
        if not ok:
            raise self.fail(key, expected or "a number" + _range(lo, hi, lo_open, hi_open), value)
        return float(value)

    def integer(self, value: Any, key: str, lo: Optional[int] = None) -> int:
        if not isinstance(value, int) or isinstance(value, bool) or (lo is not None and value < lo):
            raise self.fail(key, "an integer" + (f" >= {lo}" if lo is not None else ""), value)
        return int(value)

    def string(self, value: Any, key: str) -> str:
        if not isinstance(value, str):
            raise self.fail(key, "a string", value)
        return value

    def choice(self, value: Any, key: str, options: Sequence[str]) -> str:
        if not isinstance(value, str) or value not in options:
            hint = (_did_you_mean(value, options) if isinstance(value, str)
                    else f"; expected one of {', '.join(options)}")
            raise self.error(key, f"unknown value {_show(value)}{hint}")
        return value

    # ---- vectors ---------------------------------------------------------
    def numbers(self, value: Any, key: str, n: int, lo: Optional[float] = None,
                hi: Optional[float] = None, lo_open: bool = False,
                scalar_ok: bool = False) -> tuple[float, ...]:
        """``n`` finite numbers in a range (a scalar is broadcast when ``scalar_ok``)."""
        expected = f"{n} numbers" + _range(lo, hi, lo_open, False)
        if scalar_ok and not isinstance(value, (list, tuple)):
            expected += " (or one number)"
        if scalar_ok and isinstance(value, (int, float)) and not isinstance(value, bool):
            value_list = [value] * n
        elif isinstance(value, (list, tuple)) and len(value) == n:
            value_list = list(value)
        else:
            raise self.fail(key, expected, value)
        try:
            return tuple(self.number(v, key, lo, hi, lo_open) for v in value_list)
        except SceneError:
            raise self.fail(key, expected, value) from None

    def rgb(self, value: Any, key: str, lo: float = 0.0, hi: Optional[float] = None,
            lo_open: bool = False) -> tuple[float, float, float]:
        return self.numbers(value, key, 3, lo, hi, lo_open, scalar_ok=True)  # type: ignore

    def vec3(self, value: Any, key: str, nonzero: bool = False) -> tuple[float, float, float]:
        v = self.numbers(value, key, 3)
        if nonzero and math.hypot(*v) <= 1e-12:
            raise self.fail(key, "a non-zero vector", value)
        return v  # type: ignore


def _range(lo, hi, lo_open, hi_open) -> str:
    if lo is None and hi is None:
        return ""
    if hi is None:
        return f" > {_num(lo)}" if lo_open else f" >= {_num(lo)}"
    if lo is None:
        return f" < {_num(hi)}" if hi_open else f" <= {_num(hi)}"
    return f" in {'(' if lo_open else '['}{_num(lo)}, {_num(hi)}{')' if hi_open else ']'}"


def _num(x: float) -> str:
    return str(int(x)) if float(x).is_integer() else str(x)


def _normalise(v: Sequence[float]) -> tuple[float, float, float]:
    n = math.sqrt(sum(c * c for c in v))
    return tuple(c / n for c in v)  # type: ignore


# ---------------------------------------------------------------------------
# sections


def _parse_volume(ck: _Checker, d: Any) -> VolumeSpec:
    key = "volume"
    t = ck.table(d, key)
    ck.known(t, _SECTION_KEYS["volume"], "volume.")
    if "source" not in t:
        raise ck.error("volume.source", "missing; expected a built-in volume name or a file path")
    source = ck.string(t["source"], "volume.source")
    builtins = _builtin_volume_names()
    path: Optional[Path] = None
    procedural = source in builtins and source != "frog"
    if source not in builtins:
        suffix = Path(source).suffix.lower()
        if suffix not in VOLUME_SUFFIXES:
            hint = difflib.get_close_matches(source, list(builtins), n=1, cutoff=0.6)
            raise ck.error("volume.source", (
                f"expected a built-in volume ({', '.join(builtins)}) or a file ending in "
                f"{'/'.join(VOLUME_SUFFIXES)}, got {_show(source)}"
                + (f"; did you mean {hint[0]!r}?" if hint else "")))
        path = Path(source).expanduser()
        if not path.is_absolute():
            path = ck.root / path
        path = path.resolve()
        if not path.is_file():
            raise ck.error("volume.source", f"volume file {str(path)!r} does not exist")
        if not os.access(path, os.R_OK):
            raise ck.error("volume.source", f"volume file {str(path)!r} is not readable")

    resolution = VolumeSpec.__dataclass_fields__["resolution"].default
    if "resolution" in t:
        if not procedural:
            raise ck.error("volume.resolution",
                           "only for procedural sources (a file or frog keeps its own; "
                           "use volume.downsample)")
        r = t["resolution"]
        if isinstance(r, int) and not isinstance(r, bool) and r >= 1:
            resolution = (r, r, r)
        elif (isinstance(r, list) and len(r) == 3
              and all(isinstance(c, int) and not isinstance(c, bool) and c >= 1 for c in r)):
            resolution = tuple(r)
        else:
            raise ck.fail("volume.resolution", "an integer >= 1 or 3 integers [x, y, z] >= 1", r)
    size = None
    if "size" in t:
        size = ck.numbers(t["size"], "volume.size", 3, lo=0.0, lo_open=True)
    array = None
    if "array" in t:
        if path is None or path.suffix.lower() not in VTK_SUFFIXES:
            raise ck.error("volume.array", "only for VTK-readable files (" +
                           "/".join(VTK_SUFFIXES) + ")")
        array = ck.string(t["array"], "volume.array")
    seed = ck.integer(t.get("seed", 0), "volume.seed", lo=0)
    downsample = 1
    if "downsample" in t:
        if procedural:
            raise ck.error("volume.downsample", "only for file and frog volumes "
                           "(procedural sources take volume.resolution)")
        downsample = ck.integer(t["downsample"], "volume.downsample", lo=1)
    return VolumeSpec(source=source, path=path, resolution=resolution, size=size,
                      array=array, seed=seed, downsample=downsample)


def _control_points(ck: _Checker, value: Any, key: str, width: int, lo: float,
                    hi: Optional[float], what: str) -> tuple[tuple[float, ...], ...]:
    """A list of ``[s, v...]`` control points, sorted by ``s``."""
    expected = f"a list of [s, {what}] control points"
    if not isinstance(value, list) or not value:
        raise ck.fail(key, expected, value)
    points = []
    for i, p in enumerate(value):
        pk = f"{key}[{i}]"
        if not isinstance(p, list) or len(p) != width + 1:
            raise ck.fail(pk, f"[s, {what}]", p)
        s = ck.number(p[0], pk, expected=f"[s, {what}] with a finite s")
        vals = []
        for v in p[1:]:
            if (not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v)
                    or v < lo or (hi is not None and v > hi)):
                raise ck.fail(pk, f"[s, {what}] with values" + _range(lo, hi, False, False), p)
            vals.append(float(v))
        points.append((s, *vals))
    for i in range(1, len(points)):
        if points[i][0] < points[i - 1][0]:
            raise ck.fail(key, "control points sorted by s", value)
    return tuple(points)


def _parse_transfer(ck: _Checker, d: Any, medium: MediumSpec) -> TransferSpec:
    t = ck.table(d, "transfer")
    ck.known(t, _SECTION_KEYS["transfer"], "transfer.")
    if "labels" in t:
        others = [k for k in ("density", "albedo", "emission") if k in t]
        if others:
            raise ck.error(f"transfer.{others[0]}",
                           "a label table excludes piecewise-linear maps (use transfer.labels.N."
                           f"{others[0]})")
        labels_t = ck.table(t["labels"], "transfer.labels")
        if not labels_t:
            raise ck.fail("transfer.labels", "a table of label = {density, albedo, emission}",
                          labels_t)
        labels: dict[int, tuple] = {}
        default_emission = medium.emission or (0.0, 0.0, 0.0)
        for name, entry in labels_t.items():
            lk = f"transfer.labels.{name}"
            try:
                label = int(name)
            except ValueError:
                label = -1
            if label < 0:
                raise ck.fail(lk, "an integer label >= 0 as the key", name)
            if label in labels:
                raise ck.error(lk, f"label {label} given twice")
            e = ck.table(entry, lk)
            ck.known(e, _LABEL_KEYS, lk + ".")
            density = ck.number(e.get("density", 1.0), lk + ".density", lo=0.0)
            albedo = ck.rgb(e["albedo"], lk + ".albedo", 0.0, 1.0) if "albedo" in e \
                else medium.albedo
            emission = ck.rgb(e["emission"], lk + ".emission") if "emission" in e \
                else default_emission
            labels[label] = (density, albedo, emission)
        return TransferSpec(labels=dict(sorted(labels.items())))
    density = albedo = emission = None
    if "density" in t:
        density = _control_points(ck, t["density"], "transfer.density", 1, 0.0, None, "d")
    if "albedo" in t:
        albedo = _control_points(ck, t["albedo"], "transfer.albedo", 3, 0.0, 1.0, "r, g, b")
    if "emission" in t:
        emission = _control_points(ck, t["emission"], "transfer.emission", 3, 0.0, None,
                                   "r, g, b")
    return TransferSpec(density=density, albedo=albedo, emission=emission)  # type: ignore


def _parse_phase(ck: _Checker, value: Any, key: str) -> PhaseSpec:
    if isinstance(value, str):
        value = {"type": value}
    t = ck.table(value, key)
    ck.known(t, _PHASE_KEYS, key + ".")
    if "type" not in t:
        raise ck.error(key + ".type", f"missing; expected one of {', '.join(PHASE_TYPES)}")
    ptype = ck.choice(t["type"], key + ".type", PHASE_TYPES)
    if ptype == "mix":
        for k in ("g",):
            if k in t:
                raise ck.error(f"{key}.{k}", "not used by type 'mix' (give it to a and b)")
        for k in ("a", "b"):
            if k not in t:
                raise ck.error(f"{key}.{k}", "missing; type 'mix' needs phase tables a and b")
        weight = ck.number(t.get("weight", 0.5), key + ".weight", 0.0, 1.0)
        a = _parse_phase(ck, t["a"], key + ".a")
        b = _parse_phase(ck, t["b"], key + ".b")
        return PhaseSpec(type="mix", weight=weight, a=a, b=b)
    for k in ("weight", "a", "b"):
        if k in t:
            raise ck.error(f"{key}.{k}", f"only used by type 'mix', not {ptype!r}")
    g = 0.0
    if "g" in t:
        if ptype not in _PHASE_G_TYPES:
            raise ck.error(key + ".g", f"not used by type {ptype!r} (only by "
                           f"{', '.join(_PHASE_G_TYPES)})")
        g = ck.number(t["g"], key + ".g", -1.0, 1.0, lo_open=True, hi_open=True)
    return PhaseSpec(type=ptype, g=g)


def _parse_medium(ck: _Checker, d: Any) -> MediumSpec:
    t = ck.table(d, "medium")
    ck.known(t, _SECTION_KEYS["medium"], "medium.")
    dflt = MediumSpec()
    density_scale = ck.number(t.get("density_scale", dflt.density_scale),
                              "medium.density_scale", lo=0.0)
    albedo = ck.rgb(t["albedo"], "medium.albedo", 0.0, 1.0) if "albedo" in t else dflt.albedo
    extinction = (ck.rgb(t["extinction"], "medium.extinction", 0.0, lo_open=True)
                  if "extinction" in t else dflt.extinction)
    phase = _parse_phase(ck, t["phase"], "medium.phase") if "phase" in t else dflt.phase
    indirect = ck.choice(t.get("indirect", dflt.indirect), "medium.indirect", INDIRECT_MODELS)
    transport = None
    if "transport_colour" in t:
        transport = ck.rgb(t["transport_colour"], "medium.transport_colour", 0.0, 1.0)
    elif indirect == "transport":
        raise ck.error("medium.transport_colour",
                       "missing; required when medium.indirect = 'transport' "
                       "(expected 3 numbers in [0, 1])")
    emission = ck.rgb(t["emission"], "medium.emission") if "emission" in t else None
    return MediumSpec(density_scale=density_scale, albedo=albedo, extinction=extinction,
                      phase=phase, indirect=indirect, transport_colour=transport,
                      emission=emission)


def _parse_light(ck: _Checker, d: Any) -> LightSpec:
    t = ck.table(d, "light")
    ck.known(t, _SECTION_KEYS["light"], "light.")
    dflt = LightSpec()
    ltype = ck.choice(t.get("type", dflt.type), "light.type", ("directional",))
    direction = dflt.direction
    if "direction" in t:
        direction = _normalise(ck.vec3(t["direction"], "light.direction", nonzero=True))
    irradiance = (ck.rgb(t["irradiance"], "light.irradiance") if "irradiance" in t
                  else dflt.irradiance)
    ambient = ck.rgb(t["ambient"], "light.ambient") if "ambient" in t else dflt.ambient
    return LightSpec(type=ltype, direction=direction, irradiance=irradiance, ambient=ambient)


def _parse_camera(ck: _Checker, d: Any) -> CameraSpec:
    t = ck.table(d, "camera")
    ck.known(t, _SECTION_KEYS["camera"], "camera.")
    dflt = CameraSpec()
    ctype = ck.choice(t.get("type", dflt.type), "camera.type", ("perspective", "orthographic"))
    position = ck.vec3(t["position"], "camera.position") if "position" in t else dflt.position
    target = ck.vec3(t["target"], "camera.target") if "target" in t else dflt.target
    up = ck.vec3(t["up"], "camera.up", nonzero=True) if "up" in t else dflt.up
    view = tuple(b - a for a, b in zip(position, target))
    view_len = math.sqrt(sum(c * c for c in view))
    if view_len <= 1e-12:
        raise ck.error("camera.target", f"expected a point different from camera.position, "
                       f"got {_show(t.get('target', list(target)))} for both")
    up_len = math.sqrt(sum(c * c for c in up))
    cross = (view[1] * up[2] - view[2] * up[1], view[2] * up[0] - view[0] * up[2],
             view[0] * up[1] - view[1] * up[0])
    if math.sqrt(sum(c * c for c in cross)) <= 1e-6 * view_len * up_len:
        raise ck.error("camera.up", f"expected a vector not parallel to the view direction "
                       f"(target - position), got {_show(t.get('up', list(up)))}")
    fov, extent = dflt.fov, dflt.extent
    if ctype == "perspective":
        if "extent" in t:
            raise ck.error("camera.extent", "only for an orthographic camera (use camera.fov)")
        if "fov" in t:
            fov = ck.number(t["fov"], "camera.fov", 0.0, 180.0, lo_open=True, hi_open=True,
                            expected="vertical degrees in (0, 180)")
    else:
        if "fov" in t:
            raise ck.error("camera.fov", "only for a perspective camera (use camera.extent)")
        if "extent" in t:
            extent = ck.number(t["extent"], "camera.extent", 0.0, lo_open=True)
    width = ck.integer(t.get("width", dflt.width), "camera.width", lo=1)
    height = ck.integer(t.get("height", dflt.height), "camera.height", lo=1)
    return CameraSpec(type=ctype, position=position, target=target, up=up, fov=fov,
                      extent=extent, width=width, height=height)


def _parse_render(ck: _Checker, d: Any) -> RenderSpec:
    t = ck.table(d, "render")
    ck.known(t, _SECTION_KEYS["render"], "render.")
    r = RenderSpec()
    get = lambda k: t.get(k, getattr(r, k))  # noqa: E731
    return RenderSpec(
        method=ck.choice(get("method"), "render.method", METHODS),
        slices=ck.integer(get("slices"), "render.slices", lo=1),
        light_buffer=ck.integer(get("light_buffer"), "render.light_buffer", lo=1),
        taps=ck.integer(get("taps"), "render.taps", lo=1),
        cone_angle=ck.number(get("cone_angle"), "render.cone_angle", 0.0, 90.0, hi_open=True,
                             expected="degrees in [0, 90)"),
        jitter=ck.choice(get("jitter"), "render.jitter", JITTER_PATTERNS),
        blur=ck.choice(get("blur"), "render.blur", BLUR_PLACEMENTS),
        surface_shading=ck.number(get("surface_shading"), "render.surface_shading", 0.0, 1.0),
        background=ck.rgb(get("background"), "render.background"),
        sampler=ck.choice(get("sampler"), "render.sampler", SAMPLERS),
        precision=ck.choice(get("precision"), "render.precision", PRECISIONS),
        spp=ck.integer(get("spp"), "render.spp", lo=1),
        max_depth=ck.integer(get("max_depth"), "render.max_depth", lo=1),
        seed=ck.integer(get("seed"), "render.seed", lo=0),
        step=ck.number(get("step"), "render.step", lo=0.0),
    )


# ---------------------------------------------------------------------------
# public API


def scene_from_dict(d: dict, path: Optional[os.PathLike | str] = None) -> Scene:
    """Validate a scene given as a (TOML-shaped) dict.

    Parameters
    ----------
    d : dict
        Top-level keys ``name``, ``description`` and the sections ``volume``
        (required), ``transfer``, ``medium``, ``light``, ``camera``, ``render``.
    path : path-like, optional
        The file ``d`` came from: named in errors, and relative volume paths
        are resolved against its folder (the current directory when None).

    Returns
    -------
    Scene
        Normalised: directions unit length, colours RGB triples, paths absolute.

    Raises
    ------
    SceneError
        One line: ``file: key: what was expected``.
    """
    p = Path(path).resolve() if path is not None else None
    ck = _Checker(Path(path) if path is not None else None)
    if p is not None:
        ck.root = p.parent
    if not isinstance(d, dict):
        raise ck.error("<top>", f"expected a table of sections, got {_show(d)}")
    ck.known(d, _TOP_KEYS, "", what="section")
    if "volume" not in d:
        raise ck.error("volume", "missing section; expected [volume] with a source")
    name = ck.string(d["name"], "name") if "name" in d else (p.stem if p else "scene")
    description = ck.string(d.get("description", ""), "description")
    volume = _parse_volume(ck, d["volume"])
    medium = _parse_medium(ck, d.get("medium", {}))
    transfer = _parse_transfer(ck, d.get("transfer", {}), medium)
    light = _parse_light(ck, d.get("light", {}))
    camera = _parse_camera(ck, d.get("camera", {}))
    render = _parse_render(ck, d.get("render", {}))
    return Scene(name=name, volume=volume, medium=medium, light=light, camera=camera,
                 render=render, transfer=transfer, path=p, description=description)


def load_scene(path: os.PathLike | str) -> Scene:
    """Read and validate a TOML scene file.

    Parameters
    ----------
    path : path-like
        A ``.toml`` file. (Built-in names are resolved by
        :func:`volgi.scenes.scene_path`.)

    Returns
    -------
    Scene

    Raises
    ------
    SceneError
        The file is missing, is not valid TOML, or fails validation (one line).
    """
    path = Path(path)
    try:
        with open(path, "rb") as f:
            d = tomllib.load(f)
    except FileNotFoundError:
        raise SceneError(f"{path}: scene file does not exist") from None
    except OSError as exc:
        raise SceneError(f"{path}: cannot read scene file ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{path}: invalid TOML: {str(exc).splitlines()[0]}") from None
    return scene_from_dict(d, path)
