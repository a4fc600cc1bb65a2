"""The pilot path trace of the error-budget planner's scene statistics.

Two tiny path traces (:data:`PILOT_SIDE` pixels a side, :data:`PILOT_SPP`
samples per pixel; a few milliseconds once Warp's kernels are compiled) give
what the medium alone cannot: the share of the light that scattered more than
once (``1 - single / all``, the second trace stopping after one scattering
event) and the path tracer's relative noise at one sample per pixel. It renders
through :func:`volgi.render.render`, so it sits in the API layer beside it.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from .medium import GridMedium
from .render import render
from .scene import Scene
from .scene_stats import SceneStats, scene_stats

PILOT_SIDE = 16
PILOT_SPP = 32
PILOT_SEED = 104729


def pilot(scene: Scene, medium: GridMedium, backend: str = "warp") -> tuple[float, float]:
    """``(ms_fraction, path_noise)`` from two small path traces (module docstring)."""
    small = scene.with_camera(width=PILOT_SIDE, height=PILOT_SIDE)
    runs = [render(small, "pathtrace", backend, medium=medium, spp=PILOT_SPP, seed=PILOT_SEED,
                   **kw) for kw in ({}, {"max_depth": 1})]
    total, single = (float(r.image.sum()) for r in runs)
    if total <= 0.0:
        return 0.0, 0.0
    noise = float(runs[0].info.get("rel_error", 0.0))
    noise = noise * np.sqrt(PILOT_SPP) if np.isfinite(noise) else 0.0
    return float(np.clip(1.0 - single / total, 0.0, 1.0)), float(noise)


def planning_stats(scene: Scene, medium: GridMedium, backend: str = "warp") -> SceneStats:
    """:func:`volgi.scene_stats.scene_stats` with the pilot's two statistics."""
    ms, noise = pilot(scene, medium, backend)
    return replace(scene_stats(scene, medium), ms_fraction=ms, path_noise=noise)
