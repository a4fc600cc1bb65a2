"""Render every built-in scene in every slicer mode, plus contact sheets.

One exposure per scene (stated on the sheet) so the modes of a scene compare
directly: it maps the 99.5th percentile of the brightest mode to 0.9.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from volgi.imageio import save_png
from volgi.registry import SLICER_METHODS as SLICER_MODES
from volgi.render import render
from volgi.scene_io import load_scene
from volgi.scenes import builtin_scenes
from volgi.transfer_functions import prepare_medium

from .contact import image_grid


def scene_exposure(images) -> float:
    """Exposure mapping the 99.5th percentile of the brightest image to 0.9."""
    hi = max(float(np.percentile(im, 99.5)) for im in images)
    return 0.9 / hi if hi > 0 else 1.0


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
        from tqdm import tqdm   # the progress bar's library loads only when it is shown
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
    written.append(image_grid(out / "contact_sheet.png", rows, exps,
                              title=f"volgi: built-in scenes x slicer modes ({backend})"))
    return written
