"""``report.md``: the bench's tables and plots, readable on its own.

Sections: which method for a budget (:mod:`bench.recommend`: for 1 / 5 / 10 /
20 % relative error against the path-traced truth, the method, settings and
time on this device), the run (preset, commit, devices, libraries, time and the
bench's own overhead), the reference's noise floor per scene, then per scene the
references, the features the planner modelled and the time that saved, the
rival (the path tracer at a few spp, raw and denoised), every run with its
errors beside the reference's own noise and its temporal stability, the
contact sheet and plots, the convergence orders; then the time-to-error table
over all scenes, and what was skipped and why.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from volgi.imageio import write_text_atomic

from measure.metrics import NOISE_FLOOR_FACTOR, rel_l2
from .orders_table import INTRO as ORDERS_INTRO, load_order_rows, markdown_table, settings_line
from .plots import convergence_groups
from .presets import MODES, PRIMARY_REFERENCE, RIVALS
from .recommend import (FLOOR_MARK, SCORED_ROLES, TIME_TO_ERROR_HEADER, fmt_seconds, fmt_settings,
                        fmt_value, label, recommendation_lines, time_to_error)
from .report_html import write_report_html

_f, _t, _settings, _label = fmt_value, fmt_seconds, fmt_settings, label


def _table(header: list[str], rows: list[list[str]]) -> str:
    if not rows:
        return "_(none)_\n"
    esc = lambda s: str(s).replace("|", "\\|").replace("\n", " ")  # noqa: E731
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(esc(c) for c in r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def _run_order(r: dict):
    """Sort key: role, method, backend, then settings by value (8 before 16)."""
    s = r.get("settings") or {}
    vals = tuple((k, (0, s[k], "") if isinstance(s[k], (int, float)) else (1, 0, str(s[k])))
                 for k in sorted(s))
    return (r.get("role", ""), r["method"], r["backend"], vals)


def skipped_table(rows: list[dict]) -> list[list[str]]:
    """Skipped and failed runs, one line per scene, method, backend and reason."""
    groups: dict[tuple, list] = {}
    for r in rows:
        if r.get("status") in ("skipped", "failed"):
            k = (r["scene"], r["method"], r["backend"], r["status"], (r.get("reason") or "")[:200])
            groups.setdefault(k, []).append(r)
    return [[scene, method, backend, "; ".join(_settings(r) for r in sorted(rs, key=_run_order)),
             status, reason] for (scene, method, backend, status, reason), rs in groups.items()]


def _same_setting(a: dict, b: dict) -> bool:
    sa = {k: v for k, v in (a.get("settings") or {}).items() if k != "features"}
    sb = {k: v for k, v in (b.get("settings") or {}).items() if k != "features"}
    return sa == sb


def features_table(out: Path, rows: list[dict]) -> list[list[str]]:
    """Planned vs full pipeline at the same setting: features, times, saving, image change."""
    table = []
    for full in (r for r in rows if r.get("role") == "full_features" and r.get("status") == "ok"):
        planned = next((r for r in rows if r.get("role") == "mode" and r.get("status") == "ok"
                        and r["method"] == full["method"] and r["backend"] == full["backend"]
                        and _same_setting(r, full)), None)
        if planned is None:
            continue
        tp, tf = planned.get("time_median"), full.get("time_median")
        saved = (tf - tp) if isinstance(tp, float) and isinstance(tf, float) else None
        change = None
        if planned.get("npy") and full.get("npy") and (out / planned["npy"]).exists() \
                and (out / full["npy"]).exists():
            change = rel_l2(np.load(out / full["npy"]), np.load(out / planned["npy"]))
        table.append([planned["method"], planned["backend"], planned.get("features") or "–",
                      _t(tp), _t(tf), _t(saved),
                      _f(100.0 * saved / tf, ".1f") + " %" if saved is not None and tf else "–",
                      _f(change)])
    return table


def _err(r: dict, key: str = "pt_rel_l2") -> str:
    """An error with the noise-floor mark where the row has it."""
    mark = f" {FLOOR_MARK}" if r.get(key.replace("rel_l2", "at_noise_floor")) else ""
    return _f(r.get(key)) + mark


def _run_section(rows: list[dict], meta: dict) -> list[str]:
    """The run: preset, commit, merged folders, devices, libraries and times."""
    cfg = meta.get("config", {})
    lines = [f"Preset **{cfg.get('preset', '?')}**; commit `{meta.get('git_commit', '?')}`; "
             f"CPU {meta.get('cpu', '?')}."]
    if cfg.get("command"):
        lines.append(f"\nCommand: `{cfg['command']}`")
    for m in meta.get("merged") or []:
        roles = m.get("roles")
        what = "rows" if roles in (None, "all") else f"{', '.join(roles)} rows"
        runs = "; ".join(f"`{h.get('command') or '?'}` (wall {_t(h.get('total_s'))}, bench "
                         f"overhead {_f(h.get('overhead_pct'), '.1f')} %)"
                         for h in m.get("invocations") or []) or "–"
        lines.append(f"\nMerged in (`python -m bench.merge`): the {what} of a folder filled on "
                     f"{m.get('cpu') or '?'} by {runs}.")
    devices = sorted({r.get("device") for r in rows if r.get("device")})
    lines.append(f"\nDevices: {', '.join(devices) or '–'}.")
    vers = meta.get("versions", {})
    lines.append("\nLibraries: " + ", ".join(f"{k} {v}" for k, v in vers.items()) + ".")
    return lines + _timing_lines(meta)


def _timing_lines(meta: dict) -> list[str]:
    """Wall time, rendering and the bench's overhead, per invocation that filled the folder."""
    lines = []
    history = meta.get("timing_history") or []
    if len(history) > 1:
        render = sum(h.get("render_s", 0.0) for h in history)
        total = sum(h.get("total_s", 0.0) for h in history)
        lines.append(f"\nOver the {len(history)} invocations that filled this folder (resumed "
                     f"runs skip finished rows): wall {_t(total)}, rendering {_t(render)}, "
                     f"bench overhead {_f(100.0 * (total - render) / total if total else 0, '.1f')} %.")
        lines += ["", "| # | started | command | devices | wall | rendering | overhead |",
                  "|---|---|---|---|---|---|---|"]
        for i, h in enumerate(history, 1):
            cut = " (killed at its time limit; times up to its last row)" if h.get("interrupted") else ""
            lines.append(f"| {i} | {h.get('started', '–')} | `{h.get('command', '–')}`{cut} | "
                         f"{', '.join(h.get('devices') or []) or '–'} | {_t(h.get('total_s'))} | "
                         f"{_t(h.get('render_s'))} | {_f(h.get('overhead_pct'), '.1f')} % |")
        lines.append("\nThe last invocation:")
    timing = meta.get("timing", {})
    if timing:
        b = timing.get("buckets", {})
        lines.append(f"\nWall time {_t(timing.get('total_s'))}: rendering (references, media, "
                     f"timed renders and warm-ups) {_t(timing.get('render_s'))}, bench overhead "
                     f"{_t(timing.get('overhead_s'))} ({_f(timing.get('overhead_pct'), '.1f')} %: "
                     + ", ".join(f"{k} {_t(v)}" for k, v in b.items() if k != "render") + ")."
                     + (" Images and rows are written on a writer thread and GPU rows may be "
                        "scored on worker threads, beside rendering: their buckets overlap it, "
                        "and *wait* is the time the run waited for them." if "wait" in b else ""))
    return lines


