"""The Python API a script starts from (``docs/API.md``)::

    import volgi
    image = volgi.render("cloud", method="two_stream")     # (H, W, 3) float32 radiance

:func:`render` takes what a user has: a built-in scene name, a scene file
(``.toml``), a volume file (``.nrrd``, ``.vdb``, ...), a :class:`~volgi.scene.Scene`,
a NumPy array or a pyvista ``ImageData``, with scene settings as a dict of TOML
sections, checked by the same table as a scene file (``docs/SCENE_FORMAT.md``).
It has the command line's defaults: the scene's own method, and the fastest
backend that runs it (:func:`volgi.registry.default_backend`: ``warp`` where the
method has Warp kernels). :func:`render_result` returns the whole
:class:`~volgi.results.RenderResult` (image, standard error, info);
:func:`prepare` the scene and its medium, for a script that renders one volume
many times.

This module imports no backend: the registry loads the backend family a render
needs through its entry point (:func:`volgi.registry.family_runner`), and Warp
or Torch are imported by that family's first render.
"""
from __future__ import annotations

import hashlib
import os
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Mapping, Optional, Union

import numpy as np

from .errors import MethodError, SceneError
from .medium import GridMedium
from .registry import METHODS, default_backend
from .results import RenderResult
from .scene import Scene, VolumeSpec
from .scene_io import VOLUME_SUFFIXES, check_limits, load_scene, scene_from_dict
from .scenes import builtin_scenes
from .transfer_functions import prepare_medium

__all__ = ["render", "render_result", "prepare", "Prepared", "scene_of", "scene_for"]

#: the ``[render]`` and ``[camera]`` keys :func:`render` takes as keywords (the
#: command line's flags), by the section they change
RENDER_KEYS = ("method", "slices", "light_buffer", "spp")
CAMERA_KEYS = ("width", "height")
#: the ``[volume]`` keys an in-memory volume takes in ``settings``
ARRAY_VOLUME_KEYS = ("size", "array", "downsample")


@dataclass(frozen=True)
class Prepared:
    """A scene and its medium, ready to render (:func:`prepare`)."""

    scene: Scene
    medium: GridMedium


Source = Union[str, os.PathLike, Scene, Prepared, np.ndarray, Any]


# ---------------------------------------------------------------------------
# from what the user has to a scene


def _merge(base: dict, settings: Mapping) -> dict:
    """``settings`` over the TOML dict ``base``: sections key by key, top-level
    keys as given; ``[transfer]`` is replaced whole (its maps go together)."""
    out = dict(base)
    for key, value in settings.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), dict) and key != "transfer":
            out[key] = {**out[key], **value}
        else:
            out[key] = value
    return out


def _read_toml(path: Path) -> dict:
    load_scene(path)                          # every problem of the file itself, in one line
    return tomllib.loads(path.read_text(encoding="utf-8"))


def _resolve(name: str) -> tuple[str, Path]:
    """``("toml" | "volume", path)`` for a built-in scene name or a file."""
    builtins = builtin_scenes()
    if name in builtins:
        return "toml", builtins[name]
    path = Path(name).expanduser()
    suffix = path.suffix.lower()
    if path.is_file() and suffix in VOLUME_SUFFIXES:
        return "volume", path.resolve()
    if path.is_file() and suffix == ".toml":
        return "toml", path
    if suffix in VOLUME_SUFFIXES or suffix == ".toml":
        raise SceneError(f"{name}: file does not exist")
    if suffix or path.is_file():               # a file name is no misspelt built-in name
        raise SceneError(f"{name}: expected a built-in scene ({', '.join(builtins)}), a scene "
                         f"file (.toml) or a volume file ({'/'.join(VOLUME_SUFFIXES)})")
    import difflib
    close = difflib.get_close_matches(name, list(builtins), n=1, cutoff=0.6)
    hint = f"; did you mean {close[0]!r}?" if close else f"; built-in scenes: {', '.join(builtins)}"
    raise SceneError(f"{name}: not a built-in scene or a scene file{hint}")


def _is_image_data(obj) -> bool:
    return any(c.__name__ == "ImageData" and c.__module__.startswith("pyvista")
               for c in type(obj).__mro__)


def _array_source(scalar: np.ndarray) -> str:
    """A name for an in-memory volume that changes with its content (the
    reference cache keys a scene by its ``repr``)."""
    digest = hashlib.sha256(np.ascontiguousarray(scalar).view(np.uint8)).hexdigest()[:16]
    return f"<array {'x'.join(map(str, scalar.shape))} {scalar.dtype} sha256:{digest}>"


