"""A toy light model, written from ``docs/ADDING_A_METHOD.md`` alone
(``tests/test_adding_a_method.py`` registers it): Kniss's direct light buffer
(``shadowed``) plus a view-independent 3-D grid of in-scattered light computed
before the first slice, the shape the grid methods take::

    in_scattered = p L_direct + gain P_INDIRECT V(x),   V = 1 / (1 + sigma_t)

per voxel, trilinear at the sample. Its Warp twin is
``tests/toy/gpu_warp/toy_glow.py``.
"""
from __future__ import annotations

from dataclasses import dataclass

from volgi.constants import P_INDIRECT

from cpu_reference.light_buffer import LightState
from cpu_reference.sampling import trilinear
from volgi.registry import register_light_model


def glow_grid(xp, sigma):
    """The grid ``V = 1 / (1 + sigma_t)``, ``(Z Y X, 3)``, from the flattened
    extinction (the Warp twin: ``glow_grid_kernel``)."""
    v = 1.0 / (1.0 + sigma)
    return xp.stack([v, v, v], axis=1)


@dataclass(frozen=True)
@register_light_model("cpu", "toy_glow")
class GlowLight:
    """The direct light ``D`` ``(Q, 1|3)`` and the grid ``V`` ``(Z Y X, 3)``."""

    D: object
    V: object
    params: dict
    I: object = None

    @classmethod
    def initial_light(cls, B, F, features, params: dict, scene):
        direct = LightState.initial_light(B, F, features, params, scene)
        return cls(direct.D, glow_grid(B.xp, F.medium.sigma), params)

    def direct(self, B, F, idx, t, tu, tv):
        return LightState.direct(self, B, F, idx, t, tu, tv)

    def in_scattered(self, B, F, i: int, idx, g, tu, tv, L_direct, albedo, p, scene):
        grid = trilinear(B.xp, self.V, F.medium.shape, g[0], g[1], g[2], channels=3)
        return p * L_direct + (self.params["gain"] * P_INDIRECT) * grid

    def next_slice(self, B, F, i: int, scene) -> "GlowLight":
        light = LightState(self.D, None).next_slice(B, F, i, scene)
        return GlowLight(light.D, self.V, self.params)

    def slots(self) -> dict:
        return {"light_buffer": self.D}

    @staticmethod
    def modelled(params) -> dict:
        return {}
