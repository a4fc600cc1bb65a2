"""Which method for a budget: the answer a bench run opens its reports with.

For every scene and every budget of relative L2 error against the path-traced
truth (:data:`BUDGETS`, 1 / 5 / 10 / 20 %), :func:`recommend` picks the fastest
measured run (a mode, the rival or a peer, any backend, any setting) whose
error is within the budget, where the reference resolves that budget
(:func:`resolved`: its noise floor at most ``budget / NOISE_FLOOR_FACTOR``, so
that an error at the budget stands above the floor a perfect image scores).
:func:`time_to_error` is the report's time-to-error table, by the same rules.

``python -m bench.recommend DIR --check`` checks the recommendations of a bench
folder against an independent reference of :data:`CHECK_FACTOR` (4) times the
samples of the run's own (:func:`check`): each recommended row's saved image,
and a fresh render of the same plan at another seed, are scored against it. It
writes ``DIR/check.json`` and the reports again, which then show the check
beside each recommendation.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np

from measure.metrics import (ERROR_TARGETS, NOISE_FLOOR_FACTOR, noise_rel_l2,
                             pathtrace_time_to_error, rel_l2)
from measure.reference_cache import converged_reference, print_progress
from volgi import render as vm
from volgi.imageio import write_text_atomic
from volgi.registry import forget_light_state

#: The budgets the reports answer (relative L2 against ``pathtrace``).
BUDGETS = ERROR_TARGETS
#: Roles of the rows a recommendation (and the time-to-error table) picks from.
SCORED_ROLES = ("mode", "rival", "peer")
#: Marks an error within NOISE_FLOOR_FACTOR of the reference's noise floor.
FLOOR_MARK = "‡"
#: The check's reference has this many times the samples of the run's own.
CHECK_FACTOR = 4
#: The check's file in a bench folder.
CHECK_FILE = "check.json"
#: Rows that also meet a budget, listed beside the pick (the fastest of each other method).
ALSO = 3
#: The floor that resolves a budget, over the budget (the bench's default is a
#: third of its smallest resolved budget, :data:`bench.presets.REF_ERROR_FACTOR`).
REF_ERROR_FACTOR = 1.0 / 3.0


# --- formatting (the reports' own) -------------------------------------------

def fmt_value(v, spec: str = ".3g", none: str = "–") -> str:
    """A value for a table cell (``–`` for none, ``∞`` for inf)."""
    if v is None or v == "":
        return none
    if isinstance(v, float):
        if math.isinf(v):
            return "∞" if v > 0 else "-∞"
        if math.isnan(v):
            return "nan"
    try:
        return format(v, spec)
    except (TypeError, ValueError):
        return str(v)


def fmt_seconds(v) -> str:
    """Seconds, readable (ms below 1 s)."""
    if not isinstance(v, (int, float)) or not math.isfinite(v):
        return "–"
    return f"{v * 1e3:.3g} ms" if v < 1.0 else f"{v:.3g} s"


def fmt_settings(r: dict) -> str:
    """A row's settings as ``k=v, k=v`` (``-`` for none)."""
    s = r.get("settings_str") or "-"
    return s.replace(";", ", ")


def pct(budget: float) -> str:
    return f"{budget * 100:g} %"


# --- the rules -----------------------------------------------------------------

def resolved(budget: float, floor: Optional[float]) -> bool:
    """Whether a reference of noise floor ``floor`` resolves ``budget``: an
    error at the budget is at least :data:`NOISE_FLOOR_FACTOR` times the floor
    (a perfect image already scores the floor). A reference without a floor
    (deterministic, or none measured) resolves nothing."""
    return isinstance(floor, (int, float)) and math.isfinite(floor) \
        and budget >= NOISE_FLOOR_FACTOR * floor


def scored(rows: list[dict], scene: str) -> list[dict]:
    """The rows of ``scene`` a recommendation may pick: finished, timed, scored
    against ``pathtrace``."""
    return [r for r in rows if r.get("scene") == scene and r.get("status") == "ok"
            and r.get("role") in SCORED_ROLES and isinstance(r.get("pt_rel_l2"), float)
            and math.isfinite(r["pt_rel_l2"]) and isinstance(r.get("time_median"), float)
            and r["time_median"] > 0]


