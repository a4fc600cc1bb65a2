"""Measured rows the error-budget planner (:mod:`volgi.error_budget`) is fitted
and tested on.

Two kinds of row, both written to one JSON file (atomically):

- *error rows*: every plan of :func:`volgi.error_budget.settings_grid` for every
  planned method, rendered on ``warp-cpu`` (the Warp kernels mirror the CPU
  reference to 1e-5, so the error does not depend on the backend) on every scene
  of the calibration sets and the built-in set, scored by relative L2
  (``skimage.metrics.normalized_root_mse``) against the cached converged
  ``pathtrace`` reference, with the reference's own noise floor beside it;
- *time rows*: the same plans on ``numpy`` and ``warp-cpu`` at 32, 64 and 128
  pixels a side on one training scene of each source, the median of
  :data:`REPEATS` timed renders after a warm-up, so the time model sees the
  work grow.

Each row carries the scene's statistics (:func:`volgi.scene_stats.scene_stats`)
and the image size, light buffer and taps the time model's work counts need.
The path tracer's low-spp renders use a seed other than the reference's, so
their noise is independent of it.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

from skimage.metrics import normalized_root_mse

from volgi.error_budget import planned_methods, settings_grid
from volgi.imageio import write_text_atomic
from volgi.registry import BACKENDS, METHODS, forget_light_state
from volgi.render import render
from volgi.scene_io import load_scene
from volgi.pilot import planning_stats
from volgi.scene_stats import SceneStats
from volgi.scenes import scene_path
from volgi.transfer_functions import prepare_medium

from .calibrate import DEFAULT_MAX_DEPTH, DEFAULT_SPP
from .calibration_fit import load_targets
from .calibration_sets import SOURCES, resolve_groups
from measure.timing import benchmark

ERROR_GROUPS = "calib-train,calib-test,builtin"
TIME_SIZES = (32, 64, 128)
TIME_BACKENDS = ("numpy", "warp-cpu")
REPEATS = 3
LONG_S = 1.0
#: the low-spp path tracer's seed: not the reference's (the scene's, 0 here)
PLAN_SEED = 7919


def stats_dict(stats) -> dict:
    return {k: (list(v) if isinstance(v, tuple) else v)
            for k, v in dataclasses.asdict(stats).items()}


def stats_of(row: dict) -> SceneStats:
    """The statistics a row carries, as :class:`volgi.scene_stats.SceneStats`."""
    return SceneStats(**{k: (tuple(v) if isinstance(v, list) else v)
                         for k, v in row["stats"].items()})


def size_of(scene) -> dict:
    return {"width": scene.camera.width, "height": scene.camera.height,
            "light_buffer": scene.render.light_buffer, "taps": scene.render.taps}


def render_plan(scene, medium, method: str, settings: tuple, backend: str):
    sc = scene.with_render(**dict(settings))
    kw = {"seed": PLAN_SEED} if "spp" in dict(settings) else {}
    t0 = time.perf_counter()
    res = render(sc, method, backend, medium=medium, **kw)
    return res.image, time.perf_counter() - t0


def timed_stats(scene, medium) -> tuple[dict, float]:
    planning_stats(scene, medium)           # Warp compiles on the first call
    t0 = time.perf_counter()
    st = planning_stats(scene, medium)
    return stats_dict(st), 1e3 * (time.perf_counter() - t0)


def error_rows(target, methods, log) -> list[dict]:
    sc, med = target.scene, target.medium
    st, stats_ms = timed_stats(sc, med)
    rows = []
    for m in methods:
        for s in settings_grid(m):
            img, sec = render_plan(sc, med, m, s, "warp-cpu")
            rows.append({"kind": "error", "group": target.group, "scene": sc.name, "method": m,
                         "settings": dict(s), "backend": "warp-cpu", "device": "cpu",
                         "rel_l2": float(normalized_root_mse(target.reference, img)),
                         "floor": target.floor, "seconds": sec, "stats": st,
                         "stats_ms": stats_ms, **size_of(sc)})
    log(f"  {target.group}/{sc.name}: {len(rows)} plans")
    return rows


def timed_on(method: str, backend: str) -> bool:
    """Whether the time model gets rows of ``method`` on ``backend``: where it
    runs, and not as a reference twin (:attr:`volgi.registry.MethodInfo.twins`)."""
    info = METHODS[method]
    return backend in info.backends and BACKENDS[backend].family not in info.twins


def seconds_of(sc, med, m, s, b) -> float:
    """The median of :data:`REPEATS` renders after a warm-up, or the warm-up
    alone where it took over :data:`LONG_S` (nothing left to compile by then);
    a method that keeps its light is timed on frames of a new light."""
    fresh = METHODS[m].light_state

    def call():
        if fresh:
            forget_light_state()
        return render_plan(sc, med, m, s, b)

    warm = benchmark(call, 0)
    if warm.first_s > LONG_S:
        return warm.first_s
    return benchmark(call, REPEATS, warmup=0).median_s


def time_rows(scene, methods, log, backends=TIME_BACKENDS, sizes=TIME_SIZES) -> list[dict]:
    rows = []
    for side in sizes:
        sc = scene.with_camera(width=side, height=side).with_render(light_buffer=side)
        med = prepare_medium(sc)
        st = timed_stats(sc, med)[0]
        for b in backends:
            for m in methods:
                if not timed_on(m, b):
                    continue
                for s in settings_grid(m):
                    rows.append({"kind": "time", "scene": sc.name, "method": m,
                                 "settings": dict(s), "backend": b,
                                 "device": BACKENDS[b].device,
                                 "seconds": seconds_of(sc, med, m, s, b), "stats": st,
                                 **size_of(sc)})
        log(f"  time {scene.name} at {side}^2: {len(rows)} rows so far")
    return rows


def builtin_time_rows(methods, log, backends=TIME_BACKENDS, only=None) -> list[dict]:
    """Each built-in scene at its own size (up to 256^2 and 112^3 voxels, far
    above the generated scenes'), each method at one setting of its grid: the
    time model must see the work of real scenes, not only small ones."""
    rows = []
    for group, scenes in resolve_groups("builtin"):
        for sc in (load_scene(scene_path(s.name)) for s in scenes
                   if only is None or s.name in only):
            med = prepare_medium(sc)
            st = timed_stats(sc, med)[0]
            for b in backends:
                for m in methods:
                    if timed_on(m, b):
                        s = settings_grid(m)[1]
                        rows.append({"kind": "time", "scene": f"{sc.name}@own", "method": m,
                                     "settings": dict(s), "backend": b,
                                     "device": BACKENDS[b].device,
                                     "seconds": seconds_of(sc, med, m, s, b), "stats": st,
                                     **size_of(sc)})
            log(f"  time {sc.name} at its own size: {len(rows)} rows so far")
    return rows


def restat(rows: list[dict], stats: dict) -> list[dict]:
    """Kept rows with the statistics just measured for their (scene, width)."""
    return [{**r, "stats": stats.get((r["scene"], r["width"]), r["stats"])} for r in rows]


def time_scenes() -> list:
    """One training scene of each source (the first drawn)."""
    (_, train), = resolve_groups("calib-train")
    out = {}
    for sc in train:
        out.setdefault(next(s for s in SOURCES if f"_{s}_" in sc.name), sc)
    return list(out.values())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.planner_rows", description=__doc__.split("\n\n")[0])
    ap.add_argument("-o", "--output", default="bench/results/planner/rows.json")
    ap.add_argument("--groups", default=ERROR_GROUPS)
    ap.add_argument("--no-time", action="store_true", help="error rows only")
    ap.add_argument("--builtin-time-only", action="store_true",
                    help="measure the built-in scenes' time rows alone and add them to --output")
    ap.add_argument("--methods", help="measure these methods only (comma-separated) and keep "
                                      "the other methods' rows of --output")
    ap.add_argument("--time-only", action="store_true",
                    help="time rows alone, on --time-backends at --time-sizes and the built-ins "
                         "at their own size (a GPU's rows: no references needed)")
    ap.add_argument("--time-backends", default=",".join(TIME_BACKENDS))
    ap.add_argument("--time-sizes", default=",".join(map(str, TIME_SIZES)))
    ap.add_argument("--builtins", help="with --time-only: these built-in scenes only "
                                       "(comma-separated; frog needs pyvista)")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    methods = tuple(args.methods.split(",")) if args.methods else planned_methods()
    out = Path(args.output)
    if args.time_only:
        backends = tuple(args.time_backends.split(","))
        sizes = tuple(int(v) for v in args.time_sizes.split(","))
        rows = [r for sc in time_scenes() for r in time_rows(sc, methods, print, backends, sizes)]
        only = set(args.builtins.split(",")) if args.builtins else None
        rows += builtin_time_rows(methods, print, backends, only)
        return write_rows(out, rows, argv, t0)
    if args.builtin_time_only:
        kept = [r for r in json.loads(out.read_text())["rows"] if not r["scene"].endswith("@own")]
        return write_rows(out, kept + builtin_time_rows(methods, print), argv, t0)
    targets = load_targets(resolve_groups(args.groups), DEFAULT_SPP, DEFAULT_MAX_DEPTH,
                           log=lambda s: None)
    rows = [r for t in targets for r in error_rows(t, methods, print)]
    if not args.no_time:
        rows += [r for sc in time_scenes() for r in time_rows(sc, methods, print)]
        rows += builtin_time_rows(methods, print)
    if args.methods and out.exists():
        kept = [r for r in json.loads(out.read_text())["rows"] if r["method"] not in methods]
        rows = restat(kept, {(r["scene"], r["width"]): r["stats"] for r in rows}) + rows
    return write_rows(out, rows, argv, t0)


def write_rows(out: Path, rows: list[dict], argv, t0: float) -> int:
    doc = {"command": "python -m bench.planner_rows " + " ".join(argv or sys.argv[1:]),
           "reference": {"method": "pathtrace", "spp": DEFAULT_SPP, "max_depth": DEFAULT_MAX_DEPTH},
           "seconds": time.perf_counter() - t0, "rows": rows}
    out.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out, json.dumps(doc, indent=1))
    print(f"{len(rows)} rows -> {out} ({doc['seconds']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
