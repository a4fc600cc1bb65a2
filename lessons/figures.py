"""Pictures the lessons draw that are not renders: the half-angle geometry in 3-D.

:func:`half_angle_geometry` draws, with pyvista offscreen, the volume's box,
the camera and its view direction, the light's direction of travel, the half
vector and a few slice planes clipped to the box, for each setup side by side
(the seed's "half angle slicing" figure, from the student's own vectors).
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable, Sequence

import numpy as np


def _slice_polygon(pv, box_min, box_max, normal, offset):
    """The polygon where the plane ``dot(normal, x) = offset`` cuts the box."""
    lo, hi = np.asarray(box_min, float), np.asarray(box_max, float)
    grid = pv.ImageData(dimensions=(2, 2, 2), spacing=tuple(hi - lo), origin=tuple(lo))
    n = np.asarray(normal, float)
    return grid.slice(normal=tuple(n), origin=tuple(n * offset))


def half_angle_geometry(path, setups: Sequence[tuple[str, np.ndarray, np.ndarray]],
                        calc_vectors: Callable, slice_planes: Callable, *, n_slices: int = 5,
                        box=((-1.0, -0.6, -0.8), (1.0, 0.6, 0.8)), size=(1300, 620)) -> Path:
    """Draw each setup ``(title, eye_position, w_l)`` in its own panel.

    The camera looks at the box's centre from ``eye_position``; ``calc_vectors``
    and ``slice_planes`` (the student's or the reference's) place ``h`` and the
    planes. Slices are coloured from first (yellow) to last (purple) in light
    order, so the panels show the light meeting them first to last and the eye
    doing the same (light behind the viewer) or the opposite (light facing it).

    Returns the PNG's path.
    """
    import pyvista as pv

    box_min, box_max = box
    plotter = pv.Plotter(off_screen=True, shape=(1, len(setups)), window_size=size,
                         border=False)
    cmap = [np.array(c) for c in ((0.99, 0.86, 0.2), (0.95, 0.55, 0.2), (0.85, 0.3, 0.35),
                                  (0.6, 0.2, 0.5), (0.35, 0.15, 0.55))]
    for col, (title, eye, w_l) in enumerate(setups):
        plotter.subplot(0, col)
        eye = np.asarray(eye, float)
        d_v = -eye / np.linalg.norm(eye)
        w = np.asarray(w_l, float) / np.linalg.norm(w_l)
        h, front = calc_vectors(d_v, w)
        h = np.asarray(h, float)
        s, _ = slice_planes(h, box_min, box_max, n_slices)
        plotter.add_mesh(pv.Box(bounds=(box_min[0], box_max[0], box_min[1], box_max[1],
                                        box_min[2], box_max[2])),
                         style="wireframe", color="black", line_width=2)
        for k, s_k in enumerate(np.asarray(s, float)):
            plotter.add_mesh(_slice_polygon(pv, box_min, box_max, h, s_k),
                             color=tuple(cmap[k * len(cmap) // len(s)]), opacity=0.55)
        plotter.add_mesh(pv.Sphere(radius=0.08, center=tuple(eye)), color="royalblue")
        plotter.add_mesh(pv.Arrow(start=tuple(eye), direction=tuple(d_v), scale=1.2),
                         color="royalblue")
        src = -2.6 * w
        plotter.add_mesh(pv.Arrow(start=tuple(src), direction=tuple(w), scale=1.2), color="gold")
        plotter.add_mesh(pv.Arrow(start=(0.0, 0.0, 0.0), direction=tuple(h), scale=1.4),
                         color="crimson")
        plotter.add_point_labels(np.array([eye + 0.15, src - 0.1 * w, 1.05 * h]),
                                 ["eye, d_v", "light, w_l", "h"], font_size=14,
                                 point_size=1, shape_opacity=0.0, always_visible=True)
        order = "front to back (under)" if front else "back to front (over)"
        plotter.add_text(f"{title}\neye composites {order}", font_size=11, position="lower_left")
        plotter.camera_position = [(2.5, 8.5, 4.5), (0.0, 0.0, 1.0), (0.0, 0.0, -1.0)]
        plotter.camera.zoom(0.85)
    plotter.set_background("white")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    plotter.screenshot(str(path))
    plotter.close()
    return path
