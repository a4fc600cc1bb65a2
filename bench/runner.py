"""The bench's run matrix: scene x method x setting x backend, timed, scored, resumable.

Stages, in the order :func:`run_bench` runs them:

1. ``load_scenes``: built-in names or TOML paths, with the preset's overrides
   (image size, volume resolution, fixed render keys) and a hash of the result.
2. ``build_runs``: the matrix, with sweep keys that do not apply to a
   method/backend dropped and duplicate runs merged.
3. per scene, ``reference``: ``raymarch_single`` and ``pathtrace`` (through
   :func:`volgi.reference_cache.reference_image` when it is there), kept as rows.
4. per run, ``time_render``: a warm-up call (its time is the compile/first-call
   time), then ``repeat`` timed calls, CUDA synchronised; the image is checked
   finite, scored against its primary reference and ``pathtrace``
   (:mod:`bench.metrics`) and saved (PNG + NPY).
5. ``finish``: missing scores filled in, contact sheets, plots, ``report.md``.

Every row is written to the :class:`~bench.store.ResultStore` as soon as it is
finished; a rerun into the same folder skips rows already done.
"""
from __future__ import annotations

import dataclasses
import hashlib
import importlib.metadata
import inspect
import itertools
import os
import platform
import subprocess
import sys
import threading
import time
import traceback
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np

from volgi import methods as vm
from volgi.imageio import save_npy, save_png

from . import metrics as bm
from .presets import (PRIMARY_REFERENCE, REFERENCE_BACKEND, SWEEP_BACKENDS, SWEEP_METHODS,
                      Preset)
from .store import ResultStore, row_key, settings_str

REPO = Path(__file__).resolve().parents[1]
#: Exceptions that mean "this method/backend is not available here" (row skipped,
#: the remaining settings of the same method/backend are skipped at once).
UNAVAILABLE = (ImportError, NotImplementedError, vm.MethodError)
#: Samples per pixel of the second, compiled, path-tracer call that measures its
#: time per sample.
TIMING_SPP = 32
#: Samples per pixel of the Mitsuba peer on its CPU (scalar) variant.
MITSUBA_CPU_SPP = 64
#: Backends whose rows are scored on a worker thread while the next GPU run goes
#: on (CPU timings never share the CPU with scoring: the queue is drained first).
GPU_BACKENDS = ("torch-cuda", "warp-cuda")
LIBRARIES = ("numpy", "torch", "warp-lang", "scikit-image", "colour-science", "matplotlib",
             "tqdm", "vtk", "pyvista", "mitsuba")


# --- configuration -----------------------------------------------------------
@dataclass
class BenchConfig:
    """Everything a bench run needs (the CLI builds it from a preset and flags).

    ``scenes`` holds names of built-in scenes, TOML paths or
    :class:`volgi.scene.Scene` objects. See :class:`bench.presets.Preset` for
    the other fields.
    """

    out: Path
    scenes: list = field(default_factory=list)
    max_scenes: Optional[int] = None
    methods: tuple = ()
    backends: tuple = ()
    sweep: dict = field(default_factory=dict)
    sweep_mode: str = "product"
    fixed: dict = field(default_factory=dict)
    repeat: int = 3
    width: Optional[int] = None
    height: Optional[int] = None
    volume_max: Optional[int] = None
    ref_spp: int = 64
    ref_max_depth: Optional[int] = None
    peers: tuple = ()
    features_check: bool = True
    features_backends: Optional[tuple] = None
    backend_sweep: dict = field(default_factory=dict)
    threads: Optional[int] = None
    async_scoring: bool = True
    resume: bool = True
    progress: bool = True
    images: bool = True
    plots: bool = True
    preset: str = "custom"
    command: str = ""

    @classmethod
    def from_preset(cls, preset: Preset, out, **overrides) -> "BenchConfig":
        fields = {f.name for f in dataclasses.fields(cls)}
        kw = {k: getattr(preset, k) for k in fields if hasattr(preset, k)}
        kw.update(scenes=list(preset.scenes), sweep=dict(preset.sweep),
                  fixed=dict(preset.fixed), backend_sweep=dict(preset.backend_sweep),
                  preset=preset.name)
        kw.update({k: v for k, v in overrides.items() if v is not None})
        return cls(out=Path(out), **kw)


@dataclass
class SceneCase:
    """A scene as the bench renders it (after overrides) and its prepared medium."""

    name: str
    scene: Any
    scene_hash: str
    medium: Any = None
    medium_error: Optional[str] = None
    notes: list = field(default_factory=list)


