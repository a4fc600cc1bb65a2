"""A coarse majorant grid for the path tracer's delta and ratio tracking.

Delta tracking with one global majorant (the densest voxel's extinction) makes
a path pay for the densest voxel everywhere: in the empty margin of a cloud's
box, a flight of length ``l`` costs ``sigma_max l`` lookups for nothing. Here
the box is cut into blocks of ``block`` voxels a side, each with the largest
extinction any point inside it can interpolate; a ray walks the blocks with a
3-D DDA (Amanatides and Woo) and draws its tentative collisions block by block
with that block's majorant. The exponential distribution is memoryless, so
restarting the draw at every block boundary with the new rate is exact: the
estimator is the same unbiased one, and only its cost changes. Empty blocks
cost nothing.

Where a block's majorant is dense on the scale of one voxel (``sigma_max x
voxel > regular_depth``, :data:`REGULAR_DEPTH`), the walk inside that block
switches to regular tracking (:mod:`gpu_warp.regular_tracking`): the exact
optical depth of each cell of trilinear extinction, one lookup per cell,
instead of ``sigma_max x length`` null collisions. Both are exact, so the
estimator stays unbiased; only the cost (and, for transmittance, the
variance) changes.

A point's trilinear footprint reaches the voxel centres on either side of it,
so a block's majorant is the maximum over the block dilated by one voxel,
reduced on the device (:func:`majorant_grid_kernel`; its NumPy twin is
:func:`cpu_reference.majorant.majorant_grid`). With ``block`` at least the volume's largest side
there is one block and this is the global majorant.
"""
from __future__ import annotations

import functools
import math

import numpy as np

from volgi.medium import GridMedium

from .device import init_warp
from .medium_grid import MediumGrid, sample_sigma_t
from .regular_tracking import regular_walk

wp = init_warp()

#: voxels per block side of the default grid, at least ...
DEFAULT_BLOCK = 8
#: ... and at most this many blocks along the longest side: a tracker pays a
#: grid step per block it crosses, and on an H100 at 512^2, 64 spp, cloud at
#: 512^3, 8-voxel blocks (64 a side) took 113 ms a frame, 64-voxel blocks 43 ms
#: and the global majorant 47 ms (1.35 and 15.3 lookups a sample); at 128^3,
#: 8-voxel 41.5 ms, 16-voxel 35.8 ms (bench/results/h100/majorant_blocks_2026-12-24/).
#: On this project's CPU (warp-cpu, 256^3, 32^2, 4 spp, alternating in one
#: process) 8- and 32-voxel blocks cost the same, 4.6 and 4.7 ms.
MAX_BLOCKS_PER_SIDE = 8
#: below this transmittance, ratio tracking plays Russian roulette
RR_THRESHOLD_T = 0.1
#: majorant optical depth per voxel above which a block is tracked regularly:
#: delta tracking pays about that many lookups per voxel, regular tracking one
#: per cell, so above a few the regular walk is cheaper. The built-in scenes
#: stay below it everywhere (densest: about 0.3 per voxel).
REGULAR_DEPTH = 4.0


@wp.struct
class MajorantGrid:
    """Per-block upper bounds of the achromatic extinction."""

    sigma_max: wp.array3d(dtype=float)   # (bz, by, bx), 1 / world unit
    box_min: wp.vec3                     # world (x, y, z)
    cell: wp.vec3                        # world size of a block, (x, y, z)
    inv_cell: wp.vec3
    dims: wp.vec3i                       # blocks along (x, y, z)
    regular_depth: float                 # sigma_max x voxel above which to track regularly
    voxel_min: float                     # smallest voxel side, world units


@wp.kernel(enable_backward=False)
def majorant_grid_kernel(sigma: wp.array3d(dtype=float), block: int,
                         out: wp.array3d(dtype=float)):
    """One thread per block: the maximum of ``sigma`` over the block dilated by
    one voxel on every side (clamped at the border), the device twin of
    :func:`cpu_reference.majorant.majorant_grid`."""
    bz, by, bx = wp.tid()
    nz = sigma.shape[0]
    ny = sigma.shape[1]
    nx = sigma.shape[2]
    z0 = wp.max(bz * block - 1, 0)
    z1 = wp.min((bz + 1) * block + 1, nz)
    y0 = wp.max(by * block - 1, 0)
    y1 = wp.min((by + 1) * block + 1, ny)
    x0 = wp.max(bx * block - 1, 0)
    x1 = wp.min((bx + 1) * block + 1, nx)
    m = float(0.0)
    for k in range(z0, z1):
        for j in range(y0, y1):
            for i in range(x0, x1):
                m = wp.max(m, sigma[k, j, i])
    out[bz, by, bx] = m


