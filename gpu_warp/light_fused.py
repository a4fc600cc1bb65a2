"""Kernel version 3, indirect light: the light pass of several slices per launch.

The indirect light of slice ``i + 1`` blurs slice ``i``'s over a few texels
(Kniss's ``blur(I) (1 - alpha_indirect)``, ``multiple_ec``'s ``scatter_light``),
so version 2 launches one kernel per slice: ``N`` launches on the critical path.
Here one launch carries ``S`` slices for a block of ``T x T`` texels:

- the block loads slot ``i0`` of ``I`` over its tile and a halo of ``S h``
  texels (``W = T + 2 S h`` a side; ``h`` texels per slice, 1 at the
  benchmark's 0.2-texel blur) into shared memory (``wp.tile_zeros``,
  ``storage="shared"``, two ping-pong halves);
- slice ``i0 + j`` is computed over the tile minus ``(j + 1) h`` texels of halo
  (each slice's taps reach less than ``h`` texels, so what slice ``j + 1`` reads
  of slice ``j`` lies inside what the block computed), per texel exactly as version 2's
  ``draw_slice_light_view_kernel`` / ``next_slice_kernel`` (same functions, the
  bilinear taps read from the tile: :func:`tile_bilinear3`), and its interior
  ``T x T`` is written to slot ``i0 + j + 1`` of ``I``;
- texels are handed to threads by ``wp.tile_scatter_masked`` (a block barrier
  per write) and read by ``wp.tile_extract``; with one lane per block (Warp's
  CPU device) the same code walks every texel in turn.

The halo recompute costs ``mean_j (T + 2 (S - 1 - j))^2 / T^2`` of the work
(2.2x at ``T = 16, S = 8``) for ``N / S`` launches instead of ``N``. The direct
light of these models comes from the scan (:mod:`gpu_warp.light_scan`), read
here for ``multiple_ec``'s scattered source.

Valid while every tap lands within ``h`` texels of its texel
(:meth:`FusedIndirect.fits`; ``h`` is chosen from the blur of the scene the
renderer is built for); a frame whose blur reaches further takes version 2's
per-slice launches.
"""
import numpy as np

from .device import init_warp
from .frame import LightTexels
from .geometry import FrameConsts
from .kernel_spec import KernelSpec, ModelParams, build_once
from .medium_grid import MediumGrid
from .sampling import store

wp = init_warp()

#: how far short of the halo ``h`` (texels per slice) a tap must land: the
#: margin for the float32 rounding of ``tu + du`` at ``tu`` up to a few thousand
REACH_MARGIN = 0.01


def halo_for(reach: float) -> int:
    """Texels of halo per slice for taps reaching ``reach`` texels: at least 1,
    and more than ``reach`` by :data:`REACH_MARGIN`."""
    return max(1, int(np.floor(reach + REACH_MARGIN)) + 1)