def truth_row(rows: list[dict], scene: str) -> Optional[dict]:
    """The scene's ``pathtrace`` reference row."""
    return next((r for r in rows if r.get("scene") == scene and r["method"] == "pathtrace"
                 and r.get("role") == "reference" and r.get("status") == "ok"), None)


def label(r: dict) -> str:
    return f"{r['method']} (rival)" if r.get("role") == "rival" else r["method"]


@dataclass
class Pick:
    """The answer for one scene and budget.

    ``status`` is ``ok`` (``row`` is the fastest run within the budget),
    ``unresolved`` (the reference's floor is too high to tell), ``not reached``
    (no run is within it; ``closest`` is the least error reached) or ``no
    reference``. ``also``: the fastest run of each other method within it.
    """

    scene: str
    budget: float
    status: str
    floor: Optional[float] = None
    truth: Optional[dict] = None
    row: Optional[dict] = None
    closest: Optional[dict] = None
    also: list = field(default_factory=list)

    @property
    def key(self) -> Optional[str]:
        return self.row["key"] if self.row else None


def recommend(rows: list[dict], budgets=BUDGETS) -> list[Pick]:
    """One :class:`Pick` per scene and budget (scenes sorted, budgets in order)."""
    picks = []
    for scene in sorted({r["scene"] for r in rows if r.get("scene")}):
        pt = truth_row(rows, scene)
        floor = pt.get("noise_rel_l2") if pt is not None else None
        cand = scored(rows, scene)
        closest = min(cand, key=lambda r: r["pt_rel_l2"]) if cand else None
        for b in budgets:
            if pt is None:
                picks.append(Pick(scene, b, "no reference"))
                continue
            if not resolved(b, floor):
                picks.append(Pick(scene, b, "unresolved", floor, pt, closest=closest))
                continue
            hits = sorted((r for r in cand if r["pt_rel_l2"] <= b), key=lambda r: r["time_median"])
            if not hits:
                picks.append(Pick(scene, b, "not reached", floor, pt, closest=closest))
                continue
            also, seen = [], {hits[0]["method"]}
            for r in hits[1:]:
                if r["method"] not in seen and len(also) < ALSO:
                    seen.add(r["method"])
                    also.append(r)
            picks.append(Pick(scene, b, "ok", floor, pt, hits[0], closest, also))
    return picks


def _plan(r: dict) -> str:
    return f"{label(r)} at {fmt_settings(r)} on {r['backend']}"


def pick_cells(p: Pick, checks: Optional[dict] = None) -> list[str]:
    """The cells of a pick in the recommendation table: budget, use, settings,
    time on this device, its error against the truth, also within budget, check."""
    check = (checks or {}).get((p.scene, p.budget))
    if p.status == "ok":
        r = p.row
        mark = f" {FLOOR_MARK}" if r.get("pt_at_noise_floor") else ""
        cells = [pct(p.budget), f"**{label(r)}**", f"{fmt_settings(r)} on {r['backend']}",
                 f"{fmt_seconds(r['time_median'])} ({r.get('device') or r['backend']})",
                 fmt_value(r["pt_rel_l2"]) + mark,
                 "; ".join(f"{_plan(a)} ({fmt_seconds(a['time_median'])})" for a in p.also)
                 or "–"]
    else:
        why = {"unresolved": f"unresolved: the reference's noise floor {fmt_value(p.floor)} is "
                             f"more than 1/{NOISE_FLOOR_FACTOR:g} of {pct(p.budget)}; "
                             + rerun_hint(p),
               "not reached": "not reached by any run",
               "no reference": "no path-traced reference"}[p.status]
        near = f"least error: {fmt_value(p.closest['pt_rel_l2'])}, {_plan(p.closest)} " \
               f"({fmt_seconds(p.closest['time_median'])})" if p.closest else "–"
        cells = [pct(p.budget), why, "–", "–", "–", near]
    if checks is not None:
        cells.append(check_cell(check))
    return cells


