"""The planner on scenes it was never fitted on: does the chosen plan meet the
budget, and what does it cost against the oracle?

For every held-out scene (the ``calib-test`` set and the built-in scenes) and
every budget of :data:`BUDGETS`, :func:`volgi.error_budget.choose` picks a plan
from the scene's statistics alone (``warp-cpu``, the backend the rows were
measured on). The measured rows then say

- whether it met the budget (its measured relative L2 to the path tracer);
- the *oracle*: the cheapest plan whose measured error meets the budget (found
  by rendering all); the cost ratio is the chosen plan's measured time over the
  oracle's;
- for pairs no plan meets, whether the planner said so.

Written to ``report.md``, ``eval.json`` and the predicted-against-measured plot
(one point per held-out scene, method and setting).
"""
from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import numpy as np

from volgi.error_budget import Z_UPPER, Plan, choose, load_model, predict_plan
from volgi.imageio import write_text_atomic

from .contact import pyplot, save_figure
from .planner_rows import stats_of

BUDGETS = (0.02, 0.05, 0.1, 0.2)
HELD_OUT = ("calib-test", "builtin")
BACKEND = "warp-cpu"
PLOT = "planner_pred_vs_measured.png"


def _key(method: str, settings: dict) -> tuple:
    return (method, tuple(sorted(settings.items())))


def scene_tables(rows: list[dict], groups=HELD_OUT) -> dict:
    """group -> scene -> {(method, settings): row} of the error rows of ``groups``."""
    out = defaultdict(lambda: defaultdict(dict))
    for r in rows:
        if r["kind"] == "error" and r["group"] in groups:
            out[r["group"]][r["scene"]][_key(r["method"], r["settings"])] = r
    return out


def pair(model, table: dict, budget: float, z_upper: float = Z_UPPER) -> dict:
    """One (scene, budget) pair: the chosen plan and the oracle, both measured."""
    any_row = next(iter(table.values()))
    size = (any_row["width"], any_row["height"], any_row["light_buffer"], any_row["taps"])
    preds = choose(model, stats_of(any_row), size, budget, "cpu", BACKEND, z_upper=z_upper)
    feasible = [r for r in table.values() if r["rel_l2"] <= budget]
    oracle = min(feasible, key=lambda r: r["seconds"]) if feasible else None
    top = preds[0]
    chosen = table.get(_key(top.plan.method, dict(top.plan.settings))) if top.meets else None
    out = {"scene": any_row["scene"], "budget": budget, "declined": not top.meets,
           "below_floor": budget < any_row["floor"],
           "closest": top.plan.label, "predicted": top.error, "predicted_upper": top.error_upper,
           "oracle": None if oracle is None else
           f"{oracle['method']} {oracle['settings']}",
           "oracle_seconds": None if oracle is None else oracle["seconds"]}
    if chosen is not None:
        out.update(chosen=f"{chosen['method']} {chosen['settings']}", measured=chosen["rel_l2"],
                   seconds=chosen["seconds"], met=chosen["rel_l2"] <= budget)
        if oracle is not None:
            out["cost_ratio"] = chosen["seconds"] / oracle["seconds"]
    return out


def summarise(pairs: list[dict]) -> dict:
    feas = [p for p in pairs if p["oracle"] is not None]
    met = [p for p in feas if p.get("met")]
    ratios = [p["cost_ratio"] for p in met if "cost_ratio" in p]
    infeasible = [p for p in pairs if p["oracle"] is None]
    resolved = [p for p in feas if not p["below_floor"]]
    return {"pairs": len(pairs), "feasible": len(feas), "met": len(met),
            "met_fraction": len(met) / len(feas) if feas else float("nan"),
            "resolved": len(resolved),
            "met_resolved": sum(1 for p in resolved if p.get("met")),
            "below_floor": sum(p["below_floor"] for p in pairs),
            "cost_ratio_median": float(np.median(ratios)) if ratios else float("nan"),
            "cost_within_2x": sum(r <= 2.0 for r in ratios) / len(ratios) if ratios else float("nan"),
            "infeasible": len(infeasible),
            "infeasible_declined": sum(p["declined"] for p in infeasible),
            "chosen_but_missed": sum(1 for p in pairs if "met" in p and not p["met"])}


def scatter_points(model, rows: list[dict]) -> list[dict]:
    pts = []
    for r in rows:
        if r["kind"] != "error" or r["group"] not in HELD_OUT:
            continue
        plan = Plan(r["method"], BACKEND, tuple(sorted(r["settings"].items())))
        size = (r["width"], r["height"], r["light_buffer"], r["taps"])
        p = predict_plan(model, stats_of(r), plan, size, "cpu")
        if p is not None:
            pts.append({"method": r["method"], "measured": r["rel_l2"], "predicted": p.error,
                        "lo": p.error_lo, "hi": p.error_hi, "floor": r["floor"],
                        "seconds": r["seconds"], "predicted_seconds": p.ms / 1e3})
    return pts


