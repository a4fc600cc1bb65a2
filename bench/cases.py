"""The scenes of a bench run and their ground truths.

A :class:`~bench.config.SceneCase` is a scene as the bench renders it: resolved from a
built-in name or a TOML path, with the config's overrides (image size, volume
resolution, fixed render keys) applied, hashed, and later given its prepared
medium (a file volume box-filtered to ``volume_max``). :func:`reference_render`
renders a scene's ground truth (``raymarch_single`` or ``pathtrace``), cached
on disk by :mod:`measure.reference_cache`. :func:`load_scenes` is stage 1 of
the run.
"""
from __future__ import annotations

import hashlib
from dataclasses import replace
from pathlib import Path
from typing import Optional

import numpy as np

import volgi
from volgi import volumes
from volgi.imageio import save_npz
from volgi.medium import Volume
from volgi.scene import Scene
from volgi.scene_io import load_scene
from volgi.scenes import builtin_scenes
from volgi.transfer_functions import prepare_medium as _prepare

from .config import BenchConfig, SceneCase
from .matrix import coerce_settings
from .presets import QUICK_SCENES, REFERENCE_BACKEND
from measure.reference_cache import code_version, converged_reference, reference_image


def prepare_medium(scene, cache_dir: Optional[Path] = None):
    """The scene's :class:`~volgi.medium.GridMedium` (hook: tests replace it).

    With ``cache_dir``, a volume read from a file (``frog`` included) goes
    through :func:`cached_volume`, so a resumed run does not decode it again
    and a machine without pyvista can run a scene whose volume was decoded
    elsewhere."""
    volume = cached_volume(scene, cache_dir) if cache_dir is not None else None
    return _prepare(scene, volume)


def volume_cache_path(scene, cache_dir: Path) -> Optional[Path]:
    """Where :func:`cached_volume` keeps ``scene``'s decoded volume (None for a
    procedural one, which is cheaper to make than to read). The key hashes the
    ``[volume]`` table, the file's size and modification time where it has a
    path, and the source of :mod:`volgi.volumes`."""
    vs = scene.volume
    if vs.source in volumes.PROCEDURAL:
        return None
    h = hashlib.sha1(repr(vs).encode())
    h.update(_file_stamp(vs.path))
    h.update(code_version(((volgi, "volumes"),)).encode())
    stem = Path(str(vs.path)).stem if vs.path is not None else vs.source
    return Path(cache_dir) / f"volume-{stem}-{h.hexdigest()[:16]}.npz"


def cached_volume(scene, cache_dir: Path):
    """``volgi.volumes.load_volume(scene)``, stored in ``cache_dir`` as ``.npz``
    (temporary file, then renamed) and read back from there next time; None for
    a procedural volume (the caller makes it)."""
    path = volume_cache_path(scene, cache_dir)
    if path is None:
        return None
    if path.is_file():
        with np.load(path, allow_pickle=False) as z:
            return Volume(scalar=z["scalar"], box_min=tuple(map(float, z["box_min"])),
                          box_max=tuple(map(float, z["box_max"])),
                          is_labels=bool(z["is_labels"]))
    vol = volumes.load_volume(scene)  # looked up at call time: a test counts the calls
    save_npz(path, scalar=vol.scalar, box_min=vol.box_min, box_max=vol.box_max,
             is_labels=vol.is_labels)
    return vol


def resolve_scene(item):
    """A Scene from a Scene, a built-in name or a TOML path."""
    if isinstance(item, Scene):
        return item
    path = Path(str(item))
    if not path.suffix:
        scenes = builtin_scenes()
        if str(item) not in scenes:
            raise ValueError(f"scene: no built-in scene {item!r} (have: {', '.join(sorted(scenes))})")
        path = Path(scenes[str(item)])
    return load_scene(path)


def default_scenes(max_scenes: Optional[int]) -> list:
    """Built-in scene names: those in :data:`bench.presets.QUICK_SCENES` first."""
    names = sorted(builtin_scenes())
    ordered = [n for n in QUICK_SCENES if n in names] + [n for n in names
                                                         if n not in QUICK_SCENES]
    return ordered[:max_scenes] if max_scenes else ordered


def apply_overrides(scene, cfg: BenchConfig):
    """The scene with the config's image size, volume resolution and fixed keys."""
    if cfg.width or cfg.height:
        scene = scene.with_camera(width=int(cfg.width or scene.camera.width),
                                  height=int(cfg.height or scene.camera.height))
    if cfg.volume_max and scene.volume.path is None:
        res = scene.volume.resolution
        f = cfg.volume_max / max(res)
        if f < 1.0:
            new = tuple(max(1, int(round(r * f))) for r in res)
            scene = replace(scene, volume=replace(scene.volume, resolution=new))
    if cfg.fixed:
        scene = scene.with_render(**coerce_settings(cfg.fixed, scene))
    return scene


