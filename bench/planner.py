"""Fit the error-budget planner's coefficients and test them on held-out scenes.

``python -m bench.planner`` reads the measured rows (:mod:`bench.planner_rows`;
``--measure`` renders them first), then

1. fits one error model per method on the ``calib-train`` rows: ordinary least
   squares of ``log rel_l2`` on the features of
   :data:`volgi.error_budget.ERROR_FEATURES` (a small ridge term keeps it
   determined), its residual standard deviation giving the interval;
2. fits one time model per (device class, backend, method): non-negative least
   squares of the frame time on the work counts of
   :func:`volgi.error_budget.time_columns`, in relative terms (each row divided by
   its time), from this CPU's time rows and, for ``cuda``, the committed H100
   ``--full`` bench rows (:data:`CUDA_ROWS`);
3. writes both to ``volgi/data/error_model.toml`` (temporary file, then rename);
4. with ``--results``, tests the shipped model on the held-out groups
   (:mod:`bench.planner_eval`): for budgets 0.02, 0.05, 0.1, 0.2 the chosen plan
   against the oracle (the cheapest measured plan that meets the budget).

Every number is reproducible by::

    python -m bench.planner --measure --results bench/results/planner
"""
from __future__ import annotations

import argparse
import json
import sys
import tomllib
from collections import defaultdict
from pathlib import Path

import numpy as np
from scipy.optimize import nnls

from volgi.error_budget import MODEL_FILE, error_features, time_columns
from volgi.imageio import write_text_atomic
from volgi.registry import METHODS
from volgi.scene_io import load_scene
from volgi.pilot import planning_stats
from volgi.scenes import scene_path
from volgi.transfer_functions import prepare_medium

from .planner_eval import evaluate
from .planner_rows import main as measure
from .planner_rows import stats_dict, stats_of

DEFAULT_ROWS = Path("bench/results/planner/rows.json")
DEFAULT_MODEL = Path("volgi/data") / MODEL_FILE
CUDA_ROWS = Path("bench/results/h100/full/results.json")
#: time rows measured on a GPU by ``python -m bench.planner_rows --time-only``: for a
#: (device, backend, method) they hold, they replace :data:`CUDA_ROWS`' rows (which
#: predate the resident scene)
GPU_TIME_ROWS = Path("bench/results/h100/planner_time_2026-12-25/rows.json")
TRAIN_GROUP = "calib-train"
RIDGE = 1e-3
#: errors below this are the reference's noise, not the method's: floored in the fit
MIN_ERROR = 1e-3


def settings_tuple(settings: dict) -> tuple:
    return tuple(sorted(settings.items()))


def _solve(X: np.ndarray, y: np.ndarray) -> np.ndarray:
    reg = RIDGE * np.eye(X.shape[1])
    reg[0, 0] = 0.0
    return np.linalg.solve(X.T @ X + reg, X.T @ y)


def held_out_sigma(X: np.ndarray, y: np.ndarray, scenes: list) -> float:
    """The spread of log error on scenes a fit has not seen: leave each training
    scene out in turn, predict its rows, and take the RMS of those residuals (an
    in-sample sigma under-covers new scenes)."""
    names = np.array(scenes)
    resid = []
    for name in sorted(set(scenes)):
        out = names == name
        coef = _solve(X[~out], y[~out])
        resid.append(y[out] - X[out] @ coef)
    r = np.concatenate(resid)
    return float(np.sqrt(r @ r / len(r)))


def fit_error(rows: list[dict]) -> dict:
    """One log-linear error model per method from the training rows; its sigma
    from leave-one-scene-out residuals (:func:`held_out_sigma`)."""
    out = {}
    by_method = defaultdict(list)
    for r in rows:
        by_method[r["method"]].append(r)
    for m, rs in by_method.items():
        X = np.array([error_features(stats_of(r), m, settings_tuple(r["settings"])) for r in rs])
        y = np.log(np.maximum([r["rel_l2"] for r in rs], MIN_ERROR))
        coef = _solve(X, y)
        scenes = [r.get("scene", str(i)) for i, r in enumerate(rs)]
        out[m] = {"coef": coef.tolist(), "sigma": held_out_sigma(X, y, scenes),
                  "mean": X.mean(axis=0).tolist(), "lo": X.min(axis=0).tolist(),
                  "hi": X.max(axis=0).tolist(), "rows": len(rs)}
    return out


def _columns(row: dict) -> np.ndarray:
    return time_columns(stats_of(row), row["method"], settings_tuple(row["settings"]),
                        row["width"], row["height"], row["light_buffer"], row["taps"])


def fit_time(rows: list[dict]) -> dict:
    """Non-negative coefficients (seconds per million units) per (device,
    backend, method), fitted to relative time error."""
    groups = defaultdict(list)
    for r in rows:
        groups[(r["device"], r["backend"], r["method"])].append(r)
    out = {}
    for (dev, backend, m), rs in sorted(groups.items()):
        A = np.array([_columns(r) for r in rs])
        t = np.array([r["seconds"] for r in rs])
        coef, _ = nnls(A / t[:, None], np.ones(len(t)))
        rel = np.abs(A @ coef - t) / t
        out.setdefault(dev, {}).setdefault(backend, {})[m] = {
            "coef": coef.tolist(), "median_rel_error": float(np.median(rel)), "rows": len(rs)}
    return out


