"""The pilot planner's rows and its transfer fit (issue 29; :mod:`volgi.pilots`).

``python -m bench.planner_pilots --measure`` renders every plan of
:func:`volgi.error_budget.settings_grid` at each pilot size of
:func:`volgi.pilots.level_sides` on the calibration and built-in scenes
(the scenes and sizes of ``bench/results/planner/rows.json``, whose full-size
errors and times it is paired with), each against a pilot truth traced to a
floor of :data:`TRAIN_FLOOR` (at most :data:`volgi.pilot_truth.TRUTH_MAX_SPP`
samples), and writes ``pilot_rows.json``.

``--fit`` fits :mod:`volgi.pilot_transfer`'s model per method on the
``calib-train`` rows (``log e_full ~ 1 + log e_pilot + log ratio``, both
errors debiased by their truth's floor, rows either side does not resolve
left out), its sigma from leave-one-scene-out residuals, and validates it on
the held-out groups (the share of full-size errors inside the stated 80%
interval); it writes ``volgi/data/pilot_transfer.toml`` and ``transfer.json``.
``--evaluate`` (:mod:`bench.planner_pilots_eval`) runs the planner itself.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

import measure  # noqa: F401  (registers the backends)
from volgi.error_budget import planned_methods, settings_grid
from volgi.imageio import write_text_atomic
from volgi.pilot_transfer import TRANSFER_FILE
from volgi.pilot_truth import TruthPool
from volgi.pilots import (PILOT_SEED, PILOT_SIDES, level_sides, pilot_error, pilot_size,
                          transfer_input)
from volgi.render import resident_renderer
from volgi.transfer_functions import prepare_medium

from .calibration_sets import resolve_groups

OUT = Path("bench/results/planner_pilots")
FULL_ROWS = Path("bench/results/planner/rows.json")
GROUPS = "calib-train,calib-test,builtin"
TRAIN_GROUP = "calib-train"
TRAIN_FLOOR = 0.01
#: a full-size error within this factor of its reference's floor is not resolved
RESOLVED = 1.5
RIDGE = 1e-3
#: full-size errors the coefficients are fitted on, and those the sigma is taken from
FIT_RANGE = (0.003, 2.0)
SIGMA_RANGE = (0.01, 0.5)
MIN_SIGMA_ROWS = 12
BACKEND = "warp-cpu"


def _frame(rd, scene, method: str, settings: tuple, size: tuple):
    sc = scene.with_camera(width=size[0], height=size[1]).with_render(**dict(settings))
    kw = {"seed": PILOT_SEED} if "spp" in dict(settings) else {}
    t0 = time.perf_counter()
    r = rd.render(method, scene=sc, **kw)
    return r.image, time.perf_counter() - t0 - r.info.get("resident_build_seconds", 0.0)


def scene_rows(group: str, scene, medium, methods, log) -> list[dict]:
    """Every plan of ``methods`` at every pilot size of ``scene``."""
    methods = methods or planned_methods()
    rd = resident_renderer(scene, medium, BACKEND)
    pool = TruthPool(rd, scene)
    rows = []
    for side in level_sides(scene):
        size = pilot_size(scene, side)
        truth = pool.truth(size, TRAIN_FLOOR)
        for m in methods:
            for s in settings_grid(m):
                img, sec = _frame(rd, scene, m, s, size)
                measured, e_hat, sd_log = pilot_error(truth, img)
                rows.append({"group": group, "scene": scene.name, "method": m,
                             "settings": dict(s), "side": list(size),
                             "full": [scene.camera.width, scene.camera.height],
                             "measured": measured, "e_hat": e_hat, "sd_log": sd_log,
                             "truth_floor": truth.floor, "truth_spp": truth.spp,
                             "seconds": sec})
        log(f"  {group}/{scene.name} at {size[0]}x{size[1]}: truth {truth.spp} spp, floor "
            f"{truth.floor:.4f}, {truth.seconds:.1f} s")
    return rows


def measure_rows(groups: str, out: Path, methods=None, log=print) -> list[dict]:
    methods = methods or planned_methods()
    rows, t0 = [], time.perf_counter()
    for group, scenes in resolve_groups(groups):
        for sc in scenes:
            rows += scene_rows(group, sc, prepare_medium(sc), methods, log)
            _write(out / "pilot_rows.json", {"seconds": time.perf_counter() - t0, "rows": rows})
    log(f"{len(rows)} pilot rows -> {out / 'pilot_rows.json'} ({time.perf_counter() - t0:.0f} s)")
    return rows


def _write(path: Path, doc: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, json.dumps(doc, indent=1, default=float))


def _key(r: dict) -> tuple:
    return (r["scene"], r["method"], tuple(sorted(r["settings"].items())))


def full_table(path: Path = FULL_ROWS) -> dict:
    """(scene, method, settings) -> the full-size error row."""
    rows = json.loads(path.read_text())["rows"]
    return {_key(r): r for r in rows if r["kind"] == "error"}


def debiased(e: float, floor: float) -> float:
    return math.sqrt(max(e * e - floor * floor, 0.0))


def paired(pilots: list[dict], full: dict) -> list[dict]:
    """Pilot rows with their full-size error (debiased), resolved ones only."""
    out = []
    for r in pilots:
        f = full.get(_key(r))
        if f is None or f["rel_l2"] <= RESOLVED * f["floor"] or r["e_hat"] <= 0:
            continue
        ratio = max(r["full"]) / max(r["side"])
        out.append({**r, "e_full": debiased(f["rel_l2"], f["floor"]), "ratio": ratio,
                    "full_raw": f["rel_l2"], "full_floor": f["floor"],
                    "full_seconds": f["seconds"]})
    return out


def _input(r: dict) -> tuple[float, float]:
    """The transfer's input of a pilot row (:func:`volgi.pilots.transfer_input`)."""
    return transfer_input(r["method"], r["settings"], r["truth_floor"], r["truth_spp"],
                          r["e_hat"], r["sd_log"])