def downsample_medium(medium, volume_max: int):
    """Box-filter a file volume's medium so its longest side is at most ``volume_max``.

    The box is kept; each axis is reduced by the same integer factor (block
    mean of ``sigma_t``, albedo and emission).
    """
    nz, ny, nx = medium.sigma_t.shape
    f = int(np.ceil(max(nx, ny, nz) / volume_max))
    if f <= 1:
        return medium

    def pool(a):
        if a is None:
            return None
        z, y, x = (s // f * f or s for s in a.shape[:3])
        a = a[:z, :y, :x]
        fz, fy, fx = (f if s >= f else 1 for s in a.shape[:3])
        shp = (a.shape[0] // fz, fz, a.shape[1] // fy, fy, a.shape[2] // fx, fx) + a.shape[3:]
        return a.reshape(shp).mean(axis=(1, 3, 5)).astype(np.float32)

    return replace(medium, sigma_t=pool(medium.sigma_t), albedo=pool(medium.albedo),
                   emission=pool(medium.emission))


def scene_hash(scene) -> str:
    """A short hash of everything that defines the rendered scene."""
    h = hashlib.sha1(repr(replace(scene, path=None)).encode())
    h.update(_file_stamp(scene.volume.path))
    return h.hexdigest()[:12]


def _file_stamp(path) -> bytes:
    """Size and modification time of a volume file (empty when there is none)."""
    if path is None or not Path(path).exists():
        return b""
    st = Path(path).stat()
    return f"{st.st_size}:{st.st_mtime_ns}".encode()


def reference_render(scene, medium, method: str, spp: int, max_depth: Optional[int],
                     cache_dir: Path, refresh: bool = False, ref_error: Optional[float] = None,
                     progress=None):
    """Render a ground truth; returns ``(image, std_error or None, info)``.

    Goes through :func:`measure.reference_cache.reference_image`, so a ground
    truth is rendered once per scene, settings and code version; with
    ``ref_error``, ``pathtrace`` is traced until its noise floor is at most that
    (at most ``spp`` samples, :func:`measure.reference_cache.converged_reference`,
    calling ``progress`` after each chunk).
    """
    changes = {"spp": int(spp)}
    if max_depth:
        changes["max_depth"] = int(max_depth)
    scene = scene.with_render(**changes)
    if method == "pathtrace" and ref_error:
        out = converged_reference(scene, float(ref_error), max_spp=int(spp),
                                  backend=REFERENCE_BACKEND, cache_dir=cache_dir, medium=medium,
                                  max_depth=int(max_depth) if max_depth else None,
                                  progress=progress, refresh=refresh)
    else:
        out = reference_image(scene, method=method, backend=REFERENCE_BACKEND, spp=int(spp),
                              cache_dir=cache_dir, medium=medium,
                              max_depth=int(max_depth) if max_depth else None, refresh=refresh)
    image = np.asarray(out.image, dtype=np.float32)
    std = None if out.std_error is None else np.asarray(out.std_error, dtype=np.float32)
    return image, std, dict(out.info or {})


def load_scenes(cfg: BenchConfig) -> list[SceneCase]:
    """Stage 1: the scenes of the run, overridden, hashed (media prepared later)."""
    items = list(cfg.scenes) or default_scenes(cfg.max_scenes)
    cases = []
    for item in items:
        scene = apply_overrides(resolve_scene(item), cfg)
        cases.append(SceneCase(scene.name, scene, scene_hash(scene)))
    names = [c.name for c in cases]
    if len(set(names)) != len(names):
        raise ValueError(f"scene: names must be unique, got {names}")
    return cases


def reference_progress(scene: str, pbar):
    """A converging reference's progress (:class:`measure.reference_cache.Progress`)
    on the bench's bar, with the time left (None without a bar)."""
    if pbar is None or getattr(pbar, "disable", False):
        return None

    def show(p):
        left = "time left: estimating" if p.seconds_left is None else \
            f"about {p.seconds_left:.0f} s left"
        pbar.set_postfix_str(f"{scene} pathtrace reference: {p.spp}/{p.spp_needed} spp, "
                             f"noise {p.noise:.3g} -> {p.target:.3g}, {left}")
    return show