@build_once
def make_propagate_slices_kernel(k: KernelSpec, tile: int, slices: int, halo: int):
    """Build ``propagate_slices_kernel``: ``slices`` slices of the indirect
    light pass for ``tile x tile`` texels per block, ``halo`` texels per slice."""
    LDT, T, S, h = k.light_dtype, int(tile), int(slices), int(halo)
    H = S * h
    W = T + 2 * H                           # the tile and its halo, a side
    WW = W * W
    TWO_WW = wp.constant(2 * WW)
    indirect_step = k.light_model.indirect_step(k)

    @wp.kernel(enable_backward=False, module="unique", launch_bounds=block_threads(tile, slices, halo),
               module_options={"block_dim": block_threads(tile, slices, halo)})
    def propagate_slices_kernel(fcs: wp.array(dtype=FrameConsts), i0: int, sigma: k.sigma_type,
                                medium: MediumGrid, tex: LightTexels, D: wp.array3d(dtype=LDT),
                                I: wp.array3d(dtype=LDT), tap_prop: wp.array3d(dtype=float),
                                models: wp.array(dtype=ModelParams)):
        """Block ``blk``: slot ``i0`` of ``I`` over its tile and halo, then
        slices ``i0 .. i0 + S - 1``, writing slots ``i0 + 1 .. i0 + S``."""
        blk, lane = wp.tid()
        bd = wp.block_dim()
        fc = fcs[0]
        mp = models[0]
        res_u = fc.light.res_u
        res_v = fc.light.res_v
        tiles_u = (res_u + T - 1) // T
        by = blk // tiles_u
        ox = (blk - by * tiles_u) * T - H       # buffer texel of tile element (0, 0)
        oy = by * T - H
        t = wp.tile_zeros(shape=(TWO_WW,), dtype=wp.vec3, storage="shared")
        for it in range((WW + bd - 1) // bd):
            e = it * bd + lane
            a = ox + e % W
            b = oy + e // W
            ok = e < WW and a >= 0 and a < res_u and b >= 0 and b < res_v
            v = wp.vec3(0.0)
            if ok:
                q = b * res_u + a
                v = wp.vec3(float(I[i0, q, 0]), float(I[i0, q, 1]), float(I[i0, q, 2]))
            wp.tile_scatter_masked(t, e, v, ok)
        for j in range(wp.min(S, fc.n_slices - i0)):
            src = (j % 2) * WW
            m = (j + 1) * h                      # halo still valid after slice j
            side = W - 2 * m
            for it in range((side * side + bd - 1) // bd):
                e = it * bd + lane
                lx = m + e % side
                ly = m + e // side
                a = ox + lx
                b = oy + ly
                ok = e < side * side and a >= 0 and a < res_u and b >= 0 and b < res_v
                v = wp.vec3(0.0)
                if ok:
                    v = indirect_step(fc, mp, t, src, ox, oy, W, a, b, i0 + j, sigma, medium,
                                      tex, D, tap_prop)
                    if wp.static(k.light_half):
                        v = wp.vec3(float(wp.float16(v[0])), float(wp.float16(v[1])),
                                    float(wp.float16(v[2])))
                    if lx >= H and lx < H + T and ly >= H and ly < H + T:
                        for c in range(3):
                            store(I, i0 + j + 1, b * res_u + a, c, v[c])
                wp.tile_scatter_masked(t, WW - src + ly * W + lx, v, ok)

    return propagate_slices_kernel


def block_threads(tile: int, slices: int, halo: int) -> int:
    """Threads per block on CUDA: one per texel of the widest slice (the tile
    and its halo less one slice's), in whole warps, at most 1024."""
    side = int(tile) + 2 * (int(slices) - 1) * int(halo)
    return min(1024, -(-side * side // 32) * 32)


class FusedIndirect:
    """The indirect light pass of every slice in ``ceil(N / S)`` launches of
    ``propagate_slices_kernel`` (``S`` = ``slices`` per launch, ``tile`` x
    ``tile`` texels a block, the halo for taps reaching ``reach`` texels)."""

    def __init__(self, k: KernelSpec, n_slices: int, res: int, device: str, tile: int = 16,
                 slices: int = 8, reach: float = 0.0):
        self.tile, self.slices, self.n, self.device = int(tile), int(slices), int(n_slices), device
        self.halo = halo_for(reach)
        self.kernel = make_propagate_slices_kernel(k, self.tile, self.slices, self.halo)
        self.blocks = (-(-int(res) // self.tile)) ** 2
        self.block_dim = block_threads(self.tile, self.slices, self.halo)
        self.launches = -(-self.n // self.slices)

    @staticmethod
    def reach(k: KernelSpec, fc, params, tap_prop_host) -> float:
        """The farthest tap of a frame, in texels: the largest offset of the
        ``(N, K, 2)`` table times the radius the kernel scales it by (1 for
        Kniss's table, none without a blur while propagating; ``multiple_ec``'s
        bound ``c_r ds / min(du, dv)``)."""
        unit = k.light_model.blur_unit(k, fc, params)
        off = np.asarray(tap_prop_host, np.float64)
        return float(np.sqrt((off ** 2).sum(-1)).max(initial=0.0)) * unit

    def fits(self, reach: float) -> bool:
        """Whether taps reaching ``reach`` texels stay inside this halo."""
        return reach + REACH_MARGIN < self.halo

    def launch(self, fcs, sigma, grid, texels, D, I, tap_prop, models):
        for i0 in range(0, self.n, self.slices):
            wp.launch_tiled(self.kernel, dim=[self.blocks], device=self.device,
                            block_dim=self.block_dim,
                            inputs=[fcs, i0, sigma, grid, texels, D, I, tap_prop, models])