def _how_to_read() -> list[str]:
    """What the columns mean; which reference scores which mode, from the registry."""
    by_ref: dict[str, list[str]] = {}
    for m in MODES:
        by_ref.setdefault(PRIMARY_REFERENCE[m], []).append(f"`{m}`")
    refs = "; ".join(f"`{r}` for {', '.join(ms)}" for r, ms in by_ref.items())
    return ["", "How to read this: times are the median of the timed repeats after one "
            "warm-up call (the warm-up, which includes compilation, is the *first call* "
            "column; a method that keeps its light between frames is timed on frames of a "
            "new light, and *reuse* is one frame that reuses it, as a camera move under a "
            "still light does); errors are on linear radiance (relative L2, RMSE, PSNR and SSIM with "
            "the reference's maximum as data range) and on the sRGB display images (mean "
            "and 95th-percentile CIEDE2000). Every run is scored against the full truth, "
            "`pathtrace`: the error columns, the Pareto front and the recommendations. "
            "Single scattering's own error, against `raymarch_single` (the primary reference "
            f"of {refs}), is a separate column, *single scattering only*: the slicing error "
            "alone, leaving out the multiple scattering those modes do not model. The *noise* columns are "
            "the relative L2 of the reference's own standard error: an error near it is Monte "
            "Carlo noise, not a fault of the method. The rival rows "
            f"({', '.join(f'`{m}`' for m in RIVALS)} at a few samples per pixel, the denoiser "
            "inside the timed call) are scored against the converged `pathtrace` reference "
            "like any approximation, at another seed than the reference's. *Flicker* is the "
            "temporal-stability column: the relative L2 between two renders of the row that "
            "differ only in seed (the warm-up call renders at the second seed), the change a "
            "user sees from one frame of an animation to the next when nothing moves; 0 means "
            "the two frames are identical.", ""]


