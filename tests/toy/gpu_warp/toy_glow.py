"""The Warp twin of ``tests/toy/cpu_reference/toy_glow.py`` (a toy light model
written from ``docs/ADDING_A_METHOD.md`` alone): Kniss's kernel set with its
own ``in_scattered`` and a grid ``V = 1 / (1 + sigma_t)`` filled every frame by
``precompute``."""
from dataclasses import replace

from gpu_warp.device import init_warp
from gpu_warp.geometry import FrameConsts
from gpu_warp.kernel_spec import KernelSpec, LightSlots, ModelParams, build_once
from gpu_warp.light_buffer import LightState
from gpu_warp.medium_grid import MediumGrid
from gpu_warp.light_models import model_consts
from gpu_warp.sampling import trilinear
from gpu_warp.shading import P_INDIRECT
from volgi.registry import register_light_model

wp = init_warp()


@wp.kernel(enable_backward=False)
def glow_grid_kernel(medium: MediumGrid, volume: wp.array3d(dtype=wp.vec3)):
    """:func:`tests.toy.cpu_reference.toy_glow.glow_grid`, one thread per voxel."""
    z, y, x = wp.tid()
    volume[z, y, x] = wp.vec3(1.0 / (1.0 + medium.sigma_t[z, y, x]))


@build_once
def make_in_scattered(k: KernelSpec):
    LDT = k.light_dtype

    @wp.func
    def in_scattered(fc: FrameConsts, mp: ModelParams, D: wp.array3d(dtype=LDT),
                     I: wp.array3d(dtype=LDT), slot: int, i: int, tu: float, tv: float,
                     L_direct: wp.vec3, albedo: wp.vec3, p_phase: float,
                     phase_table: wp.array2d(dtype=float), p: int,
                     tap_lookup: wp.array3d(dtype=float), g: wp.vec3,
                     volume: wp.array3d(dtype=wp.vec3)):
        grid = trilinear(volume, g[0], g[1], g[2])
        return p_phase * L_direct + (mp.coef[0] * P_INDIRECT) * grid      # coef[0]: gain

    return in_scattered


@register_light_model("warp", "toy_glow")
class GlowLight(LightState):
    name = "toy_glow"
    in_scattered = staticmethod(make_in_scattered)

    @classmethod
    def slots(cls, k: KernelSpec, n: int, version: int, shape: tuple) -> LightSlots:
        return replace(LightState.slots(k, n, version, shape), volume=tuple(shape))

    @staticmethod
    def precompute(rd) -> None:
        wp.launch(glow_grid_kernel, dim=rd.volume.shape, device=rd.device,
                  inputs=[rd.grid, rd.volume])

    @staticmethod
    def consts(method: str, params, phase) -> ModelParams:
        return model_consts(method, params, phase)