def _cuda_row(r: dict, stats: dict, scenes: dict) -> dict | None:
    """A committed H100 bench row as a time row (modes and the path tracer's
    reference only, float32 texture sampling, the planned feature set)."""
    s = r.get("settings", {})
    ok = r.get("status") == "ok" and r.get("time_median") and "features" not in s
    if not ok or s.get("precision", "float32") != "float32" or s.get("sampler", "texture") != "texture":
        return None
    if r["method"] not in METHODS or r["backend"] not in ("warp-cuda", "torch-cuda", "warp"):
        return None
    if r["method"] == "pathtrace" and r.get("role") != "reference":
        return None
    if r["method"] != "pathtrace" and r.get("role") != "mode":
        return None
    sc = scenes[r["scene"]]
    keep = {k: v for k, v in s.items() if k in ("slices", "spp")}
    return {"kind": "time", "scene": r["scene"], "method": r["method"], "settings": keep,
            "backend": "warp-cuda" if r["backend"] == "warp" else r["backend"], "device": "cuda",
            "seconds": float(r["time_median"]), "stats": stats[r["scene"]],
            "width": r["width"], "height": r["height"],
            "light_buffer": s.get("light_buffer", sc.render.light_buffer),
            "taps": s.get("taps", sc.render.taps)}


def cuda_rows(path: Path = CUDA_ROWS) -> list[dict]:
    """Time rows from a committed GPU bench (empty where there is none)."""
    if not path.exists():
        return []
    doc = json.loads(path.read_text())
    scenes, stats = {}, {}
    for r in doc["rows"]:
        name = r["scene"]
        if name not in scenes:
            sc = load_scene(scene_path(name)).with_camera(width=r["width"], height=r["height"])
            scenes[name] = sc
            stats[name] = stats_dict(planning_stats(sc, prepare_medium(sc)))
    return [x for x in (_cuda_row(r, stats, scenes) for r in doc["rows"]) if x is not None]


def gpu_time_rows(old: list[dict], path: Path = GPU_TIME_ROWS) -> list[dict]:
    """``old`` GPU time rows with those of ``path`` in place of theirs, per
    (device, backend, method) (``old`` alone where ``path`` does not exist)."""
    if not path.exists():
        return old
    new = [r for r in json.loads(path.read_text())["rows"] if r["kind"] == "time"]
    held = {(r["device"], r["backend"], r["method"]) for r in new}
    return [r for r in old if (r["device"], r["backend"], r["method"]) not in held] + new


def _toml_value(v) -> str:
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, float):
        return repr(float(f"{v:.6g}"))
    return str(v)


def model_toml(error: dict, time: dict, fitted: str) -> str:
    lines = [f"fitted = {_toml_value(fitted)}", ""]
    for m, t in error.items():
        lines += [f"[error.{m}]"] + [f"{k} = {_toml_value(v)}" for k, v in t.items()] + [""]
    for dev, backends in time.items():
        for b, methods in backends.items():
            for m, t in methods.items():
                lines += [f'[time.{dev}."{b}".{m}]']
                lines += [f"{k} = {_toml_value(v)}" for k, v in t.items()] + [""]
    return "\n".join(lines)


def fit_model(rows: list[dict], extra_time: list[dict]) -> tuple[dict, dict]:
    train = [r for r in rows if r["kind"] == "error" and r["group"] == TRAIN_GROUP]
    timed = [r for r in rows if r["kind"] == "time"]
    timed += [r for r in rows if r["kind"] == "error" and r["group"] == TRAIN_GROUP]
    return fit_error(train), fit_time(timed + extra_time)


def refit_time(gpu: Path, device: str, output: Path) -> int:
    """The time models of ``device`` that ``gpu``'s rows hold, fitted anew into
    the model file ``output``; its error models and every other time model are
    kept (they are fitted on other rows, which these do not change)."""
    doc = tomllib.loads(output.read_text())
    new = [r for r in json.loads(gpu.read_text())["rows"]
           if r["kind"] == "time" and r["device"] == device]
    fresh = fit_time(new).get(device, {})
    for backend, methods in fresh.items():
        doc["time"].setdefault(device, {}).setdefault(backend, {}).update(methods)
    fitted = f"{doc['fitted']}; time.{device} refitted on {gpu} (python -m bench.planner " \
             f"--refit-time {device})"
    write_text_atomic(output, model_toml(doc["error"], doc["time"], fitted))
    print(f"time models of {device} ({sum(len(v) for v in fresh.values())}) -> {output}")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.planner",
                                 description="fit and test the error-budget planner")
    ap.add_argument("--rows", default=str(DEFAULT_ROWS))
    ap.add_argument("--measure", action="store_true", help="render the rows first")
    ap.add_argument("-o", "--output", default=str(DEFAULT_MODEL))
    ap.add_argument("--results", help="folder for the held-out test (report.md, JSON, plot)")
    ap.add_argument("--gpu-time-rows", default=str(GPU_TIME_ROWS),
                    help="a GPU's time rows (python -m bench.planner_rows --time-only)")
    ap.add_argument("--refit-time", metavar="DEVICE",
                    help="refit only the time models of this device class (cuda) that "
                         "--gpu-time-rows holds into --output, keeping every other table")
    args = ap.parse_args(argv)
    gpu = Path(args.gpu_time_rows)
    if args.refit_time:
        return refit_time(gpu, args.refit_time, Path(args.output))
    if args.measure:
        measure(["-o", args.rows])
    rows = json.loads(Path(args.rows).read_text())["rows"]
    error, time = fit_model(rows, gpu_time_rows(cuda_rows(), gpu))
    fitted = (f"python -m bench.planner: error models on {TRAIN_GROUP} ({sum(t['rows'] for t in error.values())} "
              f"rows), time models on this CPU's time rows, {gpu if gpu.exists() else 'no'} GPU "
              f"time rows, and {CUDA_ROWS} where those have none")
    write_text_atomic(Path(args.output), model_toml(error, time, fitted))
    print(f"error model -> {args.output}")
    if args.results:
        evaluate(rows, Path(args.output), Path(args.results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