def noise_floor_lines(rows: list[dict]) -> list[str]:
    """Where the reference's own noise limits what the bench can resolve, per scene."""
    body = []
    for r in sorted((r for r in rows if r.get("role") == "reference"
                     and r["method"] == "pathtrace" and r.get("status") == "ok"),
                    key=lambda r: r["scene"]):
        f = r.get("noise_rel_l2")
        flagged = sum(1 for x in rows if x["scene"] == r["scene"] and x.get("pt_at_noise_floor")
                      and x.get("role") in SCORED_ROLES)
        body.append([r["scene"], str(r.get("spp") or "–"), _f(f),
                     _f(NOISE_FLOOR_FACTOR * f) if isinstance(f, float) else "–", str(flagged)])
    return ["## The reference's noise floor", "",
            "Every error is measured against the converged path tracer, which has noise of "
            "its own: its floor is the relative L2 of its standard error, "
            "`sqrt(sum(std_error^2)) / sqrt(sum(ref^2))`. A perfect image scores the floor "
            "f, and a measured error e holds it in quadrature (e^2 ~ e_true^2 + f^2, the "
            "*less ref noise* column), so the bench cannot tell apart errors below about "
            f"{NOISE_FLOOR_FACTOR:g} f: rows there are marked {FLOOR_MARK} (*at the reference's "
            f"noise floor*), and budgets below {NOISE_FLOOR_FACTOR:g} f are *unresolved*. "
            "Halving the floor takes a "
            "reference of 4x the samples.", "",
            _table(["scene", "reference spp", "noise floor f", f"{NOISE_FLOOR_FACTOR:g} f",
                    f"rows at the floor ({FLOOR_MARK})"], body)]


def rival_table(srows: list[dict]) -> str:
    """The rival per backend and spp: raw and denoised path tracer side by side."""
    ok = [r for r in srows if r.get("role") == "rival" and r.get("status") == "ok"]
    # the spp a row traced: its setting, else what it recorded (no spp sweep: the scene's)
    by = {(r["backend"], (r.get("settings") or {}).get("spp", r.get("spp")), r["method"]): r
          for r in ok}
    body = []
    for backend, spp in sorted({k[:2] for k in by}, key=lambda k: (k[0], k[1] or 0)):
        raw, den = by.get((backend, spp, "pathtrace")), by.get((backend, spp, "pathtrace_oidn"))
        cells = [backend, str(spp)]
        cells += [_t(raw.get("time_median")), _err(raw), _f(raw.get("stability_rel_l2"))] \
            if raw else ["–"] * 3
        if den:
            split = f" ({_t(den.get('pathtrace_seconds_median'))} + " \
                    f"{_t(den.get('denoise_seconds_median'))})"
            cells += [_t(den.get("time_median")) + split, _err(den),
                      _f(den.get("pt_rel_l2_debiased")), _f(den.get("stability_rel_l2"))]
        else:
            cells += ["–"] * 4
        body.append(cells)
    return _table(["backend", "spp", "pathtrace time", "rel L2", "flicker",
                   "pathtrace_oidn time (trace + denoise)", "rel L2", "less ref noise",
                   "flicker"], body)


