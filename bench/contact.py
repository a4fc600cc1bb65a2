"""Contact sheets, and the figure plumbing every bench figure shares.

:func:`contact_sheet` is the bench's, per scene: the references, each mode and
their error heat maps. Top row: the sRGB display images (one exposure for the
whole sheet, from the path-traced reference). Bottom row: per-pixel error heat
maps, ``|L(test) - L(ref)| * exposure`` on luminance against each image's
primary reference (for ``pathtrace``, its own standard error), on one shared
scale.

:func:`image_grid` is ``render-all``'s (:mod:`bench.render_all`): rows of
labelled images, one exposure per row.

:func:`pyplot` and :func:`save_figure` (matplotlib's Agg backend, a figure
written to a temporary file and moved into place) serve these and
:mod:`bench.plots`.
"""
from __future__ import annotations

import os
import textwrap
from pathlib import Path
from typing import Optional

import numpy as np

from volgi.imageio import to_srgb_float

from .metrics import LUMINANCE

#: Heat-map scale (display units, 1 = display white) when every error is zero.
HEAT_FLOOR = 1e-3
HEAT_CMAP = "inferno"


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend (no display needed)."""
    import matplotlib
    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    return plt


def save_figure(fig, path, **savefig) -> Path:
    """Write ``fig`` as PNG to ``path`` through a temporary file in the same
    folder (an interrupted run never leaves half a file) and close it."""
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.tmp.png")
    try:
        fig.savefig(tmp, format="png", **savefig)
        os.replace(tmp, path)
    finally:
        pyplot().close(fig)
        if tmp.exists():
            tmp.unlink()
    return path


def _load(out: Path, row: dict) -> Optional[np.ndarray]:
    npy = row.get("npy")
    if not npy or not (out / npy).exists():
        return None
    return np.load(out / npy)


def pick_rows(rows: list[dict]) -> list[dict]:
    """One row per reference, mode and peer: for modes the most accurate run
    (least relative L2 against its primary reference; most slices if unscored)."""
    ok = [r for r in rows if r.get("status") == "ok" and r.get("npy")
          and r.get("role") in ("reference", "mode", "peer")]
    picked = {}
    for r in ok:
        name = r["method"]
        err = r.get("ref_rel_l2")
        rank = (0, err) if isinstance(err, (int, float)) else (1, -(r.get("settings") or {}).get("slices", 0))
        if name not in picked or rank < picked[name][0]:
            picked[name] = (rank, r)
    order = {"reference": 0, "mode": 1, "peer": 2}
    return sorted((r for _, r in picked.values()),
                  key=lambda r: (order[r["role"]], r["role"] != "reference" or r["method"] != "pathtrace",
                                 r["method"]))


def contact_sheet(out, scene: str, rows: list[dict], exposure: float = 1.0) -> Optional[Path]:
    """Write ``contact_<scene>.png`` into ``out``; returns its path (None if no images)."""
    plt = pyplot()
    out = Path(out)
    picked = [(r, _load(out, r)) for r in pick_rows(rows)]
    picked = [(r, img) for r, img in picked if img is not None]
    if not picked:
        return None
    images = {r["method"]: img for r, img in picked}
    heats = []
    for r, img in picked:
        if r["method"] == "pathtrace" and r.get("role") == "reference":
            std_p = out / r["npy"].replace(".npy", ".std.npy")
            heat = np.load(std_p) @ LUMINANCE * exposure if std_p.exists() else None
            label = "std error"
        else:
            ref = images.get(r.get("ref_name") or "")
            heat = (np.abs((img - ref) @ LUMINANCE) * exposure
                    if ref is not None and ref.shape == img.shape and r.get("ref_name") != r["method"]
                    else None)
            label = f"|err| vs {r.get('ref_name')}"
        heats.append((heat, label))
    # one scale for the sheet, set by the references and modes (a peer far off clips)
    vmax = max([float(np.percentile(h, 99.5)) for (r, _), (h, _) in zip(picked, heats)
                if h is not None and r["role"] != "peer"] + [HEAT_FLOOR])
    n = len(picked)
    fig, axes = plt.subplots(2, n, figsize=(2.2 * n, 5.4), squeeze=False)
    fig.subplots_adjust(top=0.8)  # room for titles of up to five lines
    im = None
    for j, ((r, img), (heat, label)) in enumerate(zip(picked, heats)):
        title = r["method"] if r["role"] != "mode" else "\n".join(
            [r["method"]] + textwrap.wrap(f"{r['backend']} {r.get('settings_str', '')}".replace(";", " "),
                                          28))
        err = r.get("ref_rel_l2")
        axes[0, j].imshow(to_srgb_float(img, exposure), interpolation="nearest")
        axes[0, j].set_title(title, fontsize=7)
        if heat is not None:
            im = axes[1, j].imshow(heat, cmap=HEAT_CMAP, vmin=0.0, vmax=vmax,
                                   interpolation="nearest")
            sub = label + (f"\nrel L2 {err:.3g}" if isinstance(err, float) else "")
            axes[1, j].set_title(sub, fontsize=7)
        for ax in axes[:, j]:
            ax.set_xticks([])
            ax.set_yticks([])
            for s in ax.spines.values():
                s.set_visible(heat is not None or ax is axes[0, j])
    if im is not None:
        fig.colorbar(im, ax=axes[1, :].tolist(), shrink=0.8, label="luminance error (display units)")
    fig.suptitle(f"{scene}: exposure {exposure:.3g}", fontsize=9, y=0.995)
    return save_figure(fig, out / f"contact_{scene}.png", dpi=110)


def image_grid(path, rows, exposure_by_row, title: str = "") -> Path:
    """Save a grid of labelled sRGB images, one exposure per row.

    Parameters
    ----------
    path : path-like
        The PNG to write.
    rows : list of (str, list of (str, ndarray))
        ``(row_label, [(label, image), ...])``; images ``(H, W, 3)`` linear.
    exposure_by_row : list of float
    title : str
    """
    plt = pyplot()
    ncol = max(len(r[1]) for r in rows)
    fig, axes = plt.subplots(len(rows), ncol, figsize=(2.4 * ncol, 2.6 * len(rows)), squeeze=False)
    for r, (row_label, items) in enumerate(rows):
        for c in range(ncol):
            ax = axes[r][c]
            ax.axis("off")
            if c < len(items):
                label, img = items[c]
                ax.imshow(to_srgb_float(img, exposure_by_row[r]), interpolation="nearest")
                ax.set_title(label, fontsize=8)
        axes[r][0].text(-0.08, 0.5, f"{row_label}\nexp {exposure_by_row[r]:.3g}", fontsize=8,
                        ha="right", va="center", transform=axes[r][0].transAxes)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path, dpi=90)