def rerun_hint(p: Pick) -> str:
    """The flags that resolve ``p.budget`` (a floor of a third of it), with the
    samples and time the reference would take at its measured rate."""
    target = p.budget * REF_ERROR_FACTOR
    pt = p.truth or {}
    spp, floor, per = pt.get("spp"), p.floor, pt.get("time_per_spp")
    if not (spp and isinstance(floor, (int, float)) and floor > 0):
        return f"rerun with `--ref-error {target:.2g}`"
    need = int(math.ceil(spp * (floor / target) ** 2))
    cap = 1 << max(need - 1, 1).bit_length()          # the next power of two
    when = f", about {fmt_seconds(need * per)} here" if isinstance(per, (int, float)) else ""
    return (f"rerun with `--ref-error {target:.2g} --spp {cap}` (about {need} spp"
            f"{when})")


RECOMMEND_HEADER = ["budget", "use", "settings", "time on this device", "rel L2 vs truth",
                    "also within the budget"]
CHECK_HEADER = f"checked against {CHECK_FACTOR}x the samples"


def check_cell(c: Optional[dict]) -> str:
    if not c:
        return "–"
    verdict = "meets it" if c.get("meets") else "**misses it**"
    return (f"{verdict}: {fmt_value(c.get('error_saved'))} (its image), "
            f"{fmt_value(c.get('error_fresh'))} (rendered again, seed {c.get('fresh_seed')}); "
            f"reference {c.get('check_spp')} spp, floor {fmt_value(c.get('check_noise'))}")


def sentence(picks: list[Pick]) -> str:
    """``for a budget of 1 % / 5 % / ...: use X at ... (Y ms on this device)`` of one scene."""
    parts = []
    for p in picks:
        if p.status == "ok":
            parts.append(f"**{pct(p.budget)}**: use {_plan(p.row)} "
                         f"({fmt_seconds(p.row['time_median'])} on this device)")
        else:
            parts.append(f"**{pct(p.budget)}**: {p.status}")
    return "For a budget of " + " / ".join(pct(p.budget) for p in picks) + ": " \
        + "; ".join(parts) + "."


def by_scene(picks: list[Pick]) -> dict:
    out: dict[str, list[Pick]] = {}
    for p in picks:
        out.setdefault(p.scene, []).append(p)
    return out


def load_checks(out) -> Optional[dict]:
    """``(scene, budget) -> check record`` from ``check.json`` (None when absent)."""
    path = Path(out) / CHECK_FILE
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return {(c["scene"], float(c["budget"])): c for c in data.get("checks", [])}


def intro(rows: list[dict]) -> str:
    """What the recommendation measures against, per scene: the reference and its floor."""
    bits = []
    for scene in sorted({r["scene"] for r in rows if r.get("scene")}):
        pt = truth_row(rows, scene)
        if pt is not None:
            bits.append(f"`{scene}` ({pt.get('width')}x{pt.get('height')}): `pathtrace` at "
                        f"{pt.get('spp')} spp, noise floor {fmt_value(pt.get('noise_rel_l2'))}"
                        + (f" (target {fmt_value(pt.get('target_noise'))})"
                           if pt.get("target_noise") else ""))
    return ("Budgets are relative L2 error against the path-traced truth; each answer is the "
            "fastest measured run within it (median frame time on the device it ran on). A "
            f"budget counts as resolved where it is at least {NOISE_FLOOR_FACTOR:g}x the "
            "reference's noise floor (a perfect image already scores the floor); "
            f"{FLOOR_MARK}: the run's error is within {NOISE_FLOOR_FACTOR:g}x the floor. "
            "References: " + ("; ".join(bits) or "none") + ".")


def recommendation_lines(rows: list[dict], out=None) -> list[str]:
    """The markdown section that opens ``report.md``."""
    from .report import _table   # the report's table writer (report imports this module)

    checks = load_checks(out) if out is not None else None
    lines = ["## Which method for a budget", "", intro(rows), ""]
    header = RECOMMEND_HEADER + ([CHECK_HEADER] if checks is not None else [])
    for scene, picks in by_scene(recommend(rows)).items():
        lines += [f"### {scene}", "", sentence(picks), "",
                  _table(header, [pick_cells(p, checks) for p in picks])]
    return lines