def single_error(r: dict) -> str:
    """The single-scattering-only error: against ``raymarch_single``, for the rows
    scored against it (the methods that model single scattering alone)."""
    return _f(r.get("ref_rel_l2")) if r.get("ref_name") == "raymarch_single" else "–"


def _runs_table(srows: list[dict]) -> str:
    """Every finished mode, rival and peer run of a scene with its errors against
    the full truth (``pathtrace``), and single scattering's apart."""
    body = []
    for r in sorted((r for r in srows if r.get("role") in SCORED_ROLES and r.get("status") == "ok"),
                    key=_run_order):
        body.append([r["method"], r["backend"], _settings(r),
                     f"{_t(r.get('time_median'))} [{_t(r.get('time_min'))}, {_t(r.get('time_max'))}]"
                     + (f" (reuse {_t(r['time_reuse'])})" if r.get("time_reuse") else "")
                     + (f"; build {_t(r['time_build'])}" if r.get("time_build") is not None
                        else ""),
                     _t(r.get("compile_s")), _err(r),
                     _f(r.get("pt_rmse")), _f(r.get("pt_psnr"), ".1f"), _f(r.get("pt_ssim"), ".3f"),
                     f"{_f(r.get('pt_de_mean'), '.2f')} / {_f(r.get('pt_de_p95'), '.2f')}",
                     _f(r.get("pt_noise_rel_l2"), ".2g"), _f(r.get("pt_rel_l2_debiased")),
                     single_error(r), _f(r.get("stability_rel_l2"))])
    return _table(["method", "backend", "settings", "time median [min, max] (reuse; build)",
                   "first call",
                   "rel L2 vs pathtrace (full truth)", "RMSE", "PSNR dB", "SSIM",
                   "ΔE00 mean / p95", "pathtrace noise", "less ref noise",
                   "single scattering only: rel L2 vs raymarch_single", "flicker"], body)


def _scene_section(out: Path, scene: str, srows: list[dict], smeta: dict) -> list[str]:
    """One scene: references, planned features, runs, figures, convergence, peer notes."""
    lines = [f"## {scene}", ""]
    lines.append(f"Scene hash `{smeta.get('hash', '?')}`, {smeta.get('width', '?')}x"
                 f"{smeta.get('height', '?')} pixels, display exposure "
                 f"{_f(smeta.get('exposure'))}."
                 + (" " + "; ".join(smeta.get("notes") or []) if smeta.get("notes") else ""))
    lines += ["", "### References", ""]
    lines.append(_table(
        ["method", "backend", "settings", "volume", "time", "noise (rel L2 of std error)",
         "flicker", "status"],
        [[r["method"], r["backend"], _settings(r), r.get("volume", ""), _t(r.get("time_median")),
          _f(r.get("noise_rel_l2")), r.get("stability_note") or "–",
          r.get("status", "") + (f": {r['reason']}" if r.get("reason") else "")]
         for r in srows if r.get("role") == "reference"]))
    pt = next((r for r in srows if r.get("role") == "reference" and r["method"] == "pathtrace"
               and isinstance(r.get("noise_rel_l2"), float)), None)
    if pt is not None:
        f = pt["noise_rel_l2"]
        lines += [f"Noise floor of this scene's reference: **{_f(f)}** (relative L2 of its "
                  f"standard error at {pt.get('spp')} spp); errors against it up to "
                  f"{NOISE_FLOOR_FACTOR:g} f = {_f(NOISE_FLOOR_FACTOR * f)} are at the "
                  f"reference's noise floor ({FLOOR_MARK}).", ""]
    if any(r.get("role") == "rival" for r in srows):
        lines += ["### The rival: the path tracer at a few spp, raw and denoised", "",
                  "`pathtrace` at a few samples per pixel and `pathtrace_oidn` (the same "
                  "samples through Intel Open Image Denoise's RT filter, `hdr=True`), at the "
                  "reference's path depth; the time includes the denoiser (its split in "
                  "brackets). Errors against the converged reference.", "",
                  rival_table(srows)]
    lines += ["### Model only what the scene requires", "",
              "Features the planner modelled, and the same run with the full pipeline "
              "(`features=full_features()`); *image change* is the relative L2 between "
              "the two images: 0 when the extra stages change nothing for this scene; "
              "otherwise the full pipeline adds light the method does not model (e.g. the "
              "indirect buffer under `shadowed`).", ""]
    lines.append(_table(["method", "backend", "features modelled", "planned", "full pipeline",
                         "saved", "saved %", "image change"], features_table(out, srows)))
    lines += ["### Runs", "", _runs_table(srows)]
    for fig, cap in ((f"contact_{scene}.png", "contact sheet (top: images; below: error "
                      "against the path-traced truth and against the primary reference, "
                      "log scale relative to display white)"),
                     (f"err_time_{scene}.png", "error against time, Pareto front in black"),
                     (f"err_slices_{scene}.png", "error against slice count, fitted order p")):
        if (out / fig).exists():
            lines += [f"![{scene}: {cap}]({fig})", "", f"_{scene}: {cap}._", ""]
    groups = convergence_groups(srows)
    if groups:
        lines += ["### Convergence with slice count", "",
                  "Order p of `err ~ c * slices^-p` (least-squares slope of log error "
                  "against log slices). An error that stops falling (p ~ 0) has reached "
                  "the model's bias against the reference, or the reference's noise.", ""]
        lines.append(_table(["series", "reference", "slices", "errors", "order p"],
                            [[g["label"], g["reference"] or "–", ", ".join(map(str, g["slices"])),
                              ", ".join(_f(e) for e in g["errors"]),
                              _f(round(g["order"], 2) + 0.0, ".2f")]
                             for g in groups]))
    notes = [r for r in srows if r.get("role") == "peer" and r.get("notes")]
    if notes:
        lines += ["### Peer notes (what could not be mapped)", ""]
        lines += [f"- **{r['method']}**: {r['notes']}" for r in notes] + [""]
    return lines


