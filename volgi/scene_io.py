"""Scene files: TOML in, a validated :class:`volgi.scene.Scene` out.

:func:`load_scene` reads a TOML file; :func:`scene_from_dict` validates the
same structure given as a dict. Every key is checked before anything large is
allocated (the volume itself is read later by :func:`volgi.volumes.load_volume`),
and every problem raises :class:`SceneError` with a one-line message::

    scenes/x.toml: medium.albedo: expected 3 numbers in [0, 1], got [1.2, 0, 0]

naming the file, the dotted key and what was expected. Unknown sections and
keys are errors, with a did-you-mean suggestion (:mod:`difflib`).

Which keys exist, and each one's type, range, limit and default, is the table
of :mod:`volgi.scene_schema` (the reference page ``docs/SCENE_FORMAT.md`` is
generated from it); this module walks the sections with it and adds the rules
that tie keys together. Once every key is valid, the scene as a whole is
checked against :mod:`volgi.limits` (samples per ray, memory).

Relative file paths are resolved against the scene file's folder (the current
directory for a dict without a path).
"""
from __future__ import annotations

import difflib
import errno
import math
import os
import tomllib
from pathlib import Path
from dataclasses import replace
from typing import Any, Mapping, Optional

from .errors import SceneError
from .limits import MAX_SAMPLES_PER_RAY, box_diagonal, check_memory
from .scene import (CameraSpec, LightSpec, MediumSpec, PhaseSpec, RenderSpec, Scene,
                    TransferSpec, VolumeSpec, unit_vector)
from .scene_checks import Checker, show
from .scene_schema import (KEYS, PHASE_G_TYPES, SECTION_TYPES, SIMPLE_KINDS, default_of,
                           keys_in, range_words)
from .transfer_functions import TRANSFER_PRESETS
from .volumes import BUILTIN_VOLUMES, NAMED_ARRAY_SUFFIXES, VOLUME_SUFFIXES, VTK_SUFFIXES

__all__ = ["SceneError", "load_scene", "scene_from_dict", "check_limits",
           "VOLUME_SUFFIXES", "VTK_SUFFIXES", "NAMED_ARRAY_SUFFIXES"]

_LABEL = "transfer.labels.<label>"


def _section(ck: Checker, value: Any, name: str) -> dict:
    """The table of section ``name``, with every key known to the schema."""
    t = ck.table(value, name)
    ck.known(t, keys_in(name), name + ".")
    return t


# ---------------------------------------------------------------------------
# [volume]


def _volume_path(ck: Checker, source: str) -> Path:
    """The volume file, resolved against the scene's folder and checked to be
    a readable regular file (missing, a directory, a symlink loop: one line)."""
    key = "volume.source"
    if "\x00" in source:
        raise ck.fail(key, "a file path without NUL characters", source)
    try:
        path = Path(source).expanduser()
        path = (path if path.is_absolute() else ck.root / path).resolve()
        is_dir, is_file, exists = path.is_dir(), path.is_file(), path.exists()
    except RuntimeError as exc:  # a symlink loop (Python 3.11), or ~user unknown
        raise ck.error(key, f"volume file {source!r} cannot be resolved ({exc})") from None
    except OSError as exc:
        why = "a symlink loop" if exc.errno == errno.ELOOP else exc.strerror
        raise ck.error(key, f"volume file {source!r} cannot be resolved ({why})") from None
    if is_dir:
        raise ck.error(key, f"volume file {str(path)!r} is a directory, not a file")
    if not exists:
        raise ck.error(key, f"volume file {str(path)!r} does not exist")
    if not is_file:
        raise ck.error(key, f"volume file {str(path)!r} is not a regular file")
    if not os.access(path, os.R_OK):
        raise ck.error(key, f"volume file {str(path)!r} is not readable")
    return path


def _resolution(ck: Checker, r: Any) -> tuple[int, int, int]:
    def whole(c):
        return isinstance(c, int) and not isinstance(c, bool) and c >= 1
    if whole(r):
        return (r, r, r)
    if isinstance(r, list) and len(r) == 3 and all(whole(c) for c in r):
        return tuple(r)  # type: ignore[return-value]
    raise ck.fail("volume.resolution", "an integer >= 1 or 3 integers [x, y, z] >= 1", r)