# --- the time-to-error table ---------------------------------------------------

def time_to_error(rows: list[dict]) -> list[list[str]]:
    """Fastest run of each mode, rival and peer reaching each budget (relative L2
    against pathtrace), and what the path tracer needs for the same budget,
    extrapolated from its reference. A budget the reference does not resolve
    (:func:`resolved`) is *unresolved*; a hit within NOISE_FLOOR_FACTOR of the
    floor is marked :data:`FLOOR_MARK`."""
    table = []
    for scene in sorted({r["scene"] for r in rows}):
        pt = truth_row(rows, scene)
        floor = pt.get("noise_rel_l2") if pt is not None else None
        groups: dict[tuple, list] = {}
        for r in scored(rows, scene):
            rank = {"mode": 0, "peer": 1, "rival": 2}[r["role"]]  # the rival beside the truth
            groups.setdefault((rank, label(r)), []).append(r)
        for (_, name), rs in sorted(groups.items()):
            cells = [scene, name]
            for target in BUDGETS:
                hits = [r for r in rs if r["pt_rel_l2"] <= target]
                best = min(hits, key=lambda r: r["time_median"]) if hits else None
                if not resolved(target, floor):
                    cells.append("unresolved (ref noise)")
                elif best is not None:
                    mark = f" {FLOOR_MARK}" if best.get("pt_at_noise_floor") else ""
                    cells.append(f"{fmt_seconds(best['time_median'])} ({best['backend']}, "
                                 f"{fmt_settings(best)}){mark}")
                else:
                    cells.append("not reached")
            least = min(rs, key=lambda r: r["pt_rel_l2"])
            mark = f" {FLOOR_MARK}" if least.get("pt_at_noise_floor") else ""
            cells.append(f"{fmt_value(least['pt_rel_l2'])}{mark} in "
                         f"{fmt_seconds(least.get('time_median'))} ({least['backend']}, "
                         f"{fmt_settings(least)})")
            table.append(cells)
        if pt is not None:
            table.append(_extrapolated(scene, pt))
    return table


TIME_TO_ERROR_HEADER = ["scene", "method"] + [f"≤ {pct(t)}" for t in BUDGETS] \
    + ["least error reached"]


def _extrapolated(scene: str, pt: dict) -> list[str]:
    """The path tracer's time to each budget from its reference's noise (c/sqrt(spp))."""
    cells = [scene, f"pathtrace (extrapolated from {pt.get('spp')} spp)"]
    for target in BUDGETS:
        t = pathtrace_time_to_error(target, pt.get("noise_rel_l2"), pt.get("spp") or 0,
                                    pt.get("time_median") or 0.0)
        spp = (pt.get("spp") or 0) * (pt["noise_rel_l2"] / target) ** 2 \
            if t is not None else None
        if spp is not None and spp < 1.0:  # one sample is the least it can take
            t, spp = t / spp, 1.0
        cells.append(f"{fmt_seconds(t)} ({fmt_value(spp, '.0f')} spp)" if t is not None else "–")
    cells.append(f"{fmt_value(pt.get('noise_rel_l2'))} (own noise) in "
                 f"{fmt_seconds(pt.get('time_median'))}")
    return cells


# --- the check against a reference of more samples -----------------------------

def _config(meta: dict):
    """The run's :class:`~bench.config.BenchConfig` from its stored ``meta``."""
    import dataclasses

    from .config import BenchConfig

    cfg = dict(meta.get("config") or {})
    names = {f.name for f in dataclasses.fields(BenchConfig)}
    kw = {k: (tuple(v) if isinstance(v, list) and k != "scenes" else v)
          for k, v in cfg.items() if k in names}
    return BenchConfig(**kw)


