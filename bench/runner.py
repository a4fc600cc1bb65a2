"""The bench's run matrix: scene x method x setting x backend, timed, scored, resumable.

Stages, in the order :meth:`Bench.run` runs them:

1. ``load_scenes``: built-in names or TOML paths, with the preset's overrides
   (image size, volume resolution, fixed render keys) and a hash of the result
   (:mod:`bench.cases`).
2. ``build_runs``: the matrix, with sweep keys that do not apply to a
   method/backend dropped and duplicate runs merged (:mod:`bench.matrix`).
3. per scene, ``reference``: ``raymarch_single`` and ``pathtrace`` (through
   :func:`measure.reference_cache.reference_image`), kept as rows.
4. per run, ``execute``: a warm-up call (its time is the compile/first-call
   time; it renders at a second seed, for the temporal-stability column of
   :mod:`bench.stability`), then ``repeat`` timed calls, CUDA synchronised
   (:mod:`measure.timing`); the image is checked finite, scored against its
   primary reference and ``pathtrace`` (:mod:`bench.scoring`, with the
   reference's noise floor) and saved (PNG + NPY). The rival rows (the path
   tracers at a few spp, :data:`bench.presets.RIVALS`) run like the modes, the
   denoiser inside the timed call. A peer is run through its
   :data:`bench.peers.PEERS` entry.
5. ``finish``: missing scores filled in, contact sheets (per scene and one of
   every scene, ``contact_sheet.png``), plots, ``report.md``.

Every row is written to the :class:`~bench.store.ResultStore` as soon as it is
finished (:mod:`bench.recorder`); a rerun into the same folder skips rows
already done. Every row records where it ran (:mod:`measure.environment`).

:class:`Bench` looks ``prepare_medium``, ``reference_render``,
``backend_unavailable`` and :data:`GPU_BACKENDS` up in this module, so a test
can replace them here (``bench.cases.resolve_scene`` for the scenes).
"""
from __future__ import annotations

import sys
import traceback
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Optional

import numpy as np

from volgi import render as vm
from volgi.features import full_features
from volgi.registry import BACKENDS, forget_light_state

from . import contact, plots
from .cases import (downsample_medium, load_scenes, prepare_medium, reference_progress,
                    reference_render)
from .config import BenchConfig, Run, SceneCase
from measure.environment import backend_unavailable, cpu_name, cuda_present, run_record
from .matrix import build_runs, build_seconds, reference_methods, unsupported
from measure.metrics import noise_rel_l2
from .peers import PEERS, peer_unavailable
from .presets import REFERENCE_BACKEND
from .recorder import Recorder, checked_image
from .report import write_report
from .scoring import Scorer, floor_flags
from .stability import frame_seeds, method_note, reference_stability, stability_fields
from measure.timing import WallClock, info_seconds, own_medians, seconds_from_info, time_render, \
    timing_fields

#: Exceptions that mean "this method/backend is not available here" (row skipped,
#: the remaining settings of the same method/backend are skipped at once).
UNAVAILABLE = (ImportError, NotImplementedError, vm.MethodError)
#: Samples per pixel of the second, compiled, path-tracer call that measures its
#: time per sample.
TIMING_SPP = 32
#: Backends whose rows are scored on worker threads while the next GPU run goes
#: on (CPU timings never share the CPU with scoring or image writing: both
#: queues are drained first). With the ``torch-cuda`` metrics engine every row
#: is scored on the main thread, in milliseconds, while the GPU waits.
GPU_BACKENDS = tuple(n for n, b in BACKENDS.items() if b.device == "cuda")