def _parse_volume(ck: Checker, d: Any) -> VolumeSpec:
    t = _section(ck, d, "volume")
    if "source" not in t:
        raise ck.error("volume.source", "missing; expected a built-in volume name or a file path")
    source = ck.string(t["source"], "volume.source")
    path: Optional[Path] = None
    procedural = source in BUILTIN_VOLUMES and source != "frog"
    if source not in BUILTIN_VOLUMES:
        suffix = Path(source).suffix.lower()
        if suffix not in VOLUME_SUFFIXES:
            # a name is compared with the built-in names; a file name is not
            # (`sphere.xyz` is no misspelt `sphere`)
            hint = [] if suffix else difflib.get_close_matches(source, list(BUILTIN_VOLUMES),
                                                                n=1, cutoff=0.6)
            raise ck.error("volume.source", (
                f"expected a built-in volume ({', '.join(BUILTIN_VOLUMES)}) or a file ending "
                f"in {'/'.join(VOLUME_SUFFIXES)}, got {show(source)}"
                + (f"; did you mean {hint[0]!r}?" if hint else "")))
        path = _volume_path(ck, source)
    resolution = default_of("volume.resolution")
    if "resolution" in t:
        if not procedural:
            raise ck.error("volume.resolution",
                           "only for procedural sources (a file or frog keeps its own; "
                           "use volume.downsample)")
        resolution = _resolution(ck, t["resolution"])
    if "array" in t and (path is None or path.suffix.lower() not in NAMED_ARRAY_SUFFIXES):
        raise ck.error("volume.array", "only for VTK-readable and VDB files (" +
                       "/".join(NAMED_ARRAY_SUFFIXES) + ")")
    if "downsample" in t and procedural:
        raise ck.error("volume.downsample", "only for file and frog volumes "
                       "(procedural sources take volume.resolution)")
    return VolumeSpec(source=source, path=path, resolution=resolution,
                      size=ck.get(t, "volume.size"), array=ck.get(t, "volume.array"),
                      seed=ck.get(t, "volume.seed"), downsample=ck.get(t, "volume.downsample"))


# ---------------------------------------------------------------------------
# [transfer]


def _control_points(ck: Checker, value: Any, key: str) -> tuple[tuple[float, ...], ...]:
    """A list of ``[s, v...]`` control points, sorted by ``s``, each ``v`` in the
    schema's range and limit."""
    k = KEYS[key]
    what = "d" if k.width == 1 else "r, g, b"
    expected = f"a list of [s, {what}] control points"
    if not isinstance(value, list) or not value:
        raise ck.fail(key, expected, value)
    points = []
    for i, p in enumerate(value):
        pk = f"{key}[{i}]"
        if not isinstance(p, list) or len(p) != k.width + 1:
            raise ck.fail(pk, f"[s, {what}]", p)
        s = ck.number(p[0], pk, noun=f"[s, {what}] with a finite s")
        try:
            vals = [ck.number(v, pk, k.lo, k.hi, limit=k.limit) for v in p[1:]]
        except SceneError:
            raise ck.fail(pk, f"[s, {what}] with values"
                          + range_words(k.lo, k.hi, False, False, k.limit), p) from None
        points.append((s, *vals))
    for i in range(1, len(points)):
        if points[i][0] < points[i - 1][0]:
            raise ck.fail(key, "control points sorted by s", value)
    return tuple(points)


def _parse_labels(ck: Checker, value: Any, medium: MediumSpec) -> dict[int, tuple]:
    labels_t = ck.table(value, "transfer.labels")
    if not labels_t:
        raise ck.fail("transfer.labels", "a table of label = {density, albedo, emission}",
                      labels_t)
    labels: dict[int, tuple] = {}
    defaults = {"density": default_of(f"{_LABEL}.density"), "albedo": medium.albedo,
                "emission": medium.emission or (0.0, 0.0, 0.0)}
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
        ck.known(e, keys_in(_LABEL), lk + ".")
        labels[label] = tuple(
            ck.check(KEYS[f"{_LABEL}.{k}"], e[k], f"{lk}.{k}") if k in e else defaults[k]
            for k in keys_in(_LABEL))
    return dict(sorted(labels.items()))


def _preset(ck: Checker, d: Any):
    """The :class:`volgi.transfer_functions.TransferPreset` ``[transfer] preset``
    names, or None."""
    if not isinstance(d, dict) or "preset" not in d:
        return None
    return TRANSFER_PRESETS[ck.check(KEYS["transfer.preset"], d["preset"])]


def _parse_transfer(ck: Checker, d: Any, medium: MediumSpec) -> TransferSpec:
    t = _section(ck, d, "transfer")
    maps = [k for k in ("density", "albedo", "emission") if k in t]
    if "labels" in t:
        if maps or "preset" in t:
            first = maps[0] if maps else "preset"
            raise ck.error(f"transfer.{first}",
                           "a label table excludes piecewise-linear maps and presets (use "
                           f"transfer.labels.N.{maps[0] if maps else 'density'})")
        return TransferSpec(labels=_parse_labels(ck, t["labels"], medium))
    given = {k: _control_points(ck, t[k], f"transfer.{k}") for k in maps}
    preset = _preset(ck, t)
    if preset is not None:   # the preset's maps, where the section gives none of its own
        given = {"density": preset.density, "albedo": preset.albedo, **given,
                 "preset": preset.name}
    return TransferSpec(**given)


