"""Contact sheets, and the figure plumbing every bench figure shares.

:func:`contact_sheet` is the bench's, per scene. Columns: the path-traced
truth (``pathtrace`` reference), the denoised rival (``pathtrace_oidn`` at its
most accurate spp) and the raw path tracer at the same spp, the
``raymarch_single`` reference, each mode (its most accurate run) and the
peers. Rows:

1. the sRGB display images, one exposure for the whole sheet (from the
   path-traced reference: its 99.5th-percentile luminance maps to white);
2. the per-pixel error against the path-traced truth in false colour,
   ``|L(test) - L(pathtrace)| / L_99.5(pathtrace)`` on luminance ``L`` (Rec. 709):
   1 is an error as large as display white. Under the truth itself, its own
   standard error on the same scale;
3. the same against the mode's primary reference where that is not
   ``pathtrace`` (``raymarch_single`` for the single-scattering modes: the
   slicing error alone).

The error maps share one logarithmic colour scale, :data:`HEAT_RANGE`, the same
on every sheet, with its colour bar. :func:`summary_sheet` stacks rows 1 and 2
of every scene into one figure (the README's ``docs/images/contact_sheet.png``).

:func:`image_grid` is ``render-all``'s (:mod:`bench.render_all`): rows of
labelled images, one exposure per row.

:func:`pyplot` and :func:`save_figure` (matplotlib's Agg backend, a figure
written to a temporary file and moved into place) serve these and
:mod:`bench.plots`.
"""
from __future__ import annotations

import os
import textwrap
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np

from volgi.imageio import to_srgb_float

from measure.metrics import LUMINANCE
from .presets import MODES

#: The error maps' colour scale, fixed for every sheet: relative to display
#: white, logarithmic from 0.1 % (and below, darkest) to 100 % (and above, brightest).
HEAT_RANGE = (1e-3, 1.0)
HEAT_CMAP = "inferno"
HEAT_LABEL = "|L - L_ref| / L_99.5(pathtrace)\n(luminance; log scale)"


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


def _best(rows: list[dict], key: str) -> Optional[dict]:
    """The row of least ``key`` (unscored rows last, the most slices or spp first)."""
    def rank(r):
        err = r.get(key)
        s = r.get("settings") or {}
        return (0, err) if isinstance(err, (int, float)) else (1, -s.get("slices", s.get("spp", 0)))
    return min(rows, key=rank) if rows else None


def pick_rows(rows: list[dict]) -> list[dict]:
    """The columns of a sheet, in order: the ``pathtrace`` reference, the most
    accurate ``pathtrace_oidn`` row (least relative L2 against pathtrace) and
    the raw ``pathtrace`` row at its spp and backend, the other references, the
    most accurate run of each mode (against the path-traced truth), the peers."""
    ok = [r for r in rows if r.get("status") == "ok" and r.get("npy")]
    by = lambda role, method=None: [r for r in ok if r.get("role") == role  # noqa: E731
                                    and (method is None or r["method"] == method)]
    refs = sorted(by("reference"), key=lambda r: r["method"] != "pathtrace")
    cols = refs[:1] if refs and refs[0]["method"] == "pathtrace" else []
    rivals = by("rival")
    denoised = _best([r for r in rivals if r["method"] != "pathtrace"], "pt_rel_l2")
    if denoised is not None:
        cols.append(denoised)
    raw = [r for r in rivals if r["method"] == "pathtrace"]
    same = [r for r in raw if denoised is not None and r["backend"] == denoised["backend"]
            and (r.get("settings") or {}).get("spp") == denoised["settings"].get("spp")]
    if same or raw:
        cols.append(same[0] if same else _best(raw, "pt_rel_l2"))
    cols += [r for r in refs if r not in cols]
    order = {m: i for i, m in enumerate(MODES)}
    modes = sorted({r["method"] for r in by("mode")}, key=lambda m: (order.get(m, len(order)), m))
    cols += [_best(by("mode", m), "pt_rel_l2") for m in modes]   # nearest the full truth
    return cols + sorted(by("peer"), key=lambda r: r["method"])