def majorant_grid_device(sigma, block: int):
    """``(bz, by, bx)`` block majorants of the device extinction ``sigma``
    (``wp.array3d``, ``(z, y, x)``) on its own device, by
    :func:`majorant_grid_kernel`; nothing crosses to the host."""
    shape = tuple(int(s) for s in sigma.shape)
    if min(shape) == 0:
        return wp.zeros((1, 1, 1), dtype=float, device=sigma.device)
    nb = tuple(-(-s // block) for s in shape)
    out = wp.empty(nb, dtype=float, device=sigma.device)
    wp.launch(majorant_grid_kernel, dim=nb, inputs=[sigma, int(block), out],
              device=sigma.device)
    return out


def majorant_grid(sigma_t: np.ndarray, block: int, device: str = "cpu") -> np.ndarray:
    """:func:`majorant_grid_device` of a host ``sigma_t``, read back (studies
    and tests; a renderer keeps the device array)."""
    sig = wp.array(np.ascontiguousarray(sigma_t, np.float32), dtype=float, device=device)
    return majorant_grid_device(sig, max(int(block), 1)).numpy()


def block_side(shape, block: int) -> int:
    """Voxels per block side for a ``(z, y, x)`` grid: ``block``, raised so
    that the longest side has at most :data:`MAX_BLOCKS_PER_SIDE` blocks,
    capped at the largest side; ``block <= 0`` means one block (the global
    majorant)."""
    largest = max(max(shape), 1)
    if block <= 0:
        return largest
    return min(max(int(block), math.ceil(largest / MAX_BLOCKS_PER_SIDE)), largest)


def upload_majorant(medium: GridMedium, device: str, block: int = DEFAULT_BLOCK,
                    regular_depth: float = REGULAR_DEPTH, sigma=None) -> MajorantGrid:
    """The majorant grid of ``medium`` on ``device``, reduced there from the
    device extinction ``sigma`` (uploaded here when not given); ``block <= 0``
    means one block (the global majorant); ``regular_depth`` 0 tracks every
    non-empty block regularly, ``inf`` none."""
    shape = medium.sigma_t.shape
    block = block_side(shape, block)
    if sigma is None:
        sigma = wp.array(np.ascontiguousarray(medium.sigma_t, np.float32), dtype=float,
                         device=device)
    grid = majorant_grid_device(sigma, max(block, 1))     # (bz, by, bx)
    g = MajorantGrid()
    g.sigma_max = grid
    vox = np.asarray(medium.voxel_size, np.float64)
    cell = vox * block
    g.box_min = wp.vec3(*[float(v) for v in medium.box_min])
    g.cell = wp.vec3(*cell.tolist())
    g.inv_cell = wp.vec3(*(1.0 / cell).tolist())
    g.dims = wp.vec3i(int(grid.shape[2]), int(grid.shape[1]), int(grid.shape[0]))
    g.regular_depth = float(min(regular_depth, 3.0e38))
    g.voxel_min = float(vox.min())
    return g


@wp.func
def free_flight_step(t: float, dt: float):
    """``t + dt`` that always moves forward: in float32 a step far below the
    spacing of floats at ``t`` would round back to ``t`` and never leave; the
    floor of two ulps (``t 2^-22``) keeps every step finite and forward."""
    return wp.max(t + dt, t + wp.abs(t) * 2.384185791015625e-07 + 1.0e-30)


@wp.func
def _axis_setup(o: float, d: float, lo: float, cell: float, idx: int):
    """DDA along one axis: ``(t of the next block boundary, t per block, step)``."""
    if d > 0.0:
        return (lo + float(idx + 1) * cell - o) / d, cell / d, 1
    if d < 0.0:
        return (lo + float(idx) * cell - o) / d, -cell / d, -1
    return 1.0e30, 1.0e30, 0


def needs_regular(medium: GridMedium, regular_depth: float = REGULAR_DEPTH) -> bool:
    """Whether any block of ``medium`` can be dense enough to be tracked
    regularly: its densest voxel (``sigma_t_max``, already at the largest
    channel's extinction) deeper than ``regular_depth`` per voxel. Where none can, the tracker is built
    without the regular walk (:func:`make_track`)."""
    return float(medium.sigma_t_max) * float(np.min(medium.voxel_size)) > regular_depth


@functools.lru_cache(maxsize=None)
def make_track(regular: bool):
    """Build ``track``; ``regular`` False leaves the regular walk out, for
    media where :func:`needs_regular` says no block reaches it: a kernel pays
    registers for every branch it holds, taken or not."""

    @wp.func
    def track(m: MediumGrid, g: MajorantGrid, o: wp.vec3, d: wp.vec3, t0: float, t1: float,
              scale: float, state: wp.uint32, ratio: int):
        """Walk ``o + t d`` over ``(t0, t1)`` block by block for extinction
        ``scale * sigma_t``.

        ``ratio == 0``: delta tracking, stops at the first real collision.
        ``ratio == 1``: ratio tracking, multiplies the transmittance by
        ``1 - sigma / majorant`` at every tentative collision (Russian roulette
        below :data:`RR_THRESHOLD_T`). Returns ``(collided, t, T, state, lookups)``.
        """
        q = wp.cw_mul(o + t0 * d - g.box_min, g.inv_cell)
        ix = wp.clamp(int(wp.floor(q[0])), 0, g.dims[0] - 1)
        iy = wp.clamp(int(wp.floor(q[1])), 0, g.dims[1] - 1)
        iz = wp.clamp(int(wp.floor(q[2])), 0, g.dims[2] - 1)
        tnx, tsx, sx = _axis_setup(o[0], d[0], g.box_min[0], g.cell[0], ix)
        tny, tsy, sy = _axis_setup(o[1], d[1], g.box_min[1], g.cell[1], iy)
        tnz, tsz, sz = _axis_setup(o[2], d[2], g.box_min[2], g.cell[2], iz)
        t = t0
        T = float(1.0)
        n_look = int(0)
        while True:
            t_exit = wp.min(wp.min(wp.min(tnx, tny), tnz), t1)
            mu = scale * g.sigma_max[iz, iy, ix]
            dense = int(0)
            if wp.static(regular):      # compiled in only where some block needs it
                if mu * g.voxel_min > g.regular_depth:
                    dense = 1
                    status, t_hit, T, state, n_reg = regular_walk(m, o, d, t, t_exit, scale,
                                                                  ratio, T, RR_THRESHOLD_T, state)
                    n_look += n_reg
                    if status == 1:
                        return int(1), t_hit, T, state, n_look
                    if status == 2:
                        return int(0), t1, 0.0, state, n_look
            if dense == 0 and mu > 0.0:
                while True:
                    t = free_flight_step(t, -wp.log(1.0 - wp.randf(state)) / mu)
                    if t >= t_exit:
                        break
                    n_look += 1
                    sigma = scale * sample_sigma_t(m, o + t * d)
                    if ratio == 0:
                        if wp.randf(state) * mu < sigma:
                            return int(1), t, T, state, n_look
                    else:
                        T *= 1.0 - sigma / mu
                        if T < RR_THRESHOLD_T:
                            if wp.randf(state) * RR_THRESHOLD_T >= T:
                                return int(0), t1, 0.0, state, n_look
                            T = RR_THRESHOLD_T
            t = wp.max(t_exit, t0)          # memoryless: draw afresh at the boundary
            if t_exit >= t1:
                break
            if tnx <= tny and tnx <= tnz:
                ix += sx
                tnx += tsx
                if ix < 0 or ix >= g.dims[0]:
                    break
            elif tny <= tnz:
                iy += sy
                tny += tsy
                if iy < 0 or iy >= g.dims[1]:
                    break
            else:
                iz += sz
                tnz += tsz
                if iz < 0 or iz >= g.dims[2]:
                    break
        return int(0), t1, T, state, n_look

    return track


#: the tracker with the regular walk, for media of any density
track = make_track(True)
