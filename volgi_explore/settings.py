"""One page's controls: checked, and turned into a scene.

The page sends its controls as JSON; :func:`parse_settings` checks every field
(a bad one is a one-line error naming it) and :func:`build_scene` applies them
to the scene file's own settings, the way ``volgi render``'s flags do: then
:func:`volgi.scene_io.check_limits` holds them to the scene schema's ranges and
the memory estimate. The knobs a method takes are its registry entry's
``sweep`` keys (:data:`volgi.registry.METHODS`), so no code here names a method.

Angles are degrees. The light is placed by where it comes from: azimuth about
the y axis from +z towards +x, elevation above the xz plane; the scene's
``light.direction`` is the opposite (the direction of travel). The camera
orbits its target at its own distance, with the same two angles and y up.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Optional

from volgi.registry import BACKENDS, METHODS
from volgi.scene import Scene
from volgi.scene_io import check_limits, load_scene
from volgi.scenes import builtin_scenes

#: The ``[render]`` keys the page has a control for, where the method sweeps them.
KNOBS = ("slices", "light_buffer", "taps", "spp")
#: Image sides the page offers (square images).
SIZES = (16, 32, 48, 64, 96, 128, 192, 256, 384, 512)
#: Most elevation of an orbiting camera (at 90 degrees y up is undefined).
MAX_ORBIT_ELEVATION = 89.0
#: How the page's fields are called in messages from the scene checks.
PAGE_NAMES = {f"render.{k}": k for k in KNOBS} | {"camera.width": "size", "camera.height": "size"}


@dataclass(frozen=True)
class Settings:
    """What one render is asked for (``light``/``orbit``: None keeps the scene's)."""

    scene: str
    method: str
    backend: str
    size: int
    knobs: tuple[tuple[str, int], ...]
    light: Optional[tuple[float, float]]
    orbit: Optional[tuple[float, float]]
    exposure: Optional[float]

    def render_key(self) -> tuple:
        """Everything that changes the rendered radiance (not the exposure)."""
        return (self.scene, self.method, self.backend, self.size, self.knobs, self.light,
                self.orbit)


def _int(raw: dict, key: str, default: Optional[int] = None) -> Optional[int]:
    v = raw.get(key, default)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float, str)):
        raise ValueError(f"{key}: expected a positive integer, got {v!r}")
    try:
        f = float(v)
    except ValueError:
        raise ValueError(f"{key}: expected a positive integer, got {v!r}") from None
    if not math.isfinite(f) or f != int(f) or f < 1:
        raise ValueError(f"{key}: expected a positive integer, got {v!r}")
    return int(f)


def _angles(raw: dict, key: str, lo: float, hi: float) -> Optional[tuple[float, float]]:
    v = raw.get(key)
    if v is None:
        return None
    try:
        az, el = float(v["azimuth"]), float(v["elevation"])
    except (TypeError, KeyError, ValueError):
        raise ValueError(f"{key}: expected {{azimuth, elevation}} in degrees, got {v!r}") from None
    if not (math.isfinite(az) and math.isfinite(el) and lo <= el <= hi):
        raise ValueError(f"{key}.elevation: expected degrees in [{lo:g}, {hi:g}], got {el!r}")
    return ((az + 180.0) % 360.0 - 180.0, el)


def parse_settings(raw: dict) -> Settings:
    """Check the page's JSON fields; raises ValueError with a one-line message."""
    if not isinstance(raw, dict):
        raise ValueError(f"settings: expected an object, got {type(raw).__name__}")
    method, backend = raw.get("method"), raw.get("backend")
    if method not in METHODS:
        raise ValueError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
    if backend not in BACKENDS:
        raise ValueError(f"backend: expected one of {', '.join(BACKENDS)}, got {backend!r}")
    scene = raw.get("scene")
    if not isinstance(scene, str) or not scene.strip():
        raise ValueError(f"scene: expected a built-in name or a .toml path, got {scene!r}")
    knobs = tuple((k, _int(raw, k)) for k in KNOBS
                  if k in METHODS[method].sweep and raw.get(k) is not None)
    exposure = raw.get("exposure")
    if exposure is not None:
        try:
            exposure = float(exposure)
        except (TypeError, ValueError):
            raise ValueError(f"exposure: expected a positive number, got {exposure!r}") from None
        if not (math.isfinite(exposure) and exposure > 0):
            raise ValueError(f"exposure: expected a positive number, got {exposure!r}")
    return Settings(scene=scene.strip(), method=method, backend=backend,
                    size=_int(raw, "size", 128), knobs=knobs,
                    light=_angles(raw, "light", -90.0, 90.0),
                    orbit=_angles(raw, "orbit", -MAX_ORBIT_ELEVATION, MAX_ORBIT_ELEVATION),
                    exposure=exposure)


