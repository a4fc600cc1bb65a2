"""The pilot planner (:func:`volgi.pilots.plan_with_pilots`) on scenes the
transfer was never fitted on.

``python -m bench.planner_pilots --evaluate``: for every held-out scene
(``calib-test`` and the built-in scenes, at the sizes of
``bench/results/planner/rows.json``) and every budget of :data:`BUDGETS` the
planner runs as ``volgi plan`` does (pilots, confidence
:data:`volgi.pilots.CONFIDENCE`); the full-size rows of that file then say
whether the chosen plan met the budget and what it cost against the *oracle*,
the cheapest plan whose measured error meets it. A row's cost is a frame of a
new light: the rows were rendered with the light kept between settings, so
the first setting of a light-state method holds its solve, which
:func:`frame_costs` adds to the others; and a cost never falls as the setting
rises (the first frame of a process pays start-up: a later, larger setting
bounds it). Every stated probability is scored against its plan's measured
full-size error (the reliability table).

``--rows PATH``: full-size error rows measured since (``python -m
bench.planner_rows -o PATH --groups calib-test,builtin --no-time --methods
...``), which replace ``rows.json``'s of the same plan: the planner's checks
measure today's images. ``--no-check``: the planner without its full-size
check (:mod:`volgi.pilot_check`), for an A/B on the same rows.

``--blobs``: three new blobs lit from the front, the back and the side at
64x64 (:func:`blob_scene`), every plan rendered at full size against a
converged path tracer (``measure.reference_cache.converged_reference``), for
budgets 0.2 and 0.1.
"""
from __future__ import annotations

import json
import math
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
from skimage.metrics import normalized_root_mse

from measure.environment import git_commit
from measure.reference_cache import converged_reference
from volgi.error_budget import planned_methods, settings_grid
from volgi.imageio import write_text_atomic
from volgi.medium import GridMedium
from volgi.pilot_truth import TRUTH_METHOD
from volgi.pilot_check import SEED as CHECK_SEED
from volgi.pilots import CONFIDENCE, plan_with_pilots
from volgi.registry import METHODS
from volgi.render import Renderer
from volgi.scene import CameraSpec, LightSpec, MediumSpec, PhaseSpec, RenderSpec, Scene, \
    VolumeSpec
from volgi.transfer_functions import prepare_medium

from .calibration_sets import resolve_groups
from .planner_eval import summarise
from .planner_pilots import FULL_ROWS, _key

BUDGETS = (0.2, 0.1, 0.05, 0.02)
HELD_OUT = "calib-test,builtin"
BINS = (0.0, 0.5, 0.7, 0.8, 0.9, 0.95, 1.0001)
#: a full-size frame shorter than this is timed REPEATS times (the median)
REPEAT_BELOW_S = 0.3
REPEATS = 3


def frame_costs(table: dict) -> dict:
    """(method, settings) -> seconds of a frame of a new light (module docstring)."""
    by = defaultdict(list)
    for (m, s), r in table.items():
        by[m].append((s, r["seconds"]))
    out = {}
    for m, rows in by.items():
        order = [s for s in (tuple(sorted(dict(x).items())) for x in settings_grid(m))
                 if s in dict(rows)]
        sec = dict(rows)
        cost = [sec[s] for s in order]
        if METHODS[m].light_state and len(cost) > 1:
            light = max(cost[0] - cost[1], 0.0)
            cost = [cost[0]] + [c + light for c in cost[1:]]
        for i in range(len(cost) - 2, -1, -1):
            cost[i] = min(cost[i], cost[i + 1])
        out.update({(m, s): c for s, c in zip(order, cost)})
    return out


def judge(pp, table: dict, costs: dict, budget: float, floor: float, scene: str) -> dict:
    """One (scene, budget) pair in :func:`bench.planner_eval.summarise`'s terms."""
    feas = [(costs[k], k) for k, r in table.items() if r["rel_l2"] <= budget]
    oracle = min(feas) if feas else None
    top = pp.estimates[0]
    out = {"scene": scene, "budget": budget, "declined": pp.chosen is None,
           "impossible": pp.impossible, "below_floor": budget < floor,
           "closest": top.plan.label, "p": top.p, "predicted": top.error,
           "oracle": None if oracle is None else f"{oracle[1][0]} {dict(oracle[1][1])}",
           "oracle_seconds": None if oracle is None else oracle[0],
           "planning_seconds": pp.seconds, "pilots": pp.pilots, "truth_spp": pp.truth_spp,
           "truth_floor": pp.truth_floor, "message": pp.message,
           "estimates": [[e.plan.method, dict(e.plan.settings), e.p, e.ms]
                         for e in pp.estimates if e.levels], "parts": pp.parts}
    if pp.chosen is not None:
        k = (pp.chosen.plan.method, tuple(sorted(pp.chosen.plan.settings)))
        r = table[k]
        out.update(chosen=pp.chosen.plan.label, measured=r["rel_l2"], seconds=costs[k],
                   predicted_seconds=pp.chosen.ms / 1e3, met=r["rel_l2"] <= budget)
        if oracle is not None:
            out["cost_ratio"] = costs[k] / oracle[0]
    return out