def _array_scene(scalar, spacing, settings: Mapping, origin: str) -> Prepared:
    """A scene and medium for an in-memory ``(z, y, x)`` array."""
    from .volumes import volume_from_array
    settings = dict(settings)
    vol_keys = dict(settings.pop("volume", {}) or {})
    bad = sorted(set(vol_keys) - set(ARRAY_VOLUME_KEYS))
    if bad:
        raise SceneError(f"<array>: volume.{bad[0]}: not for an in-memory volume (it takes "
                         f"{', '.join(ARRAY_VOLUME_KEYS)}; the array is the source)")
    scalar = np.asarray(scalar)
    if scalar.ndim != 3:
        raise SceneError(f"<array>: volume.source: expected a 3-D (z, y, x) array, got shape "
                         f"{scalar.shape}")
    nz, ny, nx = scalar.shape
    placeholder = {"source": "empty", "resolution": [nx, ny, nz]}
    if "size" in vol_keys:
        placeholder["size"] = vol_keys["size"]
    scene = scene_from_dict({"name": "array", **settings, "volume": placeholder})
    down = vol_keys.get("downsample", 1)
    if isinstance(down, bool) or not isinstance(down, (int, np.integer)) or down < 1:
        raise SceneError(f"<array>: volume.downsample: expected an integer >= 1, got {down!r}")
    scene = replace(scene, volume=VolumeSpec(source="<array>", resolution=(nx, ny, nz),
                                             size=scene.volume.size, downsample=int(down)))
    try:
        spacing = (1.0, 1.0, 1.0) if spacing is None else tuple(
            float(c) for c in np.broadcast_to(np.asarray(spacing, dtype=np.float64), (3,)))
    except (TypeError, ValueError):
        raise SceneError(f"<array>: spacing: expected one number or 3 numbers (x, y, z) > 0, "
                         f"got {spacing!r}") from None
    volume = volume_from_array(scalar, spacing, scene, origin)
    n = volume.scalar.shape              # the medium's voxels (after any downsampling)
    scene = replace(scene, volume=replace(scene.volume, source=_array_source(volume.scalar),
                                          resolution=(n[2], n[1], n[0])))
    return Prepared(scene, prepare_medium(scene, volume))


def scene_for(source: Union[str, os.PathLike], settings: Optional[Mapping] = None) -> Scene:
    """The scene of a built-in name, a ``.toml`` file or a volume file (the
    default scene around it, named after the file), with ``settings`` laid
    over it (as :func:`prepare`); the volume itself is read later."""
    settings = dict(settings or {})
    kind, path = _resolve(os.fspath(source))
    if kind == "toml":
        return scene_from_dict(_merge(_read_toml(path), settings), path) if settings \
            else load_scene(path)
    vol = dict(settings.pop("volume", {}) or {})
    if "source" in vol:
        raise SceneError(f"{path}: volume.source: given twice (the file is the source)")
    return scene_from_dict({"name": path.stem, **settings,
                            "volume": {**vol, "source": str(path)}})


def _changes(scene: Scene, keys: Mapping[str, Any]) -> Scene:
    """The command line's flags as keywords: ``method``, ``slices``,
    ``light_buffer``, ``spp``, ``width``, ``height``, checked against the scene
    file's limits and memory estimate."""
    r = {k: v for k, v in keys.items() if k in RENDER_KEYS and v is not None}
    c = {k: v for k, v in keys.items() if k in CAMERA_KEYS and v is not None}
    if "method" in r and r["method"] not in METHODS:
        raise MethodError(f"method: expected one of {', '.join(METHODS)}, got {r['method']!r}")
    for k, v in {**r, **c}.items():
        if k != "method" and (isinstance(v, bool) or not isinstance(v, (int, np.integer))
                              or v <= 0):
            raise SceneError(f"{k}: expected a positive integer, got {v!r}")
    if r:
        scene = scene.with_render(**{k: (v if k == "method" else int(v)) for k, v in r.items()})
    if c:
        scene = scene.with_camera(**{k: int(v) for k, v in c.items()})
    if r or c:
        check_limits(scene, names={f"render.{k}": k for k in RENDER_KEYS} |
                     {f"camera.{k}": k for k in CAMERA_KEYS})
    return scene