@dataclass(frozen=True)
class Run:
    """One cell of the matrix. ``settings`` are render keys (plus ``features:
    full`` for the full-pipeline baseline); ``role`` is ``mode``,
    ``full_features`` or ``peer``."""

    scene: str
    method: str
    backend: str
    settings: tuple  # sorted (key, value) pairs, hashable
    role: str = "mode"

    @property
    def settings_dict(self) -> dict:
        return dict(self.settings)

    @property
    def render_settings(self) -> dict:
        return {k: v for k, v in self.settings if k != "features"}


class Clock:
    """Wall time split into rendering (``render``) and the bench's own buckets."""

    def __init__(self):
        self.t0 = time.perf_counter()
        self.buckets: dict[str, float] = {}
        self._lock = threading.Lock()

    @contextmanager
    def measure(self, bucket: str):
        t = time.perf_counter()
        try:
            yield
        finally:
            dt = time.perf_counter() - t
            with self._lock:
                self.buckets[bucket] = self.buckets.get(bucket, 0.0) + dt

    @property
    def total(self) -> float:
        return time.perf_counter() - self.t0

    def summary(self) -> dict:
        total = self.total
        render = self.buckets.get("render", 0.0)
        overhead = max(total - render, 0.0)
        return {"total_s": total, "render_s": render, "overhead_s": overhead,
                "overhead_pct": 100.0 * overhead / total if total > 0 else 0.0,
                "buckets": dict(self.buckets)}


# --- environment ---------------------------------------------------------------
def library_versions() -> dict:
    """Installed versions of the libraries the bench touches (no imports)."""
    out = {"python": platform.python_version()}
    for name in LIBRARIES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            pass
    return out


def git_commit() -> str:
    """``HEAD`` of the repository, with ``+dirty`` when tracked files changed."""
    try:
        head = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], cwd=REPO,
                              capture_output=True, text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=REPO, capture_output=True, text=True,
                               timeout=10).stdout.strip()
        return (head + ("+dirty" if dirty else "")) or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def cpu_name() -> str:
    name = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                name = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{name} ({os.cpu_count()} cores)"


def device_name(backend: str) -> str:
    """A readable name of the device a backend runs on."""
    try:
        if backend == "torch-cuda":
            import torch
            return torch.cuda.get_device_name(0)
        if backend in ("warp-cuda", "warp"):
            from gpu_warp.device import cuda_available, init_warp
            if cuda_available():
                return init_warp().get_device("cuda:0").name
    except Exception:  # noqa: BLE001 - a name is best effort
        pass
    return cpu_name()


def backend_unavailable(backend: str) -> Optional[str]:
    """Why ``backend`` cannot run here, or None when it can."""
    try:
        if backend in ("torch", "torch-cuda"):
            import torch
            if backend == "torch-cuda" and not torch.cuda.is_available():
                return "torch finds no CUDA device"
        elif backend in ("warp", "warp-cpu", "warp-cuda"):
            from gpu_warp.device import cuda_available, init_warp
            init_warp()
            if backend == "warp-cuda" and not cuda_available():
                return "Warp finds no CUDA device"
        elif backend not in vm.BACKENDS:
            return f"unknown backend {backend!r}"
    except Exception as exc:  # noqa: BLE001 - any import failure is a reason
        return f"{type(exc).__name__}: {exc}"
    return None


def synchronize(backend: str) -> None:
    """Wait for queued device work of ``backend`` (no-op on CPU backends)."""
    if backend == "torch-cuda":
        import torch
        torch.cuda.synchronize()
    elif backend in ("warp-cuda", "warp"):
        from gpu_warp.device import cuda_available, init_warp
        if cuda_available():
            init_warp().synchronize_device("cuda:0")


# --- stage 1: scenes -------------------------------------------------------------
def prepare_medium(scene):
    """The scene's :class:`~volgi.medium.GridMedium` (hook: tests replace it)."""
    from cpu_reference.transfer import prepare_medium as _prepare
    return _prepare(scene)


def _resolve_scene(item):
    """A Scene from a Scene, a built-in name or a TOML path."""
    from volgi.scene import Scene
    if isinstance(item, Scene):
        return item
    path = Path(str(item))
    if not path.suffix:
        from volgi.scenes import builtin_scenes
        scenes = builtin_scenes()
        if str(item) not in scenes:
            raise ValueError(f"scene: no built-in scene {item!r} (have: {', '.join(sorted(scenes))})")
        path = Path(scenes[str(item)])
    from volgi.scene_io import load_scene
    return load_scene(path)