def reliability_points(pp, table: dict, budget: float, scene: str) -> list[dict]:
    pts = []
    for e in pp.estimates:
        k = (e.plan.method, tuple(sorted(e.plan.settings)))
        if e.levels and k in table:
            pts.append({"scene": scene, "budget": budget, "plan": e.plan.label, "p": e.p,
                        "met": table[k]["rel_l2"] <= budget, "measured": table[k]["rel_l2"],
                        "predicted": e.error, "lo": e.error_lo, "hi": e.error_hi})
    return pts


def reliability(points: list[dict]) -> list[dict]:
    out = []
    for lo, hi in zip(BINS[:-1], BINS[1:]):
        ps = [p for p in points if lo <= p["p"] < hi]
        if ps:
            out.append({"stated": f"[{lo:.2f}, {min(hi, 1.0):.2f}{']' if hi > 1 else ')'}",
                        "n": len(ps), "mean_stated": float(np.mean([p["p"] for p in ps])),
                        "met": float(np.mean([p["met"] for p in ps]))})
    hi = [p for p in points if p["p"] >= CONFIDENCE]
    out.append({"stated": f">= {CONFIDENCE}", "n": len(hi),
                "mean_stated": float(np.mean([p["p"] for p in hi])) if hi else math.nan,
                "met": float(np.mean([p["met"] for p in hi])) if hi else math.nan})
    return out


def full_times(out: Path, scene, medium, log=print) -> dict:
    """The scene's full-size frame times with the code as it is now (the median
    of :data:`REPEATS` under :data:`REPEAT_BELOW_S`), kept in ``full_times.json``: the errors of ``rows.json`` stand (the renderers'
    images have not changed since, only their speed: the resident scene and
    the device-side image of 2026-12-24), its times do not."""
    table = kept_table(out / "full_times.json", scene, medium, None, log)
    return {k: r["seconds"] for k, r in table.items()}


def kept_table(path: Path, scene, medium, ref, log=print) -> dict:
    """:func:`full_table_of` of ``scene``, kept in the JSON file ``path`` by
    scene name (measured once; plans the grid gained since are measured and added)."""
    kept = json.loads(path.read_text()) if path.exists() else {}
    have = {(r["method"], tuple(sorted(r["settings"].items()))) for r in kept.get(scene.name, [])}
    missing = grid_keys() - have
    if missing:
        t = full_table_of(scene, medium, ref, log, only=None if not have else missing)
        kept[scene.name] = kept.get(scene.name, []) + [
            {"method": m, "settings": dict(s), **r} for (m, s), r in t.items()]
        path.parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(path, json.dumps(kept, indent=1))
    return {(r["method"], tuple(sorted(r["settings"].items()))): r for r in kept[scene.name]}


def evaluate_held_out(out: Path, max_scenes=None, budgets=BUDGETS, log=print,
                      fresh=None, check: bool = True) -> dict:
    """The module docstring's held-out evaluation; costs from :func:`full_times`;
    ``fresh``: a rows file whose error rows replace those of the same plan."""
    rows = json.loads(FULL_ROWS.read_text())["rows"]
    if fresh:
        rows += json.loads(Path(fresh).read_text())["rows"]      # later rows win below
    tables, floors = defaultdict(dict), {}
    for r in rows:
        if r["kind"] == "error":
            tables[r["scene"]][_key(r)[1:]] = r
            floors[r["scene"]] = r["floor"]
    pairs, points, sweep_tables, sweep_costs = [], [], {}, {}
    t0 = time.perf_counter()
    for group, scenes in resolve_groups(HELD_OUT):
        for sc in scenes[:max_scenes]:
            med = prepare_medium(sc)
            now = full_times(out, sc, med, log)
            table = {k: {**r, "seconds": now[k]} for k, r in tables[sc.name].items()}
            costs = frame_costs(table)
            sweep_tables[sc.name], sweep_costs[sc.name] = table, costs
            for b in budgets:
                pp = plan_with_pilots(sc, med, b, check=check)
                pairs.append({**judge(pp, table, costs, b, floors[sc.name], sc.name),
                              "group": group})
                points += [{**p, "group": group} for p in reliability_points(pp, table, b, sc.name)]
                _log_pair(f"{group}/{sc.name}", b, pairs[-1], pp, "declined", log)
            _save(out, "eval_pilots.json", pairs, points, t0,
                  confidence_sweep(pairs, sweep_tables, sweep_costs))
    return _save(out, "eval_pilots.json", pairs, points, t0,
                 confidence_sweep(pairs, sweep_tables, sweep_costs))