@dataclass
class Panel:
    """One column of a sheet: the row, its image, title and error maps."""

    row: dict
    image: np.ndarray
    title: str
    # (heat (H, W) or None, caption) against pathtrace, then against the primary reference
    heats: list = field(default_factory=list)


def _title(r: dict) -> str:
    if r.get("role") == "reference":
        return f"{r['method']} (truth)" if r["method"] == "pathtrace" else f"{r['method']} (ref)"
    if r.get("role") == "rival":
        return f"{r['method']}\n{r['backend']} {rival_spp(r)} spp"
    if r.get("role") == "peer":
        return r["method"]
    setting = f"{r['backend']} {r.get('settings_str', '')}".replace(";", " ")
    return "\n".join([r["method"]] + textwrap.wrap(setting, 28))


def rival_spp(r: dict):
    """The samples per pixel a rival row traced: its setting, else what it recorded
    (a run that did not sweep ``spp`` renders at the scene's own count)."""
    spp = (r.get("settings") or {}).get("spp", r.get("spp"))
    return "?" if spp is None else spp


def _heat(img, ref, exposure: float) -> Optional[np.ndarray]:
    if ref is None or ref.shape != img.shape:
        return None
    return np.abs((img - ref) @ LUMINANCE) * exposure   # (H, W) relative to display white


def sheet_panels(out, rows: list[dict], exposure: float) -> list[Panel]:
    """The panels of a scene's sheet (see the module docstring)."""
    out = Path(out)
    picked = [(r, _load(out, r)) for r in pick_rows(rows)]
    picked = [(r, img) for r, img in picked if img is not None]
    refs = {r["method"]: img for r, img in picked if r.get("role") == "reference"}
    panels = []
    for r, img in picked:
        is_truth = r.get("role") == "reference" and r["method"] == "pathtrace"
        if is_truth:
            std_p = out / r["npy"].replace(".npy", ".std.npy")
            heat = np.load(std_p) @ LUMINANCE * exposure if std_p.exists() else None
            vs_pt = (heat, f"its std error\nnoise floor {_g(r.get('noise_rel_l2'))}")
        else:
            floor = " (at noise floor)" if r.get("pt_at_noise_floor") else ""
            vs_pt = (_heat(img, refs.get("pathtrace"), exposure),
                     f"vs pathtrace\nrel L2 {_g(r.get('pt_rel_l2'))}{floor}")
        primary = r.get("ref_name")
        vs_primary = (None, "")
        if not is_truth and primary and primary != "pathtrace" and primary != r["method"]:
            vs_primary = (_heat(img, refs.get(primary), exposure),
                          f"vs {primary}\nrel L2 {_g(r.get('ref_rel_l2'))}")
        panels.append(Panel(r, img, _title(r), [vs_pt, vs_primary]))
    return panels


def _g(v) -> str:
    return f"{v:.3g}" if isinstance(v, (int, float)) else "–"


def _draw(axes_img, axes_heats, panels: list[Panel], exposure: float):
    """Draw ``panels`` into a row of image axes and rows of heat axes; returns
    the last heat image (for the colour bar) or None."""
    from matplotlib.colors import LogNorm

    norm = LogNorm(*HEAT_RANGE, clip=True)
    im = None
    for j, p in enumerate(panels):
        axes_img[j].imshow(to_srgb_float(p.image, exposure), interpolation="nearest")
        axes_img[j].set_title(p.title, fontsize=7)
        for k, axes in enumerate(axes_heats):
            heat, caption = p.heats[k] if k < len(p.heats) else (None, "")
            if heat is None:
                axes[j].axis("off")
                continue
            im = axes[j].imshow(np.maximum(heat, HEAT_RANGE[0]), cmap=HEAT_CMAP, norm=norm,
                                interpolation="nearest")
            axes[j].set_title(caption, fontsize=6.5)
    for ax in list(axes_img) + [a for axes in axes_heats for a in axes]:
        ax.set_xticks([])
        ax.set_yticks([])
    return im


