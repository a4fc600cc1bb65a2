"""A light-state method's kernels loaded without its light's solve (issue 29).

The pilots' warm thread (:meth:`volgi.pilots._Pilots.start_warm`) renders each
candidate method's first, untimed frame beside the pilot truth, so that Warp's
module loads stay out of the timed pilots. For ``diffusion`` and
``photon_grid`` that first frame would also solve the light (1.3-1.8 s for
``diffusion`` on the head here), which the timed pilot then solves again. So
their first frame renders a copy of the medium at most :data:`SIDE` voxels a
side, on a renderer of its own: the same kernels load, the solve takes
milliseconds, and the scene's renderer keeps no light state from it.
"""
from __future__ import annotations

import dataclasses
import math

from .render import Renderer

#: the longest side of the copy a light-state method warms on
SIDE = 8


def tiny_medium(medium, side: int = SIDE):
    """``medium`` subsampled to at most ``side`` voxels a side (the same fields:
    albedo and emission grids stay grids, so the same kernels are chosen)."""
    k = max(1, math.ceil(max(medium.sigma_t.shape) / side))
    cut = (slice(None, None, k),) * 3

    def sub(a):
        return None if a is None else a[cut].copy()
    return dataclasses.replace(medium, sigma_t=sub(medium.sigma_t), albedo=sub(medium.albedo),
                               emission=sub(medium.emission))


def warm_light_state(scene, medium, backend: str, plan, size: tuple) -> None:
    """``plan``'s method's first frame at ``size``, on :func:`tiny_medium`."""
    sc = scene.with_camera(width=size[0], height=size[1]).with_render(**plan.scene_changes())
    Renderer(sc, backend, medium=tiny_medium(medium)).render(plan.method, scene=sc)