def plot(points: list[dict], path: Path) -> None:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 6), dpi=110)
    for m in sorted({p["method"] for p in points}):
        ps = [p for p in points if p["method"] == m]
        ax.scatter([p["measured"] for p in ps], [p["predicted"] for p in ps], s=9, label=m,
                   alpha=0.7)
    lo = max(min(min(p["measured"], p["predicted"]) for p in points), 1e-3)
    hi = max(max(p["measured"], p["predicted"]) for p in points)
    ax.plot([lo, hi], [lo, hi], "k-", lw=0.8)
    ax.set(xscale="log", yscale="log", xlabel="measured relative L2 to pathtrace",
           ylabel="predicted relative L2", title="error-budget planner, held-out scenes")
    ax.legend(fontsize=7, ncol=2)
    save_figure(fig, path, bbox_inches="tight")


def interval_coverage(points: list[dict]) -> float:
    return float(np.mean([p["lo"] <= p["measured"] <= p["hi"] for p in points]))


def report(summary: dict, pairs: list[dict], coverage: float, sweep: list[dict]) -> str:
    lines = ["# Error-budget planner on held-out scenes", "",
             "Made by `python -m bench.planner --results bench/results/planner` "
             "(rows: `python -m bench.planner_rows`).", ""]
    for group, s in summary.items():
        lines += [f"## {group}", "", "| budget | feasible pairs | met | met where the reference "
                  "resolves the budget | cost <= 2x oracle | median cost ratio | "
                  "infeasible (declined) |", "|---|---|---|---|---|---|---|"]
        for b, t in s.items():
            lines.append(f"| {b} | {t['feasible']} | {t['met']} ({t['met_fraction']:.0%}) | "
                         f"{t['met_resolved']} of {t['resolved']} | "
                         f"{t['cost_within_2x']:.0%} | {t['cost_ratio_median']:.2f} | "
                         f"{t['infeasible']} ({t['infeasible_declined']}) |")
        lines.append("")
    lines += ["A budget below the reference's own noise floor (its relative standard error, "
              "`measure.metrics.noise_rel_l2`) cannot be resolved: the measured error of a plan "
              "there is mostly the reference's noise.", "",
              f"Measured error inside the predicted 80% interval: {coverage:.0%} of held-out "
              "(scene, method, setting) points.", ""] + sweep_lines(sweep) + ["## Every pair", "",
              "| scene | budget | chosen | measured | oracle | cost ratio |", "|---|---|---|---|---|---|"]
    for p in pairs:
        ch = p.get("chosen") or f"declined (closest {p['closest']})"
        meas = f"{p['measured']:.3f}" if "measured" in p else "-"
        ratio = f"{p['cost_ratio']:.2f}" if "cost_ratio" in p else "-"
        lines.append(f"| {p['scene']} | {p['budget']} | {ch} | {meas} | {p['oracle'] or '-'} | {ratio} |")
    return "\n".join(lines) + "\n"


#: the bounds :func:`z_sweep` tries on the training scenes
Z_SWEEP = (0.0, 0.5, 0.84, 1.28, 1.64)


def z_sweep(model, rows: list[dict]) -> list[dict]:
    """The decision rule's bound on the *training* scenes, where it is chosen:
    for each z, how many feasible budgets the chosen plan met and at what cost."""
    tables = scene_tables(rows, ("calib-train",))["calib-train"]
    out = []
    for z in Z_SWEEP:
        s = summarise([pair(model, t, b, z) for t in tables.values() for b in BUDGETS])
        out.append({"z": z, **s})
    return out


def sweep_lines(sweep: list[dict]) -> list[str]:
    lines = ["## The bound, chosen on the training scenes", "",
             f"`volgi.error_budget.Z_UPPER` = {Z_UPPER}: the most budgets met on calib-train, "
             "ties to the lower cost.", "",
             "| z | met / feasible | cost <= 2x oracle | median cost ratio |", "|---|---|---|---|"]
    lines += [f"| {s['z']} | {s['met']}/{s['feasible']} | {s['cost_within_2x']:.0%} | "
              f"{s['cost_ratio_median']:.2f} |" for s in sweep]
    return lines + [""]


def evaluate(rows: list[dict], model_path: Path, out: Path) -> dict:
    model = load_model(model_path)
    out.mkdir(parents=True, exist_ok=True)
    pairs, summary = [], {}
    for group, scenes in scene_tables(rows).items():
        summary[group] = {}
        for b in BUDGETS:
            ps = [pair(model, t, b) for t in scenes.values()]
            pairs += [{**p, "group": group} for p in ps]
            summary[group][str(b)] = summarise(ps)
        summary[group]["all"] = summarise([p for p in pairs if p["group"] == group])
    points = scatter_points(model, rows)
    cov = interval_coverage(points)
    plot(points, out / PLOT)
    sweep = z_sweep(model, rows)
    doc = {"summary": summary, "interval_coverage": cov, "z_sweep": sweep, "pairs": pairs,
           "points": points}
    write_text_atomic(out / "eval.json", json.dumps(doc, indent=1, default=float))
    write_text_atomic(out / "report.md", report(summary, pairs, cov, sweep))
    for group, s in summary.items():
        a = s["all"]
        print(f"{group}: met {a['met']}/{a['feasible']} feasible pairs ({a['met_fraction']:.0%}), "
              f"cost <= 2x oracle {a['cost_within_2x']:.0%}, median ratio {a['cost_ratio_median']:.2f}; "
              f"infeasible {a['infeasible']} (declined {a['infeasible_declined']})")
    print(f"interval coverage {cov:.0%}; report -> {out / 'report.md'}")
    return doc