def default_scenes(max_scenes: Optional[int]) -> list:
    """Built-in scene names: those in :data:`bench.presets.QUICK_SCENES` first."""
    from volgi.scenes import builtin_scenes

    from .presets import QUICK_SCENES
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
    p = scene.volume.path
    if p is not None and Path(p).exists():
        st = Path(p).stat()
        h.update(f"{st.st_size}:{st.st_mtime_ns}".encode())
    return h.hexdigest()[:12]


def load_scenes(cfg: BenchConfig) -> list[SceneCase]:
    """Stage 1: the scenes of the run, overridden, hashed (media prepared later)."""
    items = list(cfg.scenes) or default_scenes(cfg.max_scenes)
    cases = []
    for item in items:
        scene = apply_overrides(_resolve_scene(item), cfg)
        cases.append(SceneCase(scene.name, scene, scene_hash(scene)))
    names = [c.name for c in cases]
    if len(set(names)) != len(names):
        raise ValueError(f"scene: names must be unique, got {names}")
    return cases


# --- stage 2: the matrix ------------------------------------------------------------
def coerce_settings(settings: dict, scene=None) -> dict:
    """Render keys with values of the :class:`~volgi.scene.RenderSpec` field types."""
    from volgi import scene as vs
    spec = scene.render if scene is not None else vs.RenderSpec()
    choices = {"sampler": vs.SAMPLERS, "precision": vs.PRECISIONS, "blur": vs.BLUR_PLACEMENTS,
               "jitter": vs.JITTER_PATTERNS}
    out = {}
    for k, v in settings.items():
        if k == "features":
            out[k] = v
            continue
        if not hasattr(spec, k):
            raise ValueError(f"sweep: {k!r} is not a [render] key (have: "
                           f"{', '.join(f.name for f in dataclasses.fields(spec))})")
        default = getattr(spec, k)
        if isinstance(default, bool):
            v = v if isinstance(v, bool) else str(v).lower() in ("1", "true", "yes", "on")
        elif isinstance(default, int):
            v = int(v)
        elif isinstance(default, float):
            v = float(v)
        elif isinstance(default, tuple):
            v = tuple(float(x) for x in (v if isinstance(v, (list, tuple)) else str(v).split("/")))
        else:
            v = str(v)
        if k in choices and v not in choices[k]:
            raise ValueError(f"sweep: {k} must be one of {', '.join(choices[k])}, got {v!r}")
        out[k] = v
    return out


def sweep_points(sweep: dict, mode: str = "product") -> list[dict]:
    """The settings of a sweep: every combination (``product``) or one key at a
    time around the first values (``axes``). An empty sweep is one empty point."""
    if not sweep:
        return [{}]
    keys = list(sweep)
    values = [list(sweep[k]) for k in keys]
    if mode == "product":
        return [dict(zip(keys, combo)) for combo in itertools.product(*values)]
    if mode != "axes":
        raise ValueError(f"sweep: mode must be product or axes, got {mode!r}")
    base = {k: v[0] for k, v in zip(keys, values)}
    points = [dict(base)]
    for k, vals in zip(keys, values):
        for v in vals[1:]:
            points.append({**base, k: v})
    return points


def applies(key: str, method: str, backend: str) -> bool:
    """Whether sweep key ``key`` changes ``method`` on ``backend``."""
    if key in SWEEP_METHODS and method not in SWEEP_METHODS[key]:
        return False
    if key in SWEEP_BACKENDS and backend not in SWEEP_BACKENDS[key]:
        return False
    return True


def build_runs(cases: list[SceneCase], cfg: BenchConfig) -> list[Run]:
    """Stage 2: the matrix, duplicate-free, in scene, method, backend, setting order."""
    runs, seen = [], set()

    def add(run):
        if run not in seen:
            seen.add(run)
            runs.append(run)

    for case in cases:
        for method in cfg.methods:
            for backend in cfg.backends:
                sweep = {**cfg.sweep, **cfg.backend_sweep.get(backend, {})}
                points = [coerce_settings(p, case.scene) for p in sweep_points(sweep, cfg.sweep_mode)]
                first = None
                for p in points:
                    s = tuple(sorted((k, v) for k, v in p.items() if applies(k, method, backend)))
                    first = s if first is None else first
                    add(Run(case.name, method, backend, s))
                if cfg.features_check and method in vm.METHODS and first is not None and \
                        (cfg.features_backends is None or backend in cfg.features_backends):
                    add(Run(case.name, method, backend, tuple(sorted(first + (("features", "full"),))),
                            role="full_features"))
        for peer in cfg.peers:
            add(Run(case.name, peer, peer_backend(peer), (), role="peer"))
    return runs


def peer_backend(peer: str) -> str:
    return {"vtk": "pyvista", "mitsuba": "mitsuba"}.get(peer, peer)