def prepare(source: Source = "cloud", *, spacing=None, settings: Optional[Mapping] = None,
            method: Optional[str] = None, slices: Optional[int] = None,
            light_buffer: Optional[int] = None, spp: Optional[int] = None,
            width: Optional[int] = None, height: Optional[int] = None) -> Prepared:
    """The scene and its medium from what the user has.

    Parameters
    ----------
    source : str, path, Scene, Prepared, ndarray or pyvista.ImageData
        A built-in scene name (``volgi scenes``), a scene file (``.toml``), a
        volume file (any ``[volume] source`` suffix: ``.npy``, ``.nrrd``,
        ``.vti``, ``.vdb``, ``.nvdb``, ...), a scene built in code, or a volume in
        memory: a ``(z, y, x)`` array of raw values, or a pyvista ``ImageData``
        (its active or only scalars, or ``settings["volume"]["array"]``).
    spacing : float or 3 floats, optional
        Voxel size ``(x, y, z)`` of an array (default 1); an ``ImageData``
        brings its own. Only the ratios matter unless ``volume.size`` is set:
        the box's longest side is 2.
    settings : dict, optional
        TOML sections over the scene's (``{"medium": {"density_scale": 8}}``),
        checked like a scene file: sections key by key, ``transfer`` whole. For
        a volume in memory or a volume file they are the whole scene but its
        source (``volume`` takes ``size``, ``array``, ``downsample`` there).
    method, slices, light_buffer, spp, width, height
        The command line's flags: override ``[render]`` and ``[camera]``.

    Returns
    -------
    Prepared
        ``scene`` and ``medium`` (:class:`volgi.medium.GridMedium`).

    Raises
    ------
    SceneError, MethodError
        One line naming the file (``<array>`` for a volume in memory), the key
        and what was expected.
    """
    settings = dict(settings or {})
    flags = dict(method=method, slices=slices, light_buffer=light_buffer, spp=spp,
                 width=width, height=height)
    if isinstance(source, Prepared):
        if settings:
            raise SceneError("settings: not for a prepared scene (prepare it with them)")
        return Prepared(_changes(source.scene, flags), source.medium)
    if isinstance(source, Scene):
        if settings:
            raise SceneError("settings: not for a Scene built in code (use its with_render "
                             "and with_camera, or pass a name or file)")
        scene = _changes(source, flags)
        return Prepared(scene, prepare_medium(scene))
    if isinstance(source, (str, os.PathLike)):
        if spacing is not None:
            raise SceneError("spacing: only for a volume in memory (a file brings its own)")
        scene = _changes(scene_for(source, settings), flags)
        return Prepared(scene, prepare_medium(scene))
    if _is_image_data(source):
        from .volumes import _VolumeFileError, image_data_scalars
        if spacing is not None:
            raise SceneError("spacing: an ImageData brings its own (set its .spacing)")
        try:
            scalar, spacing = image_data_scalars(
                source, (settings.get("volume") or {}).get("array"), "the ImageData")
        except _VolumeFileError as exc:
            raise SceneError(f"<array>: volume.array: {exc}") from None
        vol = {k: v for k, v in (settings.get("volume") or {}).items() if k != "array"}
        prepared = _array_scene(scalar, spacing, {**settings, "volume": vol}, "the ImageData")
    elif isinstance(source, np.ndarray) or hasattr(source, "__array__"):
        prepared = _array_scene(np.asarray(source), spacing, settings, "the array")
    else:
        raise SceneError(f"source: expected a scene name, a .toml or volume file, a Scene, a "
                         f"NumPy array or a pyvista ImageData, got {type(source).__name__}")
    return Prepared(_changes(prepared.scene, flags), prepared.medium)


def scene_of(source: Source = "cloud", **kwargs) -> Scene:
    """:func:`prepare`'s scene alone (the medium is still made: it checks the volume)."""
    return prepare(source, **kwargs).scene


# ---------------------------------------------------------------------------
# rendering


def render_result(source: Source = "cloud", method: Optional[str] = None,
                  backend: Optional[str] = None, *, spacing=None,
                  settings: Optional[Mapping] = None, slices: Optional[int] = None,
                  light_buffer: Optional[int] = None, spp: Optional[int] = None,
                  width: Optional[int] = None, height: Optional[int] = None,
                  progress: bool = False, **options) -> RenderResult:
    """Render ``source`` and return the :class:`~volgi.results.RenderResult`.

    Parameters
    ----------
    source, spacing, settings, slices, light_buffer, spp, width, height
        As :func:`prepare`.
    method : str, optional
        A key of :data:`volgi.registry.METHODS` (default: the scene's own).
    backend : str, optional
        A key of :data:`volgi.registry.BACKENDS` (default: the fastest that runs
        the method, :func:`volgi.registry.default_backend`, as ``volgi render``).
    progress : bool
        Show the backends' progress bars and lines.
    **options
        Method options passed to :func:`volgi.render.render` (``photon_grid``'s
        ``photons``, ``grid``, ...; ``trace``, ``features``).

    Returns
    -------
    RenderResult
        ``image`` ``(H, W, 3)`` float32 linear radiance; ``info["method"]`` and
        ``info["backend"]`` (the backend that ran, ``warp-cpu`` for ``warp``
        on a machine without CUDA).
    """
    from . import render as render_module
    prepared = prepare(source, spacing=spacing, settings=settings, method=method,
                       slices=slices, light_buffer=light_buffer, spp=spp, width=width,
                       height=height)
    scene = prepared.scene
    # the backend that runs (warp -> warp-cpu or warp-cuda), as volgi render names it
    backend = render_module.resolve_backend(backend or default_backend(scene.render.method))
    result = render_module.render(scene, scene.render.method, backend, medium=prepared.medium,
                                  progress=progress, **options)
    result.info["backend"] = backend    # the path tracers' own info says "warp"
    return result


def render(source: Source = "cloud", method: Optional[str] = None,
           backend: Optional[str] = None, **kwargs) -> np.ndarray:
    """Render ``source``: the ``(H, W, 3)`` float32 image of linear radiance.

    ``volgi.render("cloud", method="two_stream")``; every argument as
    :func:`render_result`, whose ``.image`` this is (``volgi.save_png`` writes
    it as sRGB).
    """
    return render_result(source, method, backend, **kwargs).image