def check(out, factor: int = CHECK_FACTOR, progress: bool = True) -> list[dict]:
    """Check the recommendations of the bench folder ``out`` against a reference
    of ``factor`` times its reference's samples, traced at an independent
    stream of seeds (:func:`measure.reference_cache.converged_reference`,
    ``stream=1``). Each recommended row is scored twice: its saved image, and
    the same plan rendered again at a seed the bench did not use. Writes
    ``out/check.json`` and the reports again; returns the records."""
    from .cases import downsample_medium, load_scenes, prepare_medium
    from .report import write_report
    from .report_html import load_rows
    from .stability import SEED_MODULUS

    out = Path(out)
    meta = json.loads((out / "results.json").read_text(encoding="utf-8")).get("meta", {})
    rows = load_rows(out)
    cfg = _config(meta)
    cases = {c.name: c for c in load_scenes(cfg)}
    picks = [p for p in recommend(rows) if p.status == "ok"]
    records, refs = [], {}
    for p in picks:
        case = cases.get(p.scene)
        pt = truth_row(rows, p.scene)
        if case is None or pt is None or case.scene_hash != pt.get("scene_hash"):
            records.append(dict(scene=p.scene, budget=p.budget, meets=None,
                                note="the scene changed since the run (hash differs)"))
            continue
        if p.scene not in refs:
            medium = prepare_medium(case.scene, cache_dir=out / "cache")
            if cfg.volume_max and case.scene.volume.path is not None:
                medium = downsample_medium(medium, cfg.volume_max)
            n = int(factor) * int(pt["spp"])
            scene = case.scene.with_render(spp=n, **({"max_depth": int(cfg.ref_max_depth)}
                                                     if cfg.ref_max_depth else {}))
            ref = converged_reference(
                scene, None, max_spp=n, medium=medium, stream=1, cache_dir=out / "cache",
                max_depth=int(cfg.ref_max_depth) if cfg.ref_max_depth else None,
                progress=print_progress(f"check {p.scene}: reference") if progress else None)
            refs[p.scene] = (case, medium, ref)
        case, medium, ref = refs[p.scene]
        r = p.row
        saved = np.load(out / r["npy"]) if r.get("npy") and (out / r["npy"]).is_file() else None
        seed = (int(case.scene.render.seed) + 7) % SEED_MODULUS    # the bench uses s .. s + 2
        fresh = None
        if r.get("role") != "peer":
            scene = case.scene.with_render(**(r.get("settings") or {}), seed=seed)
            forget_light_state()     # a frame of a new light, as the bench times it
            fresh = vm.render(scene, r["method"], r["backend"], medium=medium).image
        e_saved = rel_l2(ref.image, saved) if saved is not None else None
        e_fresh = rel_l2(ref.image, fresh) if fresh is not None else None
        errs = [e for e in (e_saved, e_fresh) if e is not None]
        records.append(dict(scene=p.scene, budget=p.budget, method=r["method"],
                            backend=r["backend"], settings=r.get("settings") or {},
                            error_bench=r["pt_rel_l2"], error_saved=e_saved, error_fresh=e_fresh,
                            fresh_seed=seed, ref_spp=pt.get("spp"),
                            ref_noise=pt.get("noise_rel_l2"), check_spp=ref.info.get("spp"),
                            check_noise=noise_rel_l2(ref.image, ref.std_error),
                            meets=bool(errs) and all(e <= p.budget for e in errs)))
    write_text_atomic(out / CHECK_FILE, json.dumps(dict(factor=factor, checks=records),
                                                   indent=1, default=str))
    write_report(out, rows, meta)
    return records


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.recommend",
                                 description="The recommendations of a bench folder; --check "
                                             "checks them against a reference of more samples.")
    ap.add_argument("folder", type=Path)
    ap.add_argument("--check", action="store_true",
                    help=f"check against a reference of --factor x the samples ({CHECK_FACTOR})")
    ap.add_argument("--factor", type=int, default=CHECK_FACTOR)
    args = ap.parse_args(argv)
    from .report_html import load_rows
    if args.check:
        for c in check(args.folder, args.factor):
            print(json.dumps(c, default=str))
    rows = load_rows(args.folder)
    for line in recommendation_lines(rows, args.folder):
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