# ---------------------------------------------------------------------------
# [medium], [light], [camera], [render]


def _parse_phase(ck: Checker, value: Any, key: str) -> PhaseSpec:
    if isinstance(value, str):
        value = {"type": value}
    t = ck.table(value, key)
    ck.known(t, keys_in("medium.phase"), key + ".")
    k_type = KEYS["medium.phase.type"]
    if "type" not in t:
        raise ck.error(key + ".type", f"missing; expected one of {', '.join(k_type.choices)}")
    ptype = ck.check(k_type, t["type"], key + ".type")

    def number(name: str) -> float:
        k = KEYS[f"medium.phase.{name}"]
        return ck.check(k, t[name], f"{key}.{name}") if name in t else default_of(k.key)

    if ptype == "mix":
        if "g" in t:
            raise ck.error(f"{key}.g", "not used by type 'mix' (give it to a and b)")
        for k in ("a", "b"):
            if k not in t:
                raise ck.error(f"{key}.{k}", "missing; type 'mix' needs phase tables a and b")
        weight = number("weight")
        a = _parse_phase(ck, t["a"], key + ".a")
        b = _parse_phase(ck, t["b"], key + ".b")
        return PhaseSpec(type="mix", weight=weight, a=a, b=b)
    for k in ("weight", "a", "b"):
        if k in t:
            raise ck.error(f"{key}.{k}", f"only used by type 'mix', not {ptype!r}")
    if "g" in t and ptype not in PHASE_G_TYPES:
        raise ck.error(key + ".g", f"not used by type {ptype!r} (only by "
                       f"{', '.join(PHASE_G_TYPES)})")
    return PhaseSpec(type=ptype, g=number("g"))


def _parse_medium(ck: Checker, d: Any) -> MediumSpec:
    t = _section(ck, d, "medium")
    phase = _parse_phase(ck, t["phase"], "medium.phase") if "phase" in t \
        else default_of("medium.phase")
    indirect = ck.get(t, "medium.indirect")
    if indirect == "transport" and "transport_colour" not in t:
        raise ck.error("medium.transport_colour",
                       "missing; required when medium.indirect = 'transport' "
                       "(expected 3 numbers in [0, 1])")
    return MediumSpec(density_scale=ck.get(t, "medium.density_scale"),
                      albedo=ck.get(t, "medium.albedo"), extinction=ck.get(t, "medium.extinction"),
                      phase=phase, indirect=indirect,
                      transport_colour=ck.get(t, "medium.transport_colour"),
                      emission=ck.get(t, "medium.emission"))


def _parse_light(ck: Checker, d: Any) -> LightSpec:
    t = _section(ck, d, "light")
    return LightSpec(type=ck.get(t, "light.type"),
                     direction=unit_vector(ck.get(t, "light.direction")),
                     irradiance=ck.get(t, "light.irradiance"), ambient=ck.get(t, "light.ambient"))


def _parse_camera(ck: Checker, d: Any) -> CameraSpec:
    t = _section(ck, d, "camera")
    ctype = ck.get(t, "camera.type")
    position, target, up = (ck.get(t, f"camera.{k}") for k in ("position", "target", "up"))
    view = tuple(b - a for a, b in zip(position, target))
    if math.sqrt(sum(c * c for c in view)) <= 1e-12:
        raise ck.error("camera.target", f"expected a point different from camera.position, "
                       f"got {show(t.get('target', list(target)))} for both")
    u, w = unit_vector(view), unit_vector(up)   # scaled first: no overflow at 1e200
    cross = (u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0])
    if math.sqrt(sum(c * c for c in cross)) <= 1e-6:
        raise ck.error("camera.up", f"expected a vector not parallel to the view direction "
                       f"(target - position), got {show(t.get('up', list(up)))}")
    # fov belongs to a perspective camera, extent to an orthographic one
    mine, other = ("fov", "extent") if ctype == "perspective" else ("extent", "fov")
    if other in t:
        needs = "an orthographic" if other == "extent" else "a perspective"
        raise ck.error(f"camera.{other}", f"only for {needs} camera (use camera.{mine})")
    return CameraSpec(type=ctype, position=position, target=target, up=up,
                      fov=ck.get(t, "camera.fov"), extent=ck.get(t, "camera.extent"),
                      width=ck.get(t, "camera.width"), height=ck.get(t, "camera.height"))