class Bench:
    """A bench run over :class:`BenchConfig` (see the module docstring for its stages)."""

    def __init__(self, cfg: BenchConfig):
        self.cfg = cfg
        self.out = Path(cfg.out)
        self.rec = Recorder(cfg)
        self.store = self.rec.store
        self.clock = self.rec.clock
        self.scorer = Scorer(self.clock, cfg.metrics_engine)
        self.cases: dict[str, SceneCase] = {}
        self.unavailable: dict[tuple[str, str], str] = {}
        self._pending: list = []
        self._upcoming: list = []                  # cases whose references may go ahead
        self._ahead: dict[tuple[str, str], float] = {}   # (scene, method) -> its render's wall
        # the GPU engine scores on the main thread, between GPU renders: on a worker
        # its kernels would share the GPU with the next timed render
        self._pool = ThreadPoolExecutor(max_workers=max(int(cfg.score_workers), 1),
                                        thread_name_prefix="bench-score") \
            if cfg.async_scoring and not self.scorer.on_gpu else None

    def exposure(self, case: SceneCase) -> float:
        return self.scorer.exposure(case.name)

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
        if self.scorer.has(case.name, method):
            return
        spp = self.cfg.ref_spp if method == "pathtrace" else 1
        settings = {"spp": spp} if method == "pathtrace" else {}
        if method == "pathtrace" and self.cfg.ref_error:   # converged: its cap and target
            settings = {"max_spp": spp, "target_noise": float(self.cfg.ref_error)}
        if method == "pathtrace" and self.cfg.ref_max_depth:
            settings["max_depth"] = int(self.cfg.ref_max_depth)
        row = self.rec.base_row(case, method, REFERENCE_BACKEND, settings, "reference")
        if self._reload_reference(case, method, row):
            self._score_reference(case)  # a run stopped before scoring it left it unscored
            return
        if pbar is not None:
            pbar.set_postfix_str(f"{case.name} {method} {REFERENCE_BACKEND} (reference)")
        if case.medium_error:
            row.update(status="skipped", reason=case.medium_error)
            self.rec.add(row)
            return
        ahead = self._ahead.pop((case.name, method), None)
        beside_start = self.scorer.starting or ahead is not None   # then timed again, alone
        try:
            (img, std, info), wall = self._render_reference(case, method, pbar)
            if not np.all(np.isfinite(img)):
                raise FloatingPointError(f"{method} reference has non-finite pixels")
        except Exception as exc:  # noqa: BLE001
            row.update(status="skipped" if isinstance(exc, UNAVAILABLE) else "failed",
                       reason=f"{type(exc).__name__}: {exc}")
            self.rec.add(row)
            return
        self._render_ahead()
        self.scorer.wait_engine()
        if ahead is not None:     # rendered in this run, its image read back from the cache now
            info, wall = {k: v for k, v in info.items() if k not in ("cache", "cached")}, ahead
        self._reference_row(case, method, row, info, spp, wall, beside_start)
        self.scorer.refs[(case.name, method)] = (img, std, row)
        self.rec.save(case, f"ref_{method}", img, row, self.exposure(case), std)
        row["noise_rel_l2"] = noise_rel_l2(img, std)
        row.update(reference_stability(method, row["noise_rel_l2"]))
        if method == "pathtrace":
            floor_flags(row, row["noise_rel_l2"])
        self.rec.add(row)
        self._score_reference(case)

    def _render_reference(self, case: SceneCase, method: str, pbar=None):
        """``((image, std, info), wall)`` of ground truth ``method`` through the
        reference cache; a path tracer converges to the stated floor
        (``cfg.ref_error``), its progress on the bar."""
        spp = self.cfg.ref_spp if method == "pathtrace" else 1
        kw = dict(ref_error=self.cfg.ref_error, progress=reference_progress(case.name, pbar)) \
            if method == "pathtrace" and self.cfg.ref_error else {}
        with self.clock.measure("render"):
            return WallClock()(lambda: reference_render(
                case.scene, case.medium, method, spp, self.cfg.ref_max_depth,
                self.out / "cache", **kw))

    def _render_ahead(self) -> None:
        """While the metrics engine starts, the path-traced references of the
        scenes to come, into the reference cache (their rows are made in turn,
        each timed again alone): the start then runs beside renders the run
        needs anyway instead of holding up the first timed one."""
        while self.scorer.starting and self._upcoming:
            case = self._upcoming.pop(0)
            self.prepare(case)
            done = self.rec.image_dir(case.name) / "ref_pathtrace.npy"
            if case.medium_error or self.scorer.has(case.name, "pathtrace") or done.exists():
                continue
            try:
                _, wall = self._render_reference(case, "pathtrace")
            except Exception:  # noqa: BLE001 - its own turn renders it again and says why
                continue
            self._ahead[(case.name, "pathtrace")] = wall

    def _reload_reference(self, case: SceneCase, method: str, row: dict) -> bool:
        """A reference a resumed run already has: its images read back."""
        npy = self.rec.image_dir(case.name) / f"ref_{method}.npy"
        if not (self.store.done(row["key"]) and npy.exists()):
            return False
        std_p = npy.with_name(f"ref_{method}.std.npy")
        std = np.load(std_p) if std_p.exists() else None
        self.scorer.refs[(case.name, method)] = (np.load(npy), std, self.store.get(row["key"]))
        return True

    def _reference_row(self, case: SceneCase, method: str, row: dict, info: dict, spp: int,
                       wall: float, retime: bool = False) -> None:
        """The timing fields of a reference row (a cache hit keeps the first
        render's; ``retime``: a path-traced one rendered beside the metrics
        engine's start is timed again, alone, by :meth:`_time_per_spp`)."""
        old = self.store.get(row["key"])
        cached = info.get("cache") == "hit" or bool(info.get("cached"))
        secs = seconds_from_info(info) or wall
        row.update(status="ok", reason="", time_median=secs, time_min=secs, time_max=secs,
                   time_std=0.0, repeats=1, compile_s=wall, wall_s=wall, cached=cached,
                   spp=int(info.get("spp", spp)) if method == "pathtrace" else None,
                   device=self.rec.readable_device(info.get("device"), row["device"]))
        if method == "pathtrace" and info.get("time_per_spp") and not (retime and not cached):
            per, n = float(info["time_per_spp"]), row["spp"]
            row.update(time_per_spp=per, time_median=per * n, time_min=per * n, time_max=per * n,
                       target_noise=info.get("target_noise"))
        elif method == "pathtrace" and not cached:
            if info.get("target_noise") is not None:
                row["target_noise"] = info["target_noise"]
            self._time_per_spp(case, row)
        if cached and old and old.get("time_median"):
            row.update({k: old[k] for k in ("time_median", "time_min", "time_max",
                                            "time_per_spp", "compile_s") if k in old})

    def _time_per_spp(self, case: SceneCase, row: dict) -> None:
        """Time the path tracer again at :data:`TIMING_SPP` samples, now compiled,
        so that its time per sample (for the time-to-error table) leaves
        compilation out; ``time_median`` becomes that rate times ``spp``."""
        spp = int(row.get("spp") or 0)
        k = min(TIMING_SPP, spp)
        if k < 2:
            return
        try:
            with self.clock.measure("render"):
                (_, _, info), wall = WallClock()(lambda: reference_render(
                    case.scene, case.medium, "pathtrace", k, self.cfg.ref_max_depth,
                    self.out / "cache", refresh=True))
            secs = seconds_from_info(info) or wall
        except Exception:  # noqa: BLE001 - keep the first call's time
            return
        per = secs / k
        row.update(time_per_spp=per, time_median=per * spp, time_min=per * spp,
                   time_max=per * spp, timing_spp=k)

    def _score_reference(self, case: SceneCase) -> None:
        """Score ``raymarch_single`` against ``pathtrace`` (the multiple-scattering gap)."""
        rm = self.scorer.get(case.name, "raymarch_single")
        if rm is None or not self.scorer.has(case.name, "pathtrace") or rm[2] is None \
                or rm[2].get("pt_rel_l2") is not None:
            return
        self.scorer.score(case.name, "raymarch_single", rm[0], rm[2])
        self.rec.add(rm[2])

    # -- stage 4
    def execute(self, case: SceneCase, run: Run, pbar=None) -> None:
        settings = run.settings_dict
        row = self.rec.base_row(case, run.method, run.backend, settings, run.role)
        if self.store.done(row["key"]):
            return
        row["noise_floor"] = self.scorer.noise_floor(case.name)
        self.scorer.wait_engine()       # no timed render beside the engine's start
        if pbar is not None:
            pbar.set_postfix_str(f"{case.name} {run.method} {run.backend}")
        if not _on_gpu(run):
            self.drain()  # no scoring thread competes with a CPU timing
        reason = case.medium_error or self.unavailable.get((run.method, run.backend))
        if reason is None:
            reason = peer_unavailable(run.method) if run.role == "peer" else \
                backend_unavailable(run.backend) or unsupported(run)
        if reason:
            row.update(status="skipped", reason=reason)
            self.rec.add(row)
            return
        try:
            render = self._run_peer if run.role == "peer" else self._run_method
            image, timing, extra = render(case, run)
        except Exception as exc:  # noqa: BLE001 - recorded, the bench goes on
            unavailable = isinstance(exc, UNAVAILABLE)
            if unavailable:
                self.unavailable[(run.method, run.backend)] = f"{type(exc).__name__}: {exc}"
            row.update(status="skipped" if unavailable else "failed",
                       reason=f"{type(exc).__name__}: {exc}",
                       traceback=traceback.format_exc(limit=4) if not unavailable else "")
            self.rec.add(row)
            return
        row.update(status="ok", reason="", **timing, **extra)
        # written on the writer thread while the row is scored
        truth = self.scorer.get(case.name, "pathtrace")
        self.rec.save(case, self.rec.file_stem(run.method, run.backend, settings), image, row,
                      self.exposure(case), truth=None if truth is None else truth[0])

        def finish():
            try:
                self.scorer.score(case.name, run.method, image, row)
            except Exception as exc:  # noqa: BLE001 - a row that cannot be scored says why
                row.update(status="failed", reason=f"scoring: {type(exc).__name__}: {exc}")
            self.rec.add(row)

        if self._pool is not None and _on_gpu(run):
            self._pending.append(self._pool.submit(finish))  # overlaps the next GPU run
        else:
            finish()

    def close(self) -> None:
        """Stop: the row being scored is finished, queued ones are dropped (a
        rerun renders them), the writer's queue is written, then the store, and
        the folder let go."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
        try:
            self.rec.flush()  # rows finished before the stop, with their images
        finally:
            self.store.close()

    def drain(self) -> None:
        """Wait for rows still being scored and for the writer (before a CPU
        timing, and at the end); the wait is the ``wait`` bucket of the clock."""
        with self.clock.measure("wait"):
            while self._pending:
                self._pending.pop(0).result()
            self.rec.flush()

    def _run_method(self, case: SceneCase, run: Run):
        """Warm-up at the second frame seed, timed calls at the first; returns
        ``(image, timing fields, extra fields)`` (stability and own times in extra)."""
        scene = case.scene.with_render(**run.render_settings)
        seed, other = frame_seeds(case.scene.render.seed)
        frames = {s: scene.with_render(seed=s) for s in (seed, other)}
        kw = {"features": full_features()} if run.role == "full_features" else {}
        infos: list[dict] = []
        # a method that keeps its light between frames is timed on frames of a new light
        kept = vm.METHODS[run.method].light_state if run.method in vm.METHODS else False

        def call(s=seed, fresh=kept):
            if fresh:
                forget_light_state()
            return vm.render(frames[s], run.method, run.backend, medium=case.medium, **kw)

        def own_seconds(result):
            infos.append(result.info)
            return info_seconds(result)

        with self.clock.measure("render"):
            t = time_render(call, self.cfg.repeat, run.backend, own_seconds,
                            self.cfg.max_repeat_s, first=lambda: call(other))
            result = t.result if infos else call()  # no timed call: a frame at the first seed
        image = checked_image(result.image, scene, run)
        warm = checked_image(t.first_result.image, scene, run)
        feats = result.features
        extra = {"features": feats.describe() if feats is not None else "",
                 "features_key": feats.key() if feats is not None else "",
                 "device": self.rec.readable_device(result.info.get("device"),
                                                    self.rec.device(run.backend), run.backend),
                 "seed": seed, **own_medians(infos),
                 **({"spp": int(result.info["spp"])} if run.role == "rival"
                    and "spp" in result.info else {}),
                 **stability_fields(warm, image, (seed, other),
                                    method_note(run.method, scene.render))}
        if kept:   # ... and once reusing it: a camera move under the same light
            extra["time_reuse"] = time_render(lambda: call(fresh=False), 0, run.backend).times[0]
        extra["time_build"] = build_seconds(case, run, t.first_result)
        return image, timing_fields(t.first_s, t.times, t.own), extra

    def _run_peer(self, case: SceneCase, run: Run):
        """A peer's render through its registry entry, timed like a method; its
        own time (setup and render, no Python start-up) is the row's time."""
        render = PEERS[run.method].load()
        kw = {"spp": int(self.cfg.ref_spp),
              "max_depth": int(self.cfg.ref_max_depth or case.scene.render.max_depth),
              "gpu": cuda_present()}

        def call():
            return render(case.scene, case.medium, **kw)

        with self.clock.measure("render"):
            # the peer's backend is no registry backend: nothing to synchronise
            t = time_render(call, self.cfg.repeat, run.backend, lambda r: float(r[1]),
                            self.cfg.max_repeat_s)
        out = t.result
        image = np.asarray(out[0], dtype=np.float32)
        if not np.all(np.isfinite(image)):
            raise FloatingPointError(f"peer {run.method} produced non-finite pixels")
        timing = timing_fields(t.first_s, t.own or t.times, [])
        timing["wall_median"] = float(np.median(t.times))
        notes = "; ".join(map(str, out[2]))
        stable = stability_fields(np.asarray(t.first_result[0], dtype=np.float32), image, None,
                                  "same inputs (a peer takes no seed)")
        if len(out) > 3:           # its scene's load, apart from the frame
            stable["time_build"] = float(out[3])
        return image, timing, {"notes": notes, "features": "peer", **stable}

    # -- stage 5
    def fill_missing_scores(self) -> None:
        """Score rows that ran before a reference existed (from their saved NPY)."""
        for row in self.store.ok_rows():
            if row.get("role") == "reference" or row.get("pt_rel_l2") is not None:
                continue
            npy = row.get("npy")
            if not npy or not (self.out / npy).exists() or not self.scorer.can_score(row):
                continue
            if row["scene"] not in self.cases:
                continue
            self.scorer.score(row["scene"], row["method"], np.load(self.out / npy), row)
            self.rec.add(row, write=False)
        self.rec.flush()
        self.store.write()

    def finish(self, cases: list[SceneCase]) -> dict:
        """Scene notes, contact sheets, plots and the report; returns the timing summary."""
        for case in cases:
            self.store.meta.setdefault("scenes", {}).setdefault(case.name, {})["notes"] = case.notes
            self.store.meta["scenes"][case.name]["exposure"] = self.exposure(case)
        rows = [r for r in self.store.all_rows() if r.get("scene") in self.cases]
        if self.cfg.plots:
            with self.clock.measure("plots"):
                sheets = {}
                for case in cases:
                    srows = [r for r in rows if r["scene"] == case.name]
                    sheets[case.name] = (srows, self.exposure(case))
                    contact.contact_sheet(self.out, case.name, srows, self.exposure(case))
                    plots.error_vs_time(self.out, case.name, srows)
                    plots.error_vs_slices(self.out, case.name, srows)
                contact.summary_sheet(self.out, sheets, self.out / "contact_sheet.png",
                                      preset=self.cfg.preset)
        history = list(self.store.meta.get("timing_history", []))
        self.rec.record_timing(history)  # the report quotes it
        with self.clock.measure("report"):
            write_report(self.out, rows, self.store.meta)
            self.store.write()
        summary = self.rec.record_timing(history)  # again, with the report's own time
        self.store.write()
        return summary

    def run(self) -> dict:
        """Run every stage; returns the timing summary (also stored in ``meta``).
        However it ends (an exception, a signal as :class:`~bench.locking.BenchInterrupted`),
        the store is written and the folder let go (:meth:`close`)."""
        try:
            return self._run()
        finally:
            self.close()

    def _run(self) -> dict:
        from tqdm import tqdm

        cfg = self.cfg
        if cfg.threads:
            import torch
            torch.set_num_threads(int(cfg.threads))
        cases = load_scenes(cfg)
        self.cases = {c.name: c for c in cases}
        runs = build_runs(cases, cfg)
        ref_methods = reference_methods(list(cfg.methods) + list(cfg.peers))
        # the same environment block as every study's record (bench.study)
        environment = {**run_record("bench.cli", sys.argv[1:]), "command": cfg.command}
        self.store.update_meta(environment=environment, config=cfg.as_meta(),
                               versions=self.rec.versions,
                               git_commit=self.rec.commit, cpu=cpu_name(),
                               scenes={**self.store.meta.get("scenes", {}),  # earlier runs' too
                                       **{c.name: {"hash": c.scene_hash,
                                                "width": c.scene.camera.width,
                                                "height": c.scene.camera.height}
                                          for c in cases}})
        self.scorer.start_engine()
        if "pathtrace" in ref_methods and self.scorer.starting:
            self._upcoming = list(cases[1:])
        with tqdm(total=len(runs) + len(cases) * len(ref_methods), desc="bench", unit="run",
                  disable=not cfg.progress, dynamic_ncols=True, file=sys.stderr) as pbar:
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
        return self.finish(cases)


def _on_gpu(run: Run) -> bool:
    """Whether ``run`` renders on a GPU backend (peers count as CPU work)."""
    if run.role == "peer":
        return False
    try:
        return vm.resolve_backend(run.backend) in GPU_BACKENDS
    except vm.MethodError:
        return False


def run_bench(cfg: BenchConfig) -> dict:
    """Run the bench described by ``cfg``; returns its timing summary.

    The summary holds ``total_s``, ``render_s`` (inside renderers),
    ``overhead_s`` and ``overhead_pct`` (everything else) and per-bucket times.
    """
    return Bench(cfg).run()
