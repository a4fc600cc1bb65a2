"""Bench plots (matplotlib, Agg): error against time with the Pareto front, and
error against slice count with the fitted convergence order, one figure per scene.

The rival rows (the path tracers at a few spp) are points of the error-time
plot like the modes, joined in spp order and labelled with their spp; the band
below twice the reference's noise floor is shaded (:data:`measure.metrics.NOISE_FLOOR_FACTOR`):
an error in it is not resolved by the reference."""
from __future__ import annotations

import itertools
from pathlib import Path
from typing import Optional

import numpy as np

from volgi.registry import BACKENDS

from .contact import pyplot as _plt
from .contact import save_figure
from measure.metrics import NOISE_FLOOR_FACTOR, convergence_order, pareto_front
from .peers import PEERS

#: A marker per backend, in registry order (:data:`volgi.registry.BACKENDS`,
#: then the peers' backends).
MARKERS = dict(zip(list(BACKENDS) + [p.backend for p in PEERS.values()],
                   itertools.cycle("osD^v<XPh*")))
#: Row roles that are points of the error-time plot.
TIMED_ROLES = ("mode", "rival", "peer")
#: Panels of the error-time plot: (row key of the error, its noise key, title).
#: The Pareto front is the first panel's: every row against the full truth. The
#: second is single scattering alone, the rows whose primary reference is
#: ``raymarch_single``, with no front (their error there leaves out the
#: multiple scattering they do not model).
PANELS = (("pt_rel_l2", "pt_noise_rel_l2", "against pathtrace, the full truth"),
          ("ref_rel_l2", "ref_noise_rel_l2",
           "single scattering only: against raymarch_single (no front)"))
#: The reference of the single-scattering panel.
SINGLE_REFERENCE = "raymarch_single"


def _save(fig, path: Path) -> Path:
    return save_figure(fig, path, dpi=110, bbox_inches="tight")


def _num(v) -> Optional[float]:
    return float(v) if isinstance(v, (int, float)) and np.isfinite(v) and v > 0 else None


def timed_rows(rows: list[dict], err_key: str) -> list[dict]:
    """Mode, rival and peer rows with a positive time and error under ``err_key``
    (``ref_rel_l2``: only the rows scored against ``raymarch_single``)."""
    return [r for r in rows if r.get("status") == "ok" and r.get("role") in TIMED_ROLES
            and _num(r.get("time_median")) and _num(r.get(err_key))
            and (err_key != "ref_rel_l2" or r.get("ref_name") == SINGLE_REFERENCE)]


def _rival_curves(ax, pts: list[dict], key: str, colours: dict) -> None:
    """Join each rival series (method, backend) in spp order; label the spp."""
    series: dict[tuple, list] = {}
    for r in pts:
        if r.get("role") == "rival" and "spp" in (r.get("settings") or {}):
            series.setdefault((r["method"], r["backend"]), []).append(r)
    for (method, _), rs in series.items():
        rs.sort(key=lambda r: r["settings"]["spp"])
        ax.plot([r["time_median"] for r in rs], [r[key] for r in rs], color=colours[method],
                lw=0.9, alpha=0.7, ls="-" if method.endswith("oidn") else "--")
        for r in rs:
            ax.annotate(f"{r['settings']['spp']} spp", (r["time_median"], r[key]), fontsize=6,
                        xytext=(5, -9 if method.endswith("oidn") else 4),
                        textcoords="offset points", color=colours[method])