def _colour_bar(fig, im, rect) -> None:
    cax = fig.add_axes(rect)
    bar = fig.colorbar(im, cax=cax)
    bar.set_label(HEAT_LABEL, fontsize=7)
    bar.ax.tick_params(labelsize=6)


def contact_sheet(out, scene: str, rows: list[dict], exposure: float = 1.0) -> Optional[Path]:
    """Write ``contact_<scene>.png`` into ``out``; returns its path (None if no images)."""
    plt = pyplot()
    panels = sheet_panels(out, rows, exposure)
    if not panels:
        return None
    n_heat = 2 if any(p.heats[1][0] is not None for p in panels) else 1
    n = len(panels)
    fig, axes = plt.subplots(1 + n_heat, n, figsize=(1.9 * n + 1.2, 2.35 * (1 + n_heat)),
                             squeeze=False)
    fig.subplots_adjust(left=0.01, right=1.0 - 1.1 / (1.9 * n + 1.2), top=0.86, bottom=0.02,
                        wspace=0.08, hspace=0.45)
    im = _draw(axes[0], [axes[1 + k] for k in range(n_heat)], panels, exposure)
    if im is not None:
        _colour_bar(fig, im, [1.0 - 0.9 / (1.9 * n + 1.2), 0.08, 0.12 / (1.9 * n + 1.2), 0.5])
    fig.suptitle(f"{scene}: images at exposure {exposure:.3g} (top); error against the "
                 "path-traced truth" + (" and against the primary reference" if n_heat > 1 else "")
                 + f", log scale {HEAT_RANGE[0]:g}-{HEAT_RANGE[1]:g} of display white",
                 fontsize=9, y=0.995)
    return save_figure(fig, Path(out) / f"contact_{scene}.png", dpi=100)


def summary_sheet(out, scenes: dict, path, preset: str = "") -> Optional[Path]:
    """One figure of every scene: the truth, the rival and the modes (images, and
    error against the truth under each), as :func:`contact_sheet` draws them.

    Parameters
    ----------
    out : path-like
        The bench folder (images are read from it).
    scenes : dict
        Scene name -> ``(rows, exposure)``.
    path : path-like
        The PNG to write.
    preset : str
        The bench preset that made the rows (``quick`` is named in the title).
    """
    plt = pyplot()
    blocks = []
    for name, (rows, exposure) in scenes.items():
        panels = [p for p in sheet_panels(out, rows, exposure)
                  if p.row.get("role") in ("rival", "mode") or p.row["method"] == "pathtrace"]
        if panels:
            blocks.append((name, exposure, panels))
    if not blocks:
        return None
    n = max(len(b[2]) for b in blocks)
    width, height = 1.75 * n + 1.6, 4.4 * len(blocks) + 0.5   # inches: 2 rows a scene, a title
    fig, axes = plt.subplots(2 * len(blocks), n, figsize=(width, height), squeeze=False)
    fig.subplots_adjust(left=0.6 / width, right=1.0 - 1.1 / width, top=1.0 - 0.75 / height,
                        bottom=0.1 / height, wspace=0.08, hspace=0.42)
    im = None
    for i, (name, exposure, panels) in enumerate(blocks):
        row_img, row_heat = axes[2 * i], axes[2 * i + 1]
        im = _draw(row_img, [row_heat], panels, exposure) or im
        for ax in list(row_img[len(panels):]) + list(row_heat[len(panels):]):
            ax.axis("off")
        row_img[0].text(-0.08, 0.5, f"{name}\nexposure {exposure:.3g}", fontsize=8,
                        ha="right", va="center", rotation=90, transform=row_img[0].transAxes)
    if im is not None:
        _colour_bar(fig, im, [1.0 - 0.9 / width, 0.3, 0.12 / width, 0.4])
    run = "volgi quick bench" if preset == "quick" else "volgi bench"
    fig.suptitle(f"{run}: path-traced truth, the denoised rival and the slicer "
                 "modes; under each, its error against the truth", fontsize=10, y=0.995)
    return save_figure(fig, path, dpi=90)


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