# --- stage 3: references ---------------------------------------------------------------
def reference_render(scene, medium, method: str, spp: int, max_depth: Optional[int],
                     cache_dir: Path, refresh: bool = False):
    """Render a ground truth; returns ``(image, std_error or None, info)``.

    Goes through :func:`volgi.reference_cache.reference_image` (cached on disk)
    when it exists, else straight through :func:`volgi.methods.render`.
    """
    changes = {"spp": int(spp)}
    if max_depth:
        changes["max_depth"] = int(max_depth)
    scene = scene.with_render(**changes)
    try:
        from volgi.reference_cache import reference_image
    except ImportError:
        reference_image = None
    if reference_image is not None:
        kw = {"method": method, "backend": REFERENCE_BACKEND, "spp": int(spp),
              "cache_dir": cache_dir}
        params = inspect.signature(reference_image).parameters
        if "medium" in params:
            kw["medium"] = medium
        if "max_depth" in params and max_depth:
            kw["max_depth"] = int(max_depth)
        if refresh:
            kw["refresh"] = True
        kw = {k: v for k, v in kw.items()
              if k in params or any(p.kind is p.VAR_KEYWORD for p in params.values())}
        out = reference_image(scene, **kw)
    else:
        out = vm.render(scene, method, REFERENCE_BACKEND, medium=medium)
    return _unpack_reference(out)


def _unpack_reference(out):
    if isinstance(out, tuple):
        image = out[0]
        std = out[1] if len(out) > 1 else None
        info = out[2] if len(out) > 2 and isinstance(out[2], dict) else {}
    elif isinstance(out, dict):
        image, std, info = out["image"], out.get("std_error"), dict(out.get("info", {}))
    else:
        image, std, info = out.image, getattr(out, "std_error", None), dict(getattr(out, "info", {}) or {})
    image = np.asarray(image, dtype=np.float32)
    std = None if std is None else np.asarray(std, dtype=np.float32)
    return image, std, info


# --- stage 4: timing ---------------------------------------------------------------------
def time_render(fn: Callable[[], Any], repeat: int, backend: str,
                seconds_of: Callable[[Any], Optional[float]] = lambda r: None):
    """Warm-up call, then ``repeat`` timed calls, each synchronised on ``backend``.

    Returns
    -------
    result : Any
        The last call's result.
    compile_s : float
        Wall time of the warm-up (compile / first-call time).
    times : list of float
        Wall time of each timed call (``perf_counter``).
    own : list of float
        The method's own timings (``seconds_of(result)``) where it reports them.
    """
    synchronize(backend)
    t = time.perf_counter()
    result = fn()
    synchronize(backend)
    compile_s = time.perf_counter() - t
    times, own = [], []
    for _ in range(max(int(repeat), 0)):
        synchronize(backend)
        t = time.perf_counter()
        result = fn()
        synchronize(backend)
        times.append(time.perf_counter() - t)
        s = seconds_of(result)
        if s is not None:
            own.append(float(s))
    if not times:  # repeat 0: the warm-up is all there is
        times = [compile_s]
    return result, compile_s, times, own


def _timing_fields(compile_s, times, own) -> dict:
    t = np.asarray(times, dtype=np.float64)
    out = {"compile_s": float(compile_s), "time_median": float(np.median(t)),
           "time_min": float(t.min()), "time_max": float(t.max()),
           "time_std": float(t.std()), "repeats": int(t.size)}
    if own:
        out["method_seconds_median"] = float(np.median(own))
    return out


def _info_seconds(result) -> Optional[float]:
    return _seconds_from_info(getattr(result, "info", None) or {})


def _seconds_from_info(info: dict) -> Optional[float]:
    """A method's own render time: ``info["seconds"]`` (a number or ``{"total": ...}``)
    or ``info["time_s"]``."""
    s = info.get("seconds", info.get("time_s"))
    if isinstance(s, dict):
        s = s.get("total")
    return float(s) if isinstance(s, (int, float)) else None