def _log_pair(label: str, budget: float, p: dict, pp, unplanned: str, log=print) -> None:
    log(f"  {label} {budget}: {p.get('chosen') or unplanned} "
        f"{p.get('measured', float('nan')):.3f} (oracle {p['oracle']}, ratio "
        f"{p.get('cost_ratio', float('nan')):.2f}) planned in {pp.seconds:.2f} s")


def _save(out: Path, name: str, pairs: list, points: list, t0: float, sweep=None) -> dict:
    groups = sorted({p["group"] for p in pairs})
    summary = {g: {**{str(b): summarise([p for p in pairs if p["group"] == g and p["budget"] == b])
                      for b in sorted({p["budget"] for p in pairs})},
                   "all": summarise([p for p in pairs if p["group"] == g])} for g in groups}
    doc = {"command": "python -m bench.planner_pilots " + " ".join(sys.argv[1:]),
           "git_commit": git_commit(),
           "summary": summary, "confidence_sweep": sweep, "reliability": reliability(points),
           "reliability_by_group": {g: reliability([p for p in points if p["group"] == g])
                                    for g in groups},
           "planning_seconds_median": float(np.median([p["planning_seconds"] for p in pairs]))
           if pairs else None, "seconds": time.perf_counter() - t0, "pairs": pairs,
           "points": points}
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / name, json.dumps(doc, indent=1, default=float))
    return doc


# ---------------------------------------------------------------- new scenes: blobs

BLOB_LIGHTS = {"front": (0.0, -0.34, -0.94), "back": (0.0, -0.34, 0.94),
               "side": (0.94, -0.34, 0.0)}


def blob_scene(light: str, size: int = 64, n: int = 32, scale: float = 8.0, seed: int = 11):
    """A lumpy ball of smoke (``n^3`` voxels, albedo 0.95, HG g 0.6) seen from
    +z, lit from the front (light travelling with the view), the back or the
    side, 20 degrees from above. Returns ``(scene, medium)``; none of the
    calibration sets holds it."""
    rng = np.random.default_rng(seed)
    z, y, x = np.meshgrid(*(np.linspace(-1, 1, n),) * 3, indexing="ij")
    ball = np.clip(1.0 - (x * x + y * y + z * z), 0.0, 1.0)
    sigma_t = (scale * ball * (0.5 + 0.5 * rng.random(ball.shape))).astype(np.float32)
    albedo = (0.95, 0.95, 0.95)
    medium = GridMedium(sigma_t, (-1.0, -1.0, -1.0), (1.0, 1.0, 1.0), albedo_const=albedo)
    scene = Scene(f"blob_{light}_s{seed}", VolumeSpec("blob"),
                  MediumSpec(density_scale=scale, albedo=albedo, phase=PhaseSpec("hg", g=0.6)),
                  LightSpec(direction=BLOB_LIGHTS[light], irradiance=(3.0, 3.0, 3.0)),
                  CameraSpec(position=(0.0, 0.0, 3.5), width=size, height=size, fov=45.0),
                  RenderSpec(method="shadowed", slices=128, light_buffer=64, taps=4))
    return scene, medium


def grid_keys() -> set:
    """Every (method, settings) of the planner's grid, as table keys."""
    return {(m, tuple(sorted(s))) for m in planned_methods() for s in settings_grid(m)}