def _parse_render(ck: Checker, d: Any) -> RenderSpec:
    t = _section(ck, d, "render")
    return RenderSpec(**{name: ck.get(t, f"render.{name}") for name in keys_in("render")})


# ---------------------------------------------------------------------------
# the scene as a whole


def _check_whole(ck: Checker, scene: Scene, names: Mapping[str, str]) -> None:
    """Limits that depend on several keys: samples per ray, then memory."""
    step = scene.render.step
    if step > 0:
        diag = box_diagonal(scene.volume)
        samples = diag / step
        if samples > MAX_SAMPLES_PER_RAY:
            raise ck.error(names.get("render.step", "render.step"), (
                f"expected a step >= {diag / MAX_SAMPLES_PER_RAY:.3g} (at most "
                f"{MAX_SAMPLES_PER_RAY} samples along the box diagonal {diag:.3g}) or 0 "
                f"(the voxel size), got {step:g} ({samples:.2g} samples)"))
    check_memory(scene, where=ck.where, names=names)


def check_limits(scene: Scene, names: Optional[Mapping[str, str]] = None,
                 where: Optional[str] = None) -> None:
    """Check a scene built or changed in code (``with_render``, the CLI's
    flags) against the schema's ranges and limits, the samples per ray and the
    memory estimate, as loading does.

    Parameters
    ----------
    scene : Scene
    names : mapping, optional
        How to call a key in messages, e.g. ``{"render.slices": "--slices"}``.
    where : str, optional
        What messages start with (default: the scene file, or ``<scene>``).

    Raises
    ------
    SceneError
        One line: ``file: key: what was expected``.
    """
    names = names or {}
    ck = Checker(scene.path)
    if where is not None:
        ck.where = where
    for k in KEYS.values():
        if k.kind not in SIMPLE_KINDS or k.section not in SECTION_TYPES or "." in k.section:
            continue  # phase and label keys are checked as their tables are parsed
        value = getattr(getattr(scene, k.section) if k.section else scene, k.name)
        if value is not None:
            ck.check(k, value, names.get(k.key, k.key))
    _check_whole(ck, scene, names)


def scene_from_dict(d: dict, path: Optional[os.PathLike | str] = None) -> Scene:
    """Validate a scene given as a (TOML-shaped) dict.

    Parameters
    ----------
    d : dict
        Top-level keys ``name``, ``description`` and the sections ``volume``
        (required), ``transfer``, ``medium``, ``light``, ``camera``, ``render``
        (every key: ``docs/SCENE_FORMAT.md``).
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
    ck = Checker(Path(path) if path is not None else None, p.parent if p is not None else None)
    if not isinstance(d, dict):
        raise ck.error("<top>", f"expected a table of sections, got {show(d)}")
    ck.known(d, keys_in(""), "", what="section")
    if "volume" not in d:
        raise ck.error("volume", "missing section; expected [volume] with a source")
    name = ck.get(d, "name") if "name" in d else (p.stem if p else "scene")
    volume = _parse_volume(ck, d["volume"])
    medium = _parse_medium(ck, d.get("medium", {}))
    preset = _preset(ck, d.get("transfer", {}))
    if preset is not None and "density_scale" not in (d.get("medium") or {}):
        medium = replace(medium, density_scale=preset.density_scale)
    scene = Scene(name=name, volume=volume, medium=medium,
                  light=_parse_light(ck, d.get("light", {})),
                  camera=_parse_camera(ck, d.get("camera", {})),
                  render=_parse_render(ck, d.get("render", {})),
                  transfer=_parse_transfer(ck, d.get("transfer", {}), medium),
                  path=p, description=ck.get(d, "description"))
    _check_whole(ck, scene, {})
    return scene


def _decode(path: Path, data: bytes) -> str:
    """The file's text; invalid UTF-8 is refused naming the line and column."""
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        head = data[:exc.start]
        line = head.count(b"\n") + 1
        column = exc.start - (head.rfind(b"\n") + 1) + 1
        raise SceneError(f"{path}: invalid UTF-8 at line {line}, column {column} (byte "
                         f"0x{data[exc.start]:02x}); scene files are UTF-8 text") from None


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
        The file is missing, is not UTF-8 TOML, or fails validation (one line).
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise SceneError(f"{path}: scene file does not exist") from None
    except OSError as exc:
        raise SceneError(f"{path}: cannot read scene file ({exc.strerror})") from None
    try:
        d = tomllib.loads(_decode(path, data))
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{path}: invalid TOML: {str(exc).splitlines()[0]}") from None
    return scene_from_dict(d, path)