# --- the bench ----------------------------------------------------------------------------
class Bench:
    """A bench run over :class:`BenchConfig` (see the module docstring for its stages)."""

    def __init__(self, cfg: BenchConfig):
        self.cfg = cfg
        self.out = Path(cfg.out)
        self.store = ResultStore(self.out, resume=cfg.resume)
        self.clock = Clock()
        self.versions = library_versions()
        self.commit = git_commit()
        self.refs: dict[tuple[str, str], tuple] = {}   # (scene, method) -> (img, std, row)
        self.unavailable: dict[tuple[str, str], str] = {}
        self._devices: dict[str, str] = {}
        self._lock = threading.Lock()
        self._pending: list = []
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="bench-score") \
            if cfg.async_scoring else None

    # -- paths
    def image_dir(self, scene: str) -> Path:
        return self.out / "images" / scene

    def _device(self, backend: str) -> str:
        if backend not in self._devices:
            self._devices[backend] = device_name(backend)
        return self._devices[backend]

    def _base_row(self, case: SceneCase, method: str, backend: str, settings: dict,
                  role: str) -> dict:
        return {"key": row_key(case.name, method, backend, settings, case.scene_hash),
                "scene": case.name, "method": method, "backend": backend,
                "settings": dict(settings), "settings_str": settings_str(settings),
                "role": role, "scene_hash": case.scene_hash,
                "width": case.scene.camera.width, "height": case.scene.camera.height,
                "volume": "x".join(str(s) for s in reversed(case.medium.sigma_t.shape))
                if case.medium is not None else "",
                "device": self._device(backend), "versions": self.versions,
                "git_commit": self.commit, "preset": self.cfg.preset,
                "timestamp": time.strftime("%Y-%m-%dT%H:%M:%S")}

    def _file_stem(self, method, backend, settings) -> str:
        s = settings_str(settings).replace(";", "_").replace("=", "")
        return f"{method}__{backend}__{s}".replace("/", "-").replace("-_", "_")

    def _save(self, case: SceneCase, stem: str, image, row: dict, std=None) -> None:
        if not self.cfg.images:
            return
        with self.clock.measure("images"):
            d = self.image_dir(case.name)
            exposure = self.exposure(case)
            row["image"] = str(save_png(d / f"{stem}.png", image, exposure).relative_to(self.out))
            row["npy"] = str(save_npy(d / f"{stem}.npy", image.astype(np.float32))
                             .relative_to(self.out))
            if std is not None:
                save_npy(d / f"{stem}.std.npy", std.astype(np.float32))

    def exposure(self, case: SceneCase) -> float:
        ref = self.refs.get((case.name, "pathtrace")) or self.refs.get((case.name, "raymarch_single"))
        return bm.exposure_for(ref[0]) if ref else 1.0

    # -- stage 1b: media
    def prepare(self, case: SceneCase) -> None:
        if case.medium is not None or case.medium_error:
            return
        try:
            with self.clock.measure("render"):
                med = prepare_medium(case.scene)
                if self.cfg.volume_max and case.scene.volume.path is not None:
                    med = downsample_medium(med, self.cfg.volume_max)
                    case.notes.append("file volume box-filtered to "
                                      f"{'x'.join(map(str, reversed(med.sigma_t.shape)))}")
            case.medium = med
        except Exception as exc:  # noqa: BLE001 - every row of the scene says why
            case.medium_error = f"prepare_medium: {type(exc).__name__}: {exc}"

    # -- stage 3
    def reference(self, case: SceneCase, method: str, pbar=None) -> None:
        """Render (or reload) ground truth ``method`` for ``case``; stored as a row."""
        if (case.name, method) in self.refs:
            return
        spp = self.cfg.ref_spp if method == "pathtrace" else 1
        settings = {"spp": spp} if method == "pathtrace" else {}
        if method == "pathtrace" and self.cfg.ref_max_depth:
            settings["max_depth"] = int(self.cfg.ref_max_depth)
        row = self._base_row(case, method, REFERENCE_BACKEND, settings, "reference")
        stem = f"ref_{method}"
        npy = self.image_dir(case.name) / f"{stem}.npy"
        old = self.store.get(row["key"])
        if self.store.done(row["key"]) and npy.exists():
            img = np.load(npy)
            std_p = npy.with_name(f"{stem}.std.npy")
            std = np.load(std_p) if std_p.exists() else None
            self.refs[(case.name, method)] = (img, std, old)
            return
        if pbar is not None:
            pbar.set_postfix_str(f"{case.name} {method} {REFERENCE_BACKEND} (reference)")
        if case.medium_error:
            row.update(status="skipped", reason=case.medium_error)
            self._add(row)
            return
        try:
            t = time.perf_counter()
            with self.clock.measure("render"):
                img, std, info = reference_render(case.scene, case.medium, method, spp,
                                                  self.cfg.ref_max_depth, self.out / "cache")
            wall = time.perf_counter() - t
            if not np.all(np.isfinite(img)):
                raise FloatingPointError(f"{method} reference has non-finite pixels")
        except Exception as exc:  # noqa: BLE001
            row.update(status="skipped" if isinstance(exc, UNAVAILABLE) else "failed",
                       reason=f"{type(exc).__name__}: {exc}")
            self._add(row)
            return
        cached = info.get("cache") == "hit" or bool(info.get("cached"))
        secs = _seconds_from_info(info) or wall
        row.update(status="ok", reason="", time_median=secs, time_min=secs, time_max=secs,
                   time_std=0.0, repeats=1, compile_s=wall, wall_s=wall, cached=cached,
                   spp=int(info.get("spp", spp)) if method == "pathtrace" else None,
                   device=self._readable_device(info.get("device"), row["device"]))
        if method == "pathtrace" and not cached:
            self._time_per_spp(case, row)
        if cached and old and old.get("time_median"):
            row.update({k: old[k] for k in ("time_median", "time_min", "time_max",
                                            "time_per_spp", "compile_s") if k in old})
        self.refs[(case.name, method)] = (img, std, row)
        self._save(case, stem, img, row, std)
        row["noise_rel_l2"] = bm.noise_rel_l2(img, std)
        self._add(row)
        self._score_reference(case)

    def _time_per_spp(self, case: SceneCase, row: dict) -> None:
        """Time the path tracer again at :data:`TIMING_SPP` samples, now compiled,
        so that its time per sample (for the time-to-error table) leaves
        compilation out; ``time_median`` becomes that rate times ``spp``."""
        spp = int(row.get("spp") or 0)
        k = min(TIMING_SPP, spp)
        if k < 2:
            return
        try:
            t = time.perf_counter()
            with self.clock.measure("render"):
                _, _, info = reference_render(case.scene, case.medium, "pathtrace", k,
                                              self.cfg.ref_max_depth, self.out / "cache",
                                              refresh=True)
            secs = _seconds_from_info(info) or (time.perf_counter() - t)
        except Exception:  # noqa: BLE001 - keep the first call's time
            return
        per = secs / k
        row.update(time_per_spp=per, time_median=per * spp, time_min=per * spp,
                   time_max=per * spp, timing_spp=k)

    def _score_reference(self, case: SceneCase) -> None:
        """Score ``raymarch_single`` against ``pathtrace`` (the multiple-scattering gap)."""
        rm = self.refs.get((case.name, "raymarch_single"))
        if rm is None or (case.name, "pathtrace") not in self.refs or rm[2] is None \
                or rm[2].get("pt_rel_l2") is not None:
            return
        self.score(case, "raymarch_single", rm[0], rm[2])
        self._add(rm[2])

    def _readable_device(self, dev, default: str, backend: str = "warp") -> str:
        """A device name for a method's ``info["device"]`` (``cpu``, ``cuda:0``, ...)."""
        if not isinstance(dev, str) or not dev:
            return default
        if dev == "cpu":
            return cpu_name()
        if dev.startswith("cuda"):
            return self._device("torch-cuda" if backend.startswith("torch") else "warp-cuda")
        return dev

    # -- scoring
    def score(self, case: SceneCase, method: str, image, row: dict) -> None:
        """Metrics against the primary reference (``ref_*``) and pathtrace (``pt_*``)."""
        with self.clock.measure("metrics"):
            primary = PRIMARY_REFERENCE.get(method, "pathtrace")
            row["ref_name"] = primary
            exposure = self.exposure(case)
            for prefix, ref_method in (("ref_", primary), ("pt_", "pathtrace")):
                ref = self.refs.get((case.name, ref_method))
                if ref is None or ref[0].shape != image.shape:
                    continue
                row.update(bm.all_metrics(ref[0], image, exposure=exposure, std_error=ref[1],
                                          prefix=prefix))

    # -- stage 4
    def execute(self, case: SceneCase, run: Run, pbar=None) -> None:
        settings = run.settings_dict
        row = self._base_row(case, run.method, run.backend, settings, run.role)
        if self.store.done(row["key"]):
            return
        if pbar is not None:
            pbar.set_postfix_str(f"{case.name} {run.method} {run.backend}")
        if not _on_gpu(run):
            self.drain()  # no scoring thread competes with a CPU timing
        reason = case.medium_error or self.unavailable.get((run.method, run.backend))
        if reason is None and run.role != "peer":
            reason = backend_unavailable(run.backend) or _unsupported(run)
        if reason:
            row.update(status="skipped", reason=reason)
            self._add(row)
            return
        try:
            if run.role == "peer":
                image, timing, extra = self._run_peer(case, run)
            else:
                image, timing, extra = self._run_method(case, run)
        except Exception as exc:  # noqa: BLE001 - recorded, the bench goes on
            unavailable = isinstance(exc, UNAVAILABLE)
            if unavailable:
                self.unavailable[(run.method, run.backend)] = f"{type(exc).__name__}: {exc}"
            row.update(status="skipped" if unavailable else "failed",
                       reason=f"{type(exc).__name__}: {exc}",
                       traceback=traceback.format_exc(limit=4) if not unavailable else "")
            self._add(row)
            return
        row.update(status="ok", reason="", **timing, **extra)
        stem = self._file_stem(run.method, run.backend, settings)

        def finish():
            try:
                self.score(case, run.method, image, row)
                self._save(case, stem, image, row)
            except Exception as exc:  # noqa: BLE001 - a row that cannot be scored says why
                row.update(status="failed", reason=f"scoring: {type(exc).__name__}: {exc}")
            self._add(row)

        if self._pool is not None and _on_gpu(run):
            self._pending.append(self._pool.submit(finish))  # overlaps the next GPU run
        else:
            finish()

    def _add(self, row: dict, write: bool = True) -> None:
        """Store a row (the scoring thread and the main thread share the store)."""
        with self._lock, self.clock.measure("store"):
            self.store.add(row, write=write)

    def drain(self) -> None:
        """Wait for rows still being scored (before a CPU timing, and at the end)."""
        while self._pending:
            self._pending.pop(0).result()

    def _run_method(self, case: SceneCase, run: Run):
        scene = case.scene.with_render(**run.render_settings)
        kw = {}
        if run.role == "full_features":
            from volgi.features import full_features
            kw["features"] = full_features()

        def call():
            return vm.render(scene, run.method, run.backend, medium=case.medium, **kw)

        with self.clock.measure("render"):
            result, compile_s, times, own = time_render(call, self.cfg.repeat, run.backend,
                                                        _info_seconds)
        image = np.asarray(result.image, dtype=np.float32)
        if image.shape != (scene.camera.height, scene.camera.width, 3):
            raise ValueError(f"{run.method} returned an image of shape {image.shape}")
        if not np.all(np.isfinite(image)):
            raise FloatingPointError(f"{run.method} on {run.backend} produced non-finite pixels")
        feats = result.features
        extra = {"features": feats.describe() if feats is not None else "",
                 "features_key": feats.key() if feats is not None else "",
                 "device": self._readable_device(result.info.get("device"),
                                                 self._device(run.backend), run.backend)}
        return image, _timing_fields(compile_s, times, own), extra

    def _run_peer(self, case: SceneCase, run: Run):
        if run.method == "vtk":
            from bench.peers.vtk_peer import render_vtk

            def call():
                return render_vtk(case.scene, case.medium)
        elif run.method == "mitsuba":
            from bench.peers.mitsuba_peer import render_mitsuba
            gpu = backend_unavailable("warp-cuda") is None
            variant = "cuda_ad_rgb" if gpu else "scalar_rgb"
            depth = int(self.cfg.ref_max_depth or case.scene.render.max_depth)
            spp = int(self.cfg.ref_spp if gpu else min(self.cfg.ref_spp, MITSUBA_CPU_SPP))

            def call():
                return render_mitsuba(case.scene, case.medium, spp=spp,
                                      max_depth=depth, seed=case.scene.render.seed,
                                      variant=variant)
        else:
            raise NotImplementedError(f"no peer named {run.method!r}")
        with self.clock.measure("render"):
            out, compile_s, times, own = time_render(call, self.cfg.repeat, "numpy",
                                                     lambda r: float(r[1]))
        image = np.asarray(out[0], dtype=np.float32)
        if not np.all(np.isfinite(image)):
            raise FloatingPointError(f"peer {run.method} produced non-finite pixels")
        timing = _timing_fields(compile_s, own or times, [])
        timing["wall_median"] = float(np.median(times))
        notes = out[2] if len(out) > 2 else ""
        if run.method == "mitsuba":
            try:
                from bench.peers.mitsuba_peer import unmapped_features
                notes = [f"variant {variant}, {spp} spp"] + list(unmapped_features(case.scene,
                                                                                   case.medium))
            except ImportError:
                pass
        if isinstance(notes, (list, tuple)):
            notes = "; ".join(map(str, notes))
        return image, timing, {"notes": str(notes), "features": "peer"}

    # -- stage 5
    def fill_missing_scores(self) -> None:
        """Score rows that ran before a reference existed (from their saved NPY)."""
        for row in self.store.ok_rows():
            if row.get("role") == "reference" or row.get("pt_rel_l2") is not None:
                continue
            npy = row.get("npy")
            if not npy or not (self.out / npy).exists():
                continue
            if (row["scene"], "pathtrace") not in self.refs and \
                    (row["scene"], PRIMARY_REFERENCE.get(row["method"], "pathtrace")) not in self.refs:
                continue
            case = self.cases.get(row["scene"])
            if case is None:
                continue
            self.score(case, row["method"], np.load(self.out / npy), row)
            self._add(row, write=False)
        self.store.write()

    def run(self) -> dict:
        """Run every stage; returns the timing summary (also stored in ``meta``)."""
        from tqdm import tqdm

        cfg = self.cfg
        if cfg.threads:
            import torch
            torch.set_num_threads(int(cfg.threads))
        cases = load_scenes(cfg)
        self.cases = {c.name: c for c in cases}
        runs = build_runs(cases, cfg)
        ref_methods = []
        for m in list(cfg.methods) + list(cfg.peers):
            p = PRIMARY_REFERENCE.get(m, "pathtrace")
            if p not in ref_methods:
                ref_methods.append(p)
        if "pathtrace" not in ref_methods:
            ref_methods.append("pathtrace")
        ref_methods.sort(key=lambda m: (m != "raymarch_single", m))
        total = len(runs) + len(cases) * len(ref_methods)
        self.store.update_meta(config=_config_meta(cfg), versions=self.versions,
                               git_commit=self.commit, cpu=cpu_name(),
                               scenes={c.name: {"hash": c.scene_hash,
                                                "width": c.scene.camera.width,
                                                "height": c.scene.camera.height}
                                       for c in cases})
        with tqdm(total=total, desc="bench", unit="run", disable=not cfg.progress,
                  dynamic_ncols=True, file=sys.stderr) as pbar:
            for case in cases:
                self.drain()
                self.prepare(case)
                for m in ref_methods:
                    self.reference(case, m, pbar)
                    pbar.update(1)
                for run in (r for r in runs if r.scene == case.name):
                    self.execute(case, run, pbar)
                    pbar.update(1)
        self.drain()
        if self._pool is not None:
            self._pool.shutdown()
        self.fill_missing_scores()
        for case in cases:
            self.store.meta.setdefault("scenes", {}).setdefault(case.name, {})["notes"] = case.notes
            self.store.meta["scenes"][case.name]["exposure"] = self.exposure(case)
        rows = [r for r in self.store.all_rows() if r.get("scene") in self.cases]
        if cfg.plots:
            from . import contact, plots
            with self.clock.measure("plots"):
                for case in cases:
                    srows = [r for r in rows if r["scene"] == case.name]
                    contact.contact_sheet(self.out, case.name, srows, self.exposure(case))
                    plots.error_vs_time(self.out, case.name, srows)
                    plots.error_vs_slices(self.out, case.name, srows)
        history = list(self.store.meta.get("timing_history", []))
        summary = self.clock.summary()
        self.store.update_meta(timing=summary, timing_history=history + [summary])
        with self.clock.measure("report"):
            from .report import write_report
            write_report(self.out, rows, self.store.meta)
            self.store.write()
        summary = self.clock.summary()
        self.store.update_meta(timing=summary, timing_history=history + [summary])
        self.store.write()
        return summary