def full_table_of(scene, medium, reference, log=print, only=None) -> dict:
    """Every plan rendered at full size: (method, settings) -> {rel_l2, seconds}
    (``seconds`` alone without a ``reference``); light-state methods on a fresh
    light for their first setting, every method's kernels loaded first; a
    stochastic plan at the seed the planner checks it at (that of
    ``bench.planner_rows``' rows). ``only``: these table keys alone (plans
    added to the grid since)."""
    rd = Renderer(scene, "warp-cpu", medium=medium)
    table = {}
    for m in planned_methods():
        rd.forget_light()
        for s in settings_grid(m):
            if only is not None and (m, tuple(sorted(s))) not in only:
                continue
            sc = scene.with_render(**dict(s))
            kw = {"seed": CHECK_SEED} if "spp" in dict(s) else {}
            if s == settings_grid(m)[0] and not METHODS[m].light_state:   # kernels load
                rd.render(m, scene=sc.with_camera(width=8, height=8), **kw)
            t0 = time.perf_counter()
            r = rd.render(m, scene=sc, **kw)
            image = r.image                                 # read back, as a pilot's is
            sec = time.perf_counter() - t0 - r.info.get("resident_build_seconds", 0.0)
            fresh = METHODS[m].light_state and s == settings_grid(m)[0]
            if reference is None and sec < REPEAT_BELOW_S and not fresh:
                again = []
                for _ in range(REPEATS - 1):
                    t0 = time.perf_counter()
                    rd.render(m, scene=sc, **kw).image     # noqa: B018  (read back, as timed)
                    again.append(time.perf_counter() - t0)
                sec = float(np.median([sec] + again))
            table[(m, tuple(sorted(s)))] = {"seconds": sec} if reference is None else {
                "rel_l2": float(normalized_root_mse(reference.image, image)), "seconds": sec}
    log(f"  {scene.name}: {len(table)} full-size plans")
    return table


def blob_table(out: Path, scene, medium, ref, log=print) -> dict:
    """:func:`full_table_of`, kept in ``blob_tables.json`` (by scene name)."""
    return kept_table(out / "blob_tables.json", scene, medium, ref, log)


def evaluate_blobs(out: Path, budgets=(0.2, 0.1), ref_floor: float = 0.02, log=print,
                   check: bool = True) -> dict:
    pairs, points, t0 = [], [], time.perf_counter()
    sweep_tables, sweep_costs = {}, {}
    cache = Path(tempfile.gettempdir()) / "volgi_planner_blobs"
    for light in BLOB_LIGHTS:
        sc, med = blob_scene(light)
        ref = converged_reference(sc, ref_floor, max_spp=65536, medium=med, cache_dir=cache,
                                  max_depth=1024)
        floor = float(ref.info["noise_rel_l2"])
        log(f"  {sc.name}: reference {ref.info['spp']} spp, floor {floor:.4f}")
        now = full_times(out, sc, med, log)
        table = {k: {**r, "seconds": now[k]} for k, r in blob_table(out, sc, med, ref, log).items()}
        costs = frame_costs(table)
        sweep_tables[sc.name], sweep_costs[sc.name] = table, costs
        for b in budgets:
            pp = plan_with_pilots(sc, med, b, check=check)
            pairs.append({**judge(pp, table, costs, b, floor, sc.name), "group": "blobs",
                          "reference_spp": ref.info["spp"]})
            points += [{**p, "group": "blobs"} for p in reliability_points(pp, table, b, sc.name)]
            _log_pair(sc.name, b, pairs[-1], pp, pp.message, log)
        _save(out, "eval_blobs.json", pairs, points, t0,
              confidence_sweep(pairs, sweep_tables, sweep_costs))
    return _save(out, "eval_blobs.json", pairs, points, t0,
                 confidence_sweep(pairs, sweep_tables, sweep_costs))


# ---------------------------------------------------------------- the report

SWEEP = (0.5, 0.7, 0.8, 0.9, 0.95)


def confidence_sweep(pairs: list[dict], tables: dict, costs: dict) -> list[dict]:
    """What another ``--confidence`` would have chosen from the same pilots
    (the pilots do not depend on it): met / feasible and cost within 2x."""
    out = []
    for conf in SWEEP:
        met = feas = within = chosen = 0
        for p in pairs:
            if p["oracle"] is None:
                continue
            feas += 1
            ok = [(ms, m, s) for m, s, pr, ms in p["estimates"] if pr >= conf]
            if not ok:
                continue
            _, m, s = min(ok, key=lambda t: t[0])
            k = (m, tuple(sorted(s.items())))
            row, cost = tables[p["scene"]][k], costs[p["scene"]][k]
            chosen += 1
            if row["rel_l2"] <= p["budget"]:
                met += 1
                within += cost <= 2.0 * p["oracle_seconds"]
        out.append({"confidence": conf, "feasible": feas, "met": met, "chosen": chosen,
                    "within_2x_of_met": within / met if met else math.nan})
    return out

def _summary_row(name: str, s: dict, by_budget: dict) -> str:
    per = ", ".join(f"{t['met']}/{t['feasible']}" for _, t in sorted(by_budget.items(),
                                                                      key=lambda kv: -float(kv[0])))
    return (f"| {name} | {per} | {s['met']}/{s['feasible']} ({s['met_fraction']:.0%}) | "
            f"{s['cost_within_2x']:.0%} | {s['cost_ratio_median']:.2f} | "
            f"{s['infeasible']} ({s['infeasible_declined']}) |")


