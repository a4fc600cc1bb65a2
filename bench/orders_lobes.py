"""A lever measured by order, not a method: ``photon_grid`` with one eye lobe per order group.

``photon_grid`` fits one HG lobe per cell to every photon deposited there
(:mod:`gpu_warp.photon_grid`, the eye pass). The order split of
:mod:`bench.orders` shows where that costs: lit from the front, the order-2
light in a cell runs along the light, away from the camera, and the orders 3+
are nearly diffuse; one lobe fitted to both is too forward for the orders 3+,
which then send too little light back to the camera (the front-lit blob's
orders 3+ at 0.91x the reference's, however many photons and cells).

:func:`two_lobes_split` keeps the order-2 deposits and the orders-3+ deposits in
two grids, each with its own lobe, from the same photons as ``photon_grid``
(the grid of a ``max_depth`` 2 trace and that of a full trace, same seed,
subtracted: a photon's first two collisions are the same in both), and
gathers each with the backend's own eye pass. The same photon pass, twice the
grid memory and two eye passes. Warp backends only (``warp``, ``warp-cpu``).
Built in since as ``photon_grid``'s ``lobes=2`` (its default: one trace into two
grid sets, one eye pass); this stays as the check that the two agree
(``tests/test_orders.py``).
"""
from __future__ import annotations

import dataclasses

import numpy as np
import warp as wp

from gpu_warp.photon_grid import eye_image, trace_photons
from volgi.photon_grid import PhotonGrids, PhotonSettings, frame_seed
from volgi.render import Renderer


def _minus(a, b):
    """``a - b`` of two device arrays, on ``a``'s device."""
    return wp.array(a.numpy() - b.numpy(), dtype=a.dtype, device=a.device)


def order_grids(rd: Renderer, scene, settings: PhotonSettings):
    """``(order 2, orders 3+)`` photon grids of ``photon_grid``'s own photons
    (one subset: ``refresh`` 1) on the renderer's resident medium, each traced
    into one grid set (``lobes`` 1; ``lobes=2`` is this split built in)."""
    settings = dataclasses.replace(settings, lobes=1)
    state = rd.state
    seed = frame_seed(settings.seed, 0)       # GridCache's seed of its one subset
    lookups = wp.zeros(1, dtype=wp.int64, device=state.device)
    g2 = trace_photons(scene.with_render(max_depth=2), state, settings, settings.photons, seed,
                       lookups)
    full = trace_photons(scene, state, settings, settings.photons, seed, lookups)
    g3 = PhotonGrids(_minus(full.C, g2.C), _minus(full.D, g2.D), _minus(full.W2, g2.W2), full.M)
    return g2, g3


def two_lobes_split(rd: Renderer, scene, **options):
    """The parts of ``photon_grid`` with a lobe per order group: order 1 its
    ``shadowed``, order 2 the eye pass of the order-2 grid (``photon_grid``'s
    own order 2), orders 3+ the eye pass of the orders-3+ grid with its own
    lobe. ``options``: ``photons``, ``grid``, ``lobe``, ``seed``."""
    from .orders import split_from_depths   # bench -> bench: orders imports this module
    settings = PhotonSettings.from_options(scene, dict(options))
    single = np.asarray(rd.render("photon_grid", scene=scene.with_render(max_depth=1),
                                  **options).image, np.float64)
    g2, g3 = order_grids(rd, scene, settings)
    e2 = np.asarray(eye_image(scene, rd.state, g2, settings), np.float64)
    e3 = np.asarray(eye_image(scene, rd.state, g3, settings), np.float64)
    s = split_from_depths(single, single + e2, single + e2 + e3)
    s.info = {"options": dict(options), "lever": "a lobe per order group (2; 3+)"}
    return s
