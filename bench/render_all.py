"""Render every built-in scene in every slicer mode, plus contact sheets.

One exposure per scene (stated on the sheet) so the modes of a scene compare
directly: it maps the 99.5th percentile of the brightest mode to 0.9.
"""
from __future__ import annotations

import os
from pathlib import Path

import matplotlib
import numpy as np
from tqdm import tqdm

from volgi.imageio import _atomic_target, save_png, to_srgb_float
from volgi.registry import SLICER_METHODS as SLICER_MODES
from volgi.render import render
from volgi.scene_io import load_scene
from volgi.scenes import builtin_scenes
from volgi.transfer_functions import prepare_medium


def scene_exposure(images) -> float:
    """Exposure mapping the 99.5th percentile of the brightest image to 0.9."""
    hi = max(float(np.percentile(im, 99.5)) for im in images)
    return 0.9 / hi if hi > 0 else 1.0


def contact_sheet(path: Path, rows, exposure_by_row, title: str = "") -> Path:
    """Save a grid of sRGB images with labels; ``rows`` is a list of
    ``(row_label, [(label, image), ...])``."""
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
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
    path = Path(path)
    tmp = _atomic_target(path, ".png")
    try:
        fig.savefig(tmp, dpi=90, format="png")
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        if tmp.exists():
            tmp.unlink()
    return path


def render_all(out: Path, backend: str = "numpy", size=None, slices=None, progress=True,
               scenes=None, modes=SLICER_MODES) -> list[Path]:
    """Render ``scenes`` (default: all built-ins) in ``modes`` to ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written, rows, exps = [], [], []
    items = builtin_scenes()
    names = scenes or list(items)
    it = names
    if progress:
        it = tqdm(names, desc="scenes")
    for name in it:
        scene = load_scene(items[name])
        if size:
            scene = scene.with_camera(width=size, height=size)
        if slices:
            scene = scene.with_render(slices=slices)
        medium = prepare_medium(scene)
        imgs = []
        for m in modes:
            imgs.append((m, render(scene, m, backend, medium=medium).image))
        exp = scene_exposure([im for _, im in imgs])
        for m, im in imgs:
            written.append(save_png(out / f"{name}_{m}.png", im, exposure=exp))
        rows.append((name, imgs))
        exps.append(exp)
    written.append(contact_sheet(out / "contact_sheet.png", rows, exps,
                                 title=f"volgi: built-in scenes x slicer modes ({backend})"))
    return written