def report(out: Path) -> str:
    """``report.md`` from ``eval_pilots.json``, ``eval_blobs.json`` and ``transfer.json``."""
    docs = {n: json.loads((out / n).read_text()) for n in ("eval_pilots.json", "eval_blobs.json")
            if (out / n).exists()}
    made = sorted({f"`{d['command']}` at commit {d.get('git_commit', '?')}" for d in docs.values()
                   if "command" in d}) or ["`python -m bench.planner_pilots --measure --fit "
                                           "--evaluate --blobs`"]
    lines = ["# The pilot planner on held-out and new scenes (issue 29)", "",
             f"Made by {'; '.join(made)} (`bench/planner_pilots.py`, "
             f"`bench/planner_pilots_eval.py`), warp-cpu, confidence {CONFIDENCE}.", "",
             "| scenes | budgets (largest first): met / feasible | all feasible | cost <= 2x "
             "oracle | median cost ratio | infeasible (declined) |", "|---|---|---|---|---|---|"]
    pairs, points = [], []
    for doc in docs.values():
        for g, s in doc["summary"].items():
            lines.append(_summary_row(g, s["all"], {b: t for b, t in s.items() if b != "all"}))
        pairs += doc["pairs"]
        points += doc["points"]
    lines += ["", "## Another confidence, the same pilots", "",
              "| scenes | confidence | met / feasible | cost <= 2x oracle (of those met) |",
              "|---|---|---|---|"]
    for name, doc in docs.items():
        for r in doc.get("confidence_sweep") or []:
            lines.append(f"| {'blobs' if 'blobs' in name else 'held-out'} | {r['confidence']} | "
                         f"{r['met']}/{r['feasible']} | {r['within_2x_of_met']:.0%} |")
    lines += ["", "## Reliability: stated P(error <= budget) against met", "",
              "Every pilot-measured plan of every (scene, budget), scored by its measured "
              "full-size error.", "", "| stated | plans | mean stated | met |", "|---|---|---|---|"]
    lines += [f"| {r['stated']} | {r['n']} | {r['mean_stated']:.2f} | {r['met']:.0%} |"
              for r in reliability(points)]
    t = [p["planning_seconds"] for p in pairs]
    if t:
        lines += ["", f"Planning time (this shared 2-core CPU, loaded): median {np.median(t):.2f} s, "
                      f"90th percentile {np.percentile(t, 90):.2f} s, most {max(t):.2f} s over "
                      f"{len(t)} plans.", ""]
    tr = out / "transfer.json"
    if tr.exists():
        doc = json.loads(tr.read_text())
        lines += ["## The transfer from pilot to full size", "",
                  f"For `{TRUTH_METHOD}`, the pilot truth's own estimator, b multiplies the log "
                  "of the truth's noise floor scaled by sqrt(truth spp / spp) "
                  "(`volgi.pilots.transfer_input`), not of its pilot's error.", "",
                  "| method | a | b (log pilot error) | c (log side ratio) | sigma (leave one scene "
                  "out) | rows |", "|---|---|---|---|---|---|"]
        lines += [f"| {m} | {f['coef'][0]:.3f} | {f['coef'][1]:.3f} | {f['coef'][2]:.3f} | "
                  f"{f['sigma']:.3f} | {f['rows']} |" for m, f in doc["fit"].items()]
        lines += ["", "| group | resolved rows | inside the stated 80% interval | median abs log "
                  "residual |", "|---|---|---|---|"]
        lines += [f"| {g} | {v['n']} | {v['inside_80']:.0%} | {v['median_abs_log']:.3f} |"
                  for g, v in doc["validation"].items()]
    lines += ["", "## Misses and declines of feasible budgets", "",
              "| group | scene | budget | chosen | P | predicted | measured | oracle |",
              "|---|---|---|---|---|---|---|---|"]
    for p in pairs:
        if p["oracle"] is not None and not p.get("met"):
            lines.append(f"| {p['group']} | {p['scene']} | {p['budget']} | "
                         f"{p.get('chosen') or 'declined: closest ' + p['closest']} | "
                         f"{p['p']:.2f} | {p['predicted']:.3f} | "
                         f"{p.get('measured', float('nan')):.3f} | {p['oracle']} |")
    text = "\n".join(lines) + "\n"
    write_text_atomic(out / "report.md", text)
    return text