def error_vs_time(out, scene: str, rows: list[dict]) -> Optional[Path]:
    """``err_time_<scene>.png``: relative L2 against median time, log-log, with the
    Pareto front (fastest for its error) drawn and the reference noise dashed."""
    plt = _plt()
    panels = [(k, nk, t) for k, nk, t in PANELS if timed_rows(rows, k)]
    if not panels:
        return None
    fig, axes = plt.subplots(1, len(panels), figsize=(6.2 * len(panels), 4.6), squeeze=False)
    methods = sorted({r["method"] for r in rows})
    cmap = plt.cm.tab10 if len(methods) <= 10 else plt.cm.tab20
    colours = {m: cmap(i % cmap.N) for i, m in enumerate(methods)}
    for ax, (key, noise_key, title) in zip(axes[0], panels):
        pts = timed_rows(rows, key)
        t = [r["time_median"] for r in pts]
        e = [r[key] for r in pts]
        groups: dict[tuple, list] = {}
        for r in pts:
            groups.setdefault((r["method"], r["backend"]), []).append(r)
        for (method, backend), rs in groups.items():  # one artist per series: hundreds of rows
            ax.scatter([r["time_median"] for r in rs], [r[key] for r in rs],
                       color=colours[method], marker=MARKERS.get(backend, "o"), s=28, alpha=0.8,
                       label=f"{method} / {backend}")
            spans = [r for r in rs if _num(r.get("time_min")) and _num(r.get("time_max"))]
            if spans:
                ax.hlines([r[key] for r in spans], [r["time_min"] for r in spans],
                          [r["time_max"] for r in spans], color=colours[method], lw=0.8,
                          alpha=0.6)
        front = pareto_front(t, e) if key == "pt_rel_l2" else []
        if front:
            ax.step([t[i] for i in front], [e[i] for i in front], where="post", color="k",
                    lw=1.2, label="Pareto front")
            ax.scatter([t[i] for i in front], [e[i] for i in front], facecolors="none",
                       edgecolors="k", s=90, lw=1.2)
        _rival_curves(ax, pts, key, colours)
        noise = [n for n in (_num(r.get(noise_key)) for r in pts) if n]
        ax.set_xscale("log")
        ax.set_yscale("log")
        if noise:
            ax.axhline(max(noise), color="grey", ls="--", lw=1,
                       label=f"reference noise floor {max(noise):.2g}")
            if key == "pt_rel_l2":  # the other panel mixes references, some noise-free
                lo, hi = ax.get_ylim()
                top = NOISE_FLOOR_FACTOR * max(noise)
                ax.axhspan(min(lo, max(noise) / 2), top, color="grey", alpha=0.12, lw=0,
                           label=f"within {NOISE_FLOOR_FACTOR:g}x the floor: not resolved")
                ax.set_ylim(min(lo, max(noise) / 2), max(hi, 1.2 * top))
        ax.set_xlabel("median time per frame [s]")
        ax.set_ylabel("relative L2 error")
        ax.set_title(f"{scene}: {title}", fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
    # one legend beside the panels: with every mode, backend and the rival it would hide points
    entries = {}
    for ax in axes[0]:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            entries.setdefault(lab, h)
    fig.legend(list(entries.values()), list(entries), fontsize=6, loc="center left",
               bbox_to_anchor=(1.0, 0.5), frameon=False)
    fig.tight_layout()
    return _save(fig, Path(out) / f"err_time_{scene}.png")


def convergence_groups(rows: list[dict], err_key: str = "ref_rel_l2") -> list[dict]:
    """Runs that differ only in ``slices``, with the fitted convergence order.

    Returns
    -------
    list of dict
        ``label``, ``method``, ``backend``, ``others`` (the fixed settings),
        ``slices`` and ``errors`` (sorted by slices), ``order`` (see
        :func:`measure.metrics.convergence_order`).
    """
    groups: dict[tuple, list] = {}
    for r in rows:
        s = r.get("settings") or {}
        if r.get("status") != "ok" or r.get("role") != "mode" or "slices" not in s \
                or not _num(r.get(err_key)):
            continue
        others = tuple(sorted((k, v) for k, v in s.items() if k != "slices"))
        groups.setdefault((r["method"], r["backend"], others), []).append(r)
    out = []
    for (method, backend, others), rs in groups.items():
        rs = sorted(rs, key=lambda r: r["settings"]["slices"])
        n = [r["settings"]["slices"] for r in rs]
        if len(set(n)) < 2:
            continue
        e = [r[err_key] for r in rs]
        extra = ",".join(f"{k}={v}" for k, v in others)
        out.append({"label": f"{method}/{backend}" + (f" {extra}" if extra else ""),
                    "method": method, "backend": backend, "others": dict(others),
                    "slices": n, "errors": e, "order": convergence_order(n, e),
                    "reference": rs[0].get("ref_name")})
    return sorted(out, key=lambda g: g["label"])


def error_vs_slices(out, scene: str, rows: list[dict], err_key: str = "ref_rel_l2",
                    max_lines: int = 12) -> Optional[Path]:
    """``err_slices_<scene>.png``: error against slice count (log-log), each
    series labelled with its fitted order ``p`` of ``err ~ c n^-p``."""
    plt = _plt()
    groups = convergence_groups(rows, err_key)
    if not groups:
        return None
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    for g in groups[:max_lines]:
        n, e = np.asarray(g["slices"], float), np.asarray(g["errors"], float)
        line = ax.plot(n, e, marker=MARKERS.get(g["backend"], "o"), ms=4,
                       label=f"{g['label']}: p = {g['order']:.2f}")[0]
        if np.isfinite(g["order"]):
            c = np.exp(np.mean(np.log(e) + g["order"] * np.log(n)))
            ax.plot(n, c * n ** -g["order"], ls=":", color=line.get_color(), lw=0.8)
    noise = [x for x in (_num(r.get(err_key.replace("rel_l2", "noise_rel_l2"))) for r in rows) if x]
    if noise:
        ax.axhline(max(noise), color="grey", ls="--", lw=1, label="reference noise")
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    ax.set_xlabel("slices")
    ax.set_ylabel(f"relative L2 error ({err_key.split('_')[0]} reference)")
    ax.set_title(f"{scene}: convergence with slice count", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=6)
    return _save(fig, Path(out) / f"err_slices_{scene}.png")