def unit_from_angles(azimuth: float, elevation: float) -> tuple[float, float, float]:
    a, e = math.radians(azimuth), math.radians(elevation)
    return (math.cos(e) * math.sin(a), math.sin(e), math.cos(e) * math.cos(a))


def angles_of(v) -> tuple[float, float]:
    """``(azimuth, elevation)`` in degrees of a non-zero vector."""
    x, y, z = (float(c) for c in v)
    n = math.sqrt(x * x + y * y + z * z)
    return math.degrees(math.atan2(x, z)), math.degrees(math.asin(max(-1.0, min(1.0, y / n))))


def light_angles(scene: Scene) -> tuple[float, float]:
    """Where the scene's light comes from (the opposite of its direction of travel)."""
    return angles_of(tuple(-c for c in scene.light.direction))


def orbit_angles(scene: Scene) -> tuple[float, float]:
    cam = scene.camera
    return angles_of(tuple(p - t for p, t in zip(cam.position, cam.target)))


def build_scene(settings: Settings, base: Scene) -> Scene:
    """``base`` with the page's settings applied and checked (SceneError, one line)."""
    scene = base.with_render(method=settings.method, **dict(settings.knobs))
    cam = dict(width=settings.size, height=settings.size)
    if settings.orbit is not None:
        c = base.camera
        r = math.dist(c.position, c.target)
        d = unit_from_angles(*settings.orbit)
        cam.update(position=tuple(t + r * u for t, u in zip(c.target, d)), up=(0.0, 1.0, 0.0))
    scene = scene.with_camera(**cam)
    if settings.light is not None:
        toward = unit_from_angles(*settings.light)
        scene = replace(scene, light=replace(scene.light, direction=tuple(-c for c in toward)))
    check_limits(scene, names=PAGE_NAMES)
    return scene


def scene_defaults(scene: Scene) -> dict:
    """The page's controls as the scene file sets them."""
    r = scene.render
    light, orbit = light_angles(scene), orbit_angles(scene)
    return dict(method=r.method, **{k: getattr(r, k) for k in KNOBS},
                light=dict(azimuth=light[0], elevation=light[1]),
                orbit=dict(azimuth=orbit[0], elevation=orbit[1]),
                size=max(scene.camera.width, scene.camera.height))


class SceneBook:
    """The scenes this server may read: the built-ins and the TOML files the
    user names (on the command line, or typed into the page). Loaded scenes are
    kept by path and modification time, so an edited file is read again."""

    def __init__(self, named=()):
        self.builtins = builtin_scenes()
        self.named: list[str] = []
        self._cache: dict[Path, tuple[int, Scene]] = {}
        for n in named:
            self.add(n)

    def add(self, name: str) -> str:
        """Allow ``name`` (a built-in or a ``.toml`` path); returns its key."""
        if name in self.builtins:
            return name
        if not name.endswith(".toml"):
            raise ValueError(f"scene: expected a built-in name ({', '.join(self.builtins)}) "
                             f"or a path ending in .toml, got {name!r}")
        key = str(Path(name).expanduser().resolve())
        if key not in self.named:
            self.named.append(key)
        return key

    def names(self) -> list[str]:
        return list(self.builtins) + self.named

    def load(self, name: str) -> Scene:
        """The scene ``name`` names (one-line SceneError when it is not valid)."""
        key = self.add(name)
        path = self.builtins.get(key) or Path(key)
        try:
            mtime = os.stat(path).st_mtime_ns
        except OSError:
            mtime = -1          # load_scene says why in one line
        hit = self._cache.get(path)
        if hit is not None and hit[0] == mtime:
            return hit[1]
        scene = load_scene(path)
        self._cache[path] = (mtime, scene)
        return scene