def orders_lines(out: Path) -> list[str]:
    """The section "Error by scattering order" (:mod:`bench.orders_table`),
    or none when the folder holds no ``orders.json``."""
    rows = load_order_rows(out)
    if not rows:
        return []
    return ["## Error by scattering order", "", ORDERS_INTRO, "", settings_line(rows), "",
            markdown_table(rows)]


def write_report(out, rows: list[dict], meta: dict) -> Path:
    """Write ``report.md`` into ``out`` from the store's rows and meta, and
    ``report.html`` beside it (:mod:`bench.report_html`)."""
    out = Path(out)
    lines = ["# volgi bench report", ""] + recommendation_lines(rows, out)
    lines += ["## Time to reach an error", "",
              "Fastest run of each mode whose relative L2 against `pathtrace` is at most "
              "each budget, and the time the path tracer itself needs (its relative error "
              "falls as c/sqrt(spp): spp = spp0 (noise0 / target)^2 at the measured time "
              "per spp). The rival rows are the path tracer measured at a few spp, raw and "
              "denoised. A budget under "
              f"{NOISE_FLOOR_FACTOR:g}x the reference's own noise cannot be verified "
              f"(*unresolved*); {FLOOR_MARK}: the run's error is at the reference's noise "
              "floor.", ""]
    lines.append(_table(TIME_TO_ERROR_HEADER, time_to_error(rows)))
    lines += orders_lines(out)
    lines += ["## The run", ""] + _run_section(rows, meta) + _how_to_read()
    lines += noise_floor_lines(rows)
    for scene in sorted({r["scene"] for r in rows}):
        srows = [r for r in rows if r["scene"] == scene]
        lines += _scene_section(out, scene, srows, meta.get("scenes", {}).get(scene, {}))
    skipped = [r for r in rows if r.get("status") in ("skipped", "failed")]
    lines += ["## Skipped and failed runs", ""]
    lines.append(_table(["scene", "method", "backend", "settings", "status", "reason"],
                        skipped_table(skipped)))
    path = write_text_atomic(out / "report.md", "\n".join(lines) + "\n")
    write_report_html(out, rows, meta)
    return path