def _design(rows: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    X = np.array([[1.0, _input(r)[0], math.log(r["ratio"])] for r in rows])
    y = np.array([math.log(max(r["e_full"], 1e-4)) for r in rows])
    return X, y


def _solve(X, y):
    reg = RIDGE * np.eye(X.shape[1])
    reg[0, 0] = 0.0
    return np.linalg.solve(X.T @ X + reg, X.T @ y)


def loso_residuals(rs: list[dict]) -> np.ndarray:
    """Each row's residual under the fit that left its scene out."""
    X, y = _design(rs)
    scenes = np.array([r["scene"] for r in rs])
    out = y - X @ _solve(X, y)
    for s in sorted(set(scenes)):
        held = scenes == s
        if not held.all():
            out[held] = y[held] - X[held] @ _solve(X[~held], y[~held])
    return out


def fit_transfer(rows: list[dict]) -> dict:
    """method -> {coef, sigma, sigma_by_side, rows}: coefficients on the rows
    whose full-size error lies in :data:`FIT_RANGE`; sigma per pilot side from
    the leave-one-scene-out residuals of the rows in :data:`SIGMA_RANGE` (the
    errors budgets are asked in: a path tracer at 4 spp, error 2, spreads far
    more, and would widen every decision's interval)."""
    by = defaultdict(list)
    for r in rows:
        if FIT_RANGE[0] <= r["e_full"] <= FIT_RANGE[1]:
            by[r["method"]].append(r)
    out = {}
    for m, rs in sorted(by.items()):
        X, y = _design(rs)
        res = loso_residuals(rs)
        near = np.array([SIGMA_RANGE[0] <= r["e_full"] <= SIGMA_RANGE[1] for r in rs])
        side = np.array([max(r["side"]) for r in rs])
        by_side = {}
        for sd in sorted(set(side.tolist())):
            k = near & (side == sd)
            if k.sum() >= MIN_SIGMA_ROWS:
                by_side[str(sd)] = float(np.sqrt(np.mean(res[k] ** 2)))
        pick = near if near.sum() >= MIN_SIGMA_ROWS else np.ones(len(rs), bool)
        out[m] = {"coef": _solve(X, y).tolist(), "sigma": float(np.sqrt(np.mean(res[pick] ** 2))),
                  "sigma_by_side": by_side, "rows": len(rs), "sigma_rows": int(near.sum())}
    return out


def validate(rows: list[dict], fit: dict, z: float = 1.2816) -> dict:
    """Per group: the share of resolved full-size errors inside the stated 80% interval
    (transfer sigma and the pilot's own sd), and the median |log residual|."""
    out = defaultdict(lambda: {"n": 0, "inside": 0, "abs_log": []})
    for r in rows:
        t = fit.get(r["method"])
        if t is None:
            continue
        a, b, c = t["coef"]
        log_e, sd_log = _input(r)
        mu = a + b * log_e + c * math.log(r["ratio"])
        s = math.hypot(t["sigma_by_side"].get(str(max(r["side"])), t["sigma"]), b * sd_log)
        res = math.log(max(r["e_full"], 1e-4)) - mu
        g = out[r["group"]]
        g["n"] += 1
        g["inside"] += abs(res) <= z * s
        g["abs_log"].append(abs(res))
    return {g: {"n": v["n"], "inside_80": v["inside"] / max(v["n"], 1),
                "median_abs_log": float(np.median(v["abs_log"])) if v["abs_log"] else None}
            for g, v in out.items()}


def transfer_toml(fit: dict, fitted: str) -> str:
    lines = [f"fitted = {json.dumps(fitted)}", ""]
    for m, t in fit.items():
        lines += [f"[transfer.{m}]", "coef = [" + ", ".join(f"{x:.6g}" for x in t["coef"]) + "]",
                  f"sigma = {t['sigma']:.6g}", f"rows = {t['rows']}"]
        lines += ["sigma_by_side = {" + ", ".join(f'"{k}" = {v:.6g}' for k, v in
                                                   t["sigma_by_side"].items()) + "}", ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.planner_pilots",
                                 description="pilot rows, transfer fit and evaluation of the "
                                             "pilot planner (issue 29)")
    ap.add_argument("--measure", action="store_true", help="render the pilot rows")
    ap.add_argument("--groups", default=GROUPS)
    ap.add_argument("--fit", action="store_true", help="fit and validate the transfer")
    ap.add_argument("--evaluate", action="store_true", help="run the planner on held-out scenes")
    ap.add_argument("--blobs", action="store_true", help="the three new blob scenes at 64x64")
    ap.add_argument("--report", action="store_true", help="write report.md from the results")
    ap.add_argument("--scenes", type=int, help="at most this many scenes per held-out group")
    ap.add_argument("--rows", help="full-size error rows measured since (bench.planner_rows -o "
                                   "PATH): they replace rows.json's of the same plan in the "
                                   "evaluation")
    ap.add_argument("--no-check", action="store_true",
                    help="plan without the full-size check (volgi.pilot_check)")
    ap.add_argument("-o", "--out", default=str(OUT))
    args = ap.parse_args(argv)
    out = Path(args.out)
    if args.measure:
        measure_rows(args.groups, out)
    if args.fit:
        pilots = json.loads((out / "pilot_rows.json").read_text())["rows"]
        rows = paired(pilots, full_table())
        fit = fit_transfer([r for r in rows if r["group"] == TRAIN_GROUP])
        val = validate(rows, fit)
        fitted = (f"python -m bench.planner_pilots --fit: {TRAIN_GROUP} pilot rows at sides "
                  f"{PILOT_SIDES} paired with {FULL_ROWS}")
        write_text_atomic(Path("volgi/data") / TRANSFER_FILE, transfer_toml(fit, fitted))
        _write(out / "transfer.json", {"fit": fit, "validation": val})
        for m, t in fit.items():
            print(f"{m:20s} coef {np.round(t['coef'], 3)} sigma {t['sigma']:.3f} ({t['rows']} rows)")
        print(json.dumps(val, indent=1))
    if args.evaluate or args.blobs:
        from .planner_pilots_eval import evaluate_blobs, evaluate_held_out
        if args.evaluate:
            evaluate_held_out(out, args.scenes, fresh=args.rows, check=not args.no_check)
        if args.blobs:
            evaluate_blobs(out, check=not args.no_check)
    if args.report or args.evaluate or args.blobs:
        from .planner_pilots_eval import report
        print(report(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
