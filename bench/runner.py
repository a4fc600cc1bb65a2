"""The bench's run matrix: scene x method x setting x backend, timed, scored, resumable.

Stages, in the order :func:`run_bench` runs them:

1. ``load_scenes``: built-in names or TOML paths, with the preset's overrides
   (image size, volume resolution, fixed render keys) and a hash of the result
   (:mod:`bench.cases`).
2. ``build_runs``: the matrix, with sweep keys that do not apply to a
   method/backend dropped and duplicate runs merged (:mod:`bench.matrix`).
3. per scene, ``reference``: ``raymarch_single`` and ``pathtrace`` (through
   :func:`volgi.reference_cache.reference_image` when it is there), kept as rows.
4. per run, ``time_render``: a warm-up call (its time is the compile/first-call
   time), then ``repeat`` timed calls, CUDA synchronised (:mod:`bench.timing`);
   the image is checked finite, scored against its primary reference and
   ``pathtrace`` (:mod:`bench.metrics`) and saved (PNG + NPY).
5. ``finish``: missing scores filled in, contact sheets, plots, ``report.md``.

Every row is written to the :class:`~bench.store.ResultStore` as soon as it is
finished; a rerun into the same folder skips rows already done. Every row
records where it ran (:mod:`bench.environment`).

The helpers of stages 1-4 live in those modules and are importable from here
too. :class:`Bench` and :func:`load_scenes` look ``prepare_medium``,
``reference_render``, ``backend_unavailable``, ``_resolve_scene`` and
:data:`GPU_BACKENDS` up in this module, so a test can replace them here.
"""
from __future__ import annotations

import dataclasses
import sys
import threading
import time
import traceback
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np

from volgi import render as vm
from volgi.imageio import save_npy, save_png

from . import metrics as bm
from .cases import (SceneCase, apply_overrides, default_scenes, downsample_medium,  # noqa: F401
                    prepare_medium, reference_render, scene_hash)
from .cases import resolve_scene as _resolve_scene
from .environment import (LIBRARIES, REPO, backend_unavailable, cpu_name,  # noqa: F401
                          device_name, git_commit, library_versions)
from .matrix import (Run, applies, build_runs, coerce_settings, peer_backend,  # noqa: F401
                     sweep_points)
from .presets import PRIMARY_REFERENCE, REFERENCE_BACKEND, Preset
from .store import ResultStore, row_key, settings_str
from .timing import (Clock, info_seconds, seconds_from_info, synchronize,  # noqa: F401
                     time_render, timing_fields)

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
    max_repeat_s: Optional[float] = None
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
        """The preset's fields (``name`` as ``preset``, containers copied), then
        the ``overrides`` that are not None."""
        kw = {f.name: getattr(preset, f.name) for f in dataclasses.fields(preset)
              if f.name != "name"}
        kw.update(scenes=list(preset.scenes), sweep=dict(preset.sweep),
                  fixed=dict(preset.fixed), backend_sweep=dict(preset.backend_sweep),
                  preset=preset.name)
        kw.update({k: v for k, v in overrides.items() if v is not None})
        return cls(out=Path(out), **kw)


# Every preset field but ``name`` is a config field of the same name, so that
# ``from_preset`` carries it over (the two keep their own defaults: a preset's
# are a bench run's, a bare ``BenchConfig``'s run nothing it was not given).
assert {f.name for f in dataclasses.fields(Preset)} - {"name"} <= \
    {f.name for f in dataclasses.fields(BenchConfig)}, "Preset field missing from BenchConfig"


# --- stage 1: scenes (helpers in bench.cases) ------------------------------------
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


# --- the bench ----------------------------------------------------------------------------
class Bench:
    """A bench run over :class:`BenchConfig` (see the module docstring for its stages)."""

    def __init__(self, cfg: BenchConfig):
        self.cfg = cfg
        self.out = Path(cfg.out)
        self.store = ResultStore(self.out, resume=cfg.resume)
        self.clock = Clock()
        self.started = time.strftime("%Y-%m-%dT%H:%M:%S")
        # an earlier invocation that was killed left its times in timing_running
        cut = self.store.meta.pop("timing_running", None)
        if cut:
            self.store.meta["timing_history"] = \
                list(self.store.meta.get("timing_history", [])) + [{**cut, "interrupted": True}]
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
                med = prepare_medium(case.scene, cache_dir=self.out / "cache")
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
        secs = seconds_from_info(info) or wall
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
            secs = seconds_from_info(info) or (time.perf_counter() - t)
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
                if prefix == "pt_" and primary == "pathtrace" and "ref_rel_l2" in row:
                    # the same pair again: copy, do not recompute (CIEDE2000 is the dear part)
                    row.update({"pt_" + k[4:]: v for k, v in list(row.items())
                                if k.startswith("ref_") and k != "ref_name"})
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
        """Store a row (the scoring thread and the main thread share the store).

        The meta's ``timing_running`` follows the clock with every row, so that
        an invocation killed before its end (a device lease running out) still
        leaves its wall, render and overhead times behind for the next one."""
        with self._lock, self.clock.measure("store"):
            self.store.update_meta(timing_running=self._timing_entry())
            self.store.add(row, write=write)

    def _timing_entry(self) -> dict:
        """The clock's summary, with what ran: command, start time, devices."""
        return {**self.clock.summary(), "command": self.cfg.command,
                "started": self.started, "devices": sorted(set(self._devices.values()))}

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
                                                        info_seconds, self.cfg.max_repeat_s)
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
        return image, timing_fields(compile_s, times, own), extra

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
                                                     lambda r: float(r[1]), self.cfg.max_repeat_s)
        image = np.asarray(out[0], dtype=np.float32)
        if not np.all(np.isfinite(image)):
            raise FloatingPointError(f"peer {run.method} produced non-finite pixels")
        timing = timing_fields(compile_s, own or times, [])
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
                               scenes={**self.store.meta.get("scenes", {}),  # earlier runs' too
                                       **{c.name: {"hash": c.scene_hash,
                                                "width": c.scene.camera.width,
                                                "height": c.scene.camera.height}
                                          for c in cases}})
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

        def record_timing() -> dict:  # this invocation's times, finished: no longer "running"
            summary = self._timing_entry()
            self.store.meta.pop("timing_running", None)
            self.store.update_meta(timing=summary, timing_history=history + [summary])
            return summary

        record_timing()  # the report quotes it
        with self.clock.measure("report"):
            from .report import write_report
            write_report(self.out, rows, self.store.meta)
            self.store.write()
        summary = record_timing()  # again, with the report's own time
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
