"""The calibration's error tables: per-group summaries and the Markdown report.

:func:`summary` condenses the per-scene rows of one model (``group``,
``scene``, ``noise_floor``, ``before``, ``after``); :func:`report_markdown`
reads every ``<model>.json`` and ``baseline_<method>.json`` that
``volgi calibrate --results DIR`` wrote into ``DIR`` and lays them side by
side, one table per scene group, with the issue's goal (the best fitted model
within 0.10 relative L2 of the path tracer) marked per scene.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Optional

from volgi.models import PARAMS

GOAL = 0.10


def summary(rows: list[dict]) -> dict:
    """Per group: scene count, mean before/after, worst after, how many within
    :data:`GOAL`, and the mean noise floor."""
    out: dict[str, dict] = {}
    for group in dict.fromkeys(r["group"] for r in rows):
        rs = [r for r in rows if r["group"] == group]
        s = {"n": len(rs), "mean_noise_floor": _mean([r["noise_floor"] for r in rs]),
             "mean_before": _mean([r["before"] for r in rs])}
        if all("after" in r for r in rs):
            after = [r["after"] for r in rs]
            s.update(mean_after=_mean(after), max_after=max(after),
                     within_10pct=sum(a <= GOAL for a in after))
        out[group] = s
    return out


def _mean(xs) -> float:
    xs = [x for x in xs if x is not None]
    return sum(xs) / len(xs) if xs else float("nan")


def debiased(error: float, floor: Optional[float]) -> float:
    """The error against the noise-free truth, estimated: ``sqrt(max(e^2 - f^2, 0))``
    (the reference's noise adds ``f^2`` to ``e^2`` in expectation)."""
    return math.sqrt(max(error * error - (floor or 0.0) ** 2, 0.0))


def _load(folder: Path) -> tuple[dict, dict]:
    """``({model: record}, {method: baseline record})`` of the JSON files in ``folder``."""
    models, baselines = {}, {}
    for p in sorted(folder.glob("*.json")):
        data = json.loads(p.read_text(encoding="utf-8"))
        if p.stem.startswith("baseline_"):
            baselines[data["method"]] = data
        elif "model" in data:
            models[data["model"]] = data
    return {m: models[m] for m in PARAMS if m in models}, baselines


def _group_table(group: str, models: dict, baselines: dict) -> list[str]:
    names = list(models)
    head = ["scene", "noise floor"] + [f"{m} before" for m in names] + \
        [f"{m} after" for m in names] + list(baselines) + ["best fitted (debiased)"]
    lines = [f"### {group}", "", "| " + " | ".join(head) + " |",
             "|" + "---|" * len(head)]
    by_model = {m: [r for r in d["rows"] if r["group"] == group] for m, d in models.items()}
    by_base = {b: {r["scene"]: r for r in d["rows"] if r["group"] == group}
               for b, d in baselines.items()}
    first = by_model[names[0]]
    for i, r in enumerate(first):
        after = [by_model[m][i]["after"] for m in names]
        best = min(after)
        mark = " ✓" if best <= GOAL else ""
        cells = [r["scene"], f"{r['noise_floor']:.3f}"]
        cells += [f"{by_model[m][i]['before']:.3f}" for m in names]
        cells += [f"{a:.3f}" for a in after]
        cells += [f"{by_base[b][r['scene']]['before']:.3f}" if r["scene"] in by_base[b] else ""
                  for b in baselines]
        cells.append(f"{best:.3f} ({debiased(best, r['noise_floor']):.3f}){mark}")
        lines.append("| " + " | ".join(cells) + " |")
    means = ["**mean**", f"{_mean([r['noise_floor'] for r in first]):.3f}"]
    means += [f"{_mean([r['before'] for r in by_model[m]]):.3f}" for m in names]
    means += [f"{_mean([r['after'] for r in by_model[m]]):.3f}" for m in names]
    means += [f"{_mean([r['before'] for r in by_base[b].values()]):.3f}" for b in baselines]
    n_goal = sum(min(by_model[m][i]["after"] for m in names) <= GOAL for i in range(len(first)))
    means.append(f"{n_goal}/{len(first)} within {GOAL:.2f}")
    return lines + ["| " + " | ".join(means) + " |", ""]


def report_markdown(folder) -> str:
    """The report of every model's (and baseline's) JSON in ``folder``."""
    folder = Path(folder)
    models, baselines = _load(folder)
    if not models:
        raise ValueError(f"--results: no model tables (<model>.json) in {folder}")
    any_model = next(iter(models.values()))
    ref = any_model["reference"]
    lines = ["# Calibration of the fast multiple-scattering models", "",
             f"Made by `{any_model['command']}`.", "",
             f"Relative L2 against `pathtrace` ({ref['spp']} spp, max_depth {ref['max_depth']}, "
             f"{', '.join(ref['backend'])}). *noise floor*: the reference's own relative error "
             "`sqrt(sum se^2) / sqrt(sum ref^2)`; an error near it is not resolved. *before*: "
             "the prior coefficients the fit starts from; *after*: the fitted ones (the shipped "
             "defaults); *debiased*: `sqrt(max(e^2 - f^2, 0))`, the error against the noise-free "
             f"truth estimated. ✓: the best fitted model within {GOAL:.2f}.", ""]
    for m, d in models.items():
        coef = ", ".join(f"{k} {d['prior'][k]:g} -> {v:g}" for k, v in d["params"].items())
        lines += [f"- **{m}**: {coef}; training loss {d['loss_before']:.4f} -> "
                  f"{d['loss_after']:.4f} in {d['fit_seconds']:.0f} s. Fitted: {d['fitted']}"]
    lines.append("")
    groups = list(dict.fromkeys(r["group"] for r in any_model["rows"]))
    for g in groups:
        lines += _group_table(g, models, baselines)
    return "\n".join(lines)