def _unsupported(run: Run) -> Optional[str]:
    """Why the registry cannot run ``run.method`` on ``run.backend`` (None: it can)."""
    if run.method not in vm.METHODS:
        return f"unknown method {run.method!r}"
    try:
        backend = vm.resolve_backend(run.backend)
    except vm.MethodError as exc:
        return str(exc)
    if backend not in vm.METHODS[run.method].backends:
        return f"method {run.method} does not run on {run.backend}"
    return None


def _on_gpu(run: Run) -> bool:
    """Whether ``run`` renders on a GPU backend (peers count as CPU work)."""
    if run.role == "peer":
        return False
    try:
        return vm.resolve_backend(run.backend) in GPU_BACKENDS
    except vm.MethodError:
        return False


def _config_meta(cfg: BenchConfig) -> dict:
    out = {}
    for f in dataclasses.fields(cfg):
        v = getattr(cfg, f.name)
        if f.name == "scenes":
            v = [getattr(s, "name", str(s)) for s in v]
        elif isinstance(v, Path):
            v = str(v)
        elif isinstance(v, dict):
            v = {k: list(x) if isinstance(x, tuple) else x for k, x in v.items()}
        elif isinstance(v, tuple):
            v = list(v)
        out[f.name] = v
    return out


def run_bench(cfg: BenchConfig) -> dict:
    """Run the bench described by ``cfg``; returns its timing summary.

    The summary holds ``total_s``, ``render_s`` (inside renderers),
    ``overhead_s`` and ``overhead_pct`` (everything else) and per-bucket times.
    """
    return Bench(cfg).run()
