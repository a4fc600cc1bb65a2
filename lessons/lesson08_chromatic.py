"""Lesson 8 checker: chromatic attenuation of the indirect light (both of the
seed's parametrisations) and surface shading mixed with volume light.

Expected values: the float64 evaluation of each parametrisation's definition
(chromatic absorption: what the albedo does not scatter, ``(1 - albedo)
sigma_t``; transport colour: what the colour does not let through, ``sigma_t
(1 - colour)``) on the same float32 inputs; the blend's definition, weight
``weight * min(|grad| / g_ref, 1)``, with its limits (no gradient: volume
light; weight 0: volume light; a strong gradient at weight 1: surface light);
inside the renderer, the reference's renders of the wax block (both
parametrisations) and of the leaves.
"""
from __future__ import annotations

import numpy as np

import cpu_reference.shading as _shading
from volgi.render import render

from .checking import EPS32, Passed, Tolerance, call, compare, exact, matches
from .views import compare_images
from .plumbing import student_stages
from .scenes import builtin, leaves

__all__ = ["CHECKS", "check_indirect_extinction", "check_surface_blend", "check_render",
           "indirect_from", "blend_from"]

F32 = np.float32


def _indirect_cases(rng, P=64):
    sigma = rng.uniform(0, 20, P).astype(F32)
    sigma[:4] = 0.0
    albedo = rng.uniform(0, 1, (P, 3)).astype(F32)
    albedo[4:8] = 1.0                                            # white: nothing absorbed
    return [
        ("chromatic absorption, albedo per sample", sigma, albedo, None),
        ("chromatic absorption, one albedo for all", sigma, np.array([0.95, 0.6, 0.4], F32), None),
        ("transport colour", sigma, albedo, np.array([0.95, 0.6, 0.4], F32)),
        ("white transport colour (no attenuation)", sigma, albedo, np.ones(3, F32)),
    ]


def check_indirect_extinction(indirect_extinction, seed: int = 0) -> Passed:
    """``indirect_extinction(sigma_t, albedo, transport_colour=None) -> (P, 3)``.

    Tolerance: one subtraction and one product in float32, ``2 EPS32``
    relative (on ``sigma_t``'s scale: a subtraction near 1 loses nothing more)."""
    rng = np.random.default_rng(seed)
    tol = Tolerance(rtol=2 * EPS32, why="two float32 roundings")
    worst = 0.0
    for name, sigma, albedo, colour in _indirect_cases(rng):
        got = call("indirect_extinction", name, indirect_extinction, sigma.copy(), albedo.copy(),
                   None if colour is None else colour.copy())
        s64, a64 = sigma.astype(np.float64)[:, None], np.broadcast_to(albedo, (sigma.size, 3))
        want = s64 * (1.0 - (a64 if colour is None else colour.astype(np.float64)))

        def hint(idx, g, w, sigma=sigma, albedo=albedo, colour=colour):
            s, a = float(sigma[idx[0]]), float(np.broadcast_to(albedo, (sigma.size, 3))[idx])
            if colour is None:
                if matches(g, s * a, 1e-5):
                    return ("that is the scattering coefficient; the indirect light loses what "
                            "the albedo does not scatter")
                return None
            c = float(colour[idx[1]])
            if matches(g, s * c, 1e-5):
                return ("the transport colour is the light that survives; extinction removes "
                        "the rest of it")
            if matches(g, s * (1 - a), 1e-5):
                return "with a transport colour given, it replaces the albedo"
            return None
        comp = compare("indirect_extinction", name, "sigma_indirect", got, want, tol,
                       scale=np.broadcast_to(s64, want.shape), axes=("sample", "channel"),
                       inputs_at=lambda idx, sigma=sigma, albedo=albedo, colour=colour: {
                           "sigma_t": exact(sigma[idx[0]]),
                           "albedo": exact(np.broadcast_to(albedo, (sigma.size, 3))[idx[0]]),
                           "transport_colour": "None" if colour is None else exact(colour)},
                       hint=hint)
        worst = max(worst, comp.largest)
    return Passed("indirect_extinction", f"largest relative error {worst:.2g} (allowed "
                  f"{tol.describe()}), both parametrisations", worst)


def _blend_cases(rng, P=64):
    s_vol = rng.uniform(0, 1, (P, 3)).astype(F32)
    s_surf = rng.uniform(0, 1, (P, 3)).astype(F32)
    mag = rng.uniform(0, 3, (P, 1)).astype(F32)
    mag[:8] = 0.0                                                # homogeneous interior
    mag[8:16] = 10.0                                             # a strong surface
    return [(f"weight {w}, g_ref {g}", s_vol, s_surf, mag, g, w)
            for w in (0.0, 0.5, 1.0) for g in (1.0, 0.25)]


def check_surface_blend(surface_blend, seed: int = 0) -> Passed:
    """``surface_blend(s_volume, s_surface, grad_norm, g_ref, weight) -> (P, 3)``.

    Tolerance: a ratio, a clamp, two products and a sum in float32 on the
    scale of the larger shading: ``4 EPS32``."""
    rng = np.random.default_rng(seed)
    tol = Tolerance(rtol=4 * EPS32, why="float32 roundings")
    worst = 0.0
    for name, s_vol, s_surf, mag, g_ref, weight in _blend_cases(rng):
        got = call("surface_blend", name, surface_blend, s_vol.copy(), s_surf.copy(), mag.copy(),
                   g_ref, weight)
        w = weight * np.clip(mag.astype(np.float64) / g_ref, 0.0, 1.0)
        want = (1.0 - w) * s_vol + w * s_surf

        def hint(idx, g, wv, s_vol=s_vol, s_surf=s_surf, mag=mag, g_ref=g_ref, weight=weight):
            k, c = idx
            m, sv, ss = float(mag[k, 0]), float(s_vol[k, c]), float(s_surf[k, c])
            unclamped = weight * m / g_ref
            if matches(g, (1 - unclamped) * sv + unclamped * ss, 1e-5):
                return "the blend weight is at most 1: clamp the gradient's share"
            if m == 0 and not matches(g, sv, 1e-6):
                return "where there is no gradient there is no surface: volume light only"
            if matches(g, weight * ss + (1 - weight) * sv, 1e-5):
                return "the gradient's strength decides how much of a surface a sample is"
            if matches(g, (1 - w[k, 0]) * ss + w[k, 0] * sv, 1e-5):
                return "the weights are swapped: the gradient weight belongs to the surface light"
            return None
        comp = compare("surface_blend", name, "s", got, want, tol,
                       scale=np.maximum(np.abs(s_vol), np.abs(s_surf)), axes=("sample", "channel"),
                       inputs_at=lambda idx, s_vol=s_vol, s_surf=s_surf, mag=mag: {
                           "s_volume": exact(s_vol[idx[0]]), "s_surface": exact(s_surf[idx[0]]),
                           "grad_norm": exact(mag[idx[0], 0]), "g_ref": exact(g_ref),
                           "weight": exact(weight)},
                       hint=hint)
        worst = max(worst, comp.largest)
    return Passed("surface_blend", f"largest relative error {worst:.2g}; no gradient or weight 0 "
                  "volume light, a strong gradient at weight 1 surface light", worst)


# --- in the renderer -----------------------------------------------------------------------


def indirect_from(indirect_extinction):
    """The renderer's ``indirect_extinction(B, scene, sigma, albedo)`` calling the
    student's, with the scene's transport colour when it asks for one."""
    def stage(B, scene, sigma, albedo):
        med = scene.medium
        colour = None
        if med.indirect == "transport" and med.transport_colour is not None:
            colour = np.asarray(med.transport_colour, np.float32)
        out = indirect_extinction(np.asarray(sigma), np.asarray(albedo), colour)
        return B.asarray(np.asarray(out, np.float32))
    return stage


def blend_from(surface_blend):
    """The renderer's ``surface_shading`` with the student's blend: the surface
    term is the reference's Blinn-Phong alone (weight 1 and a vanishing
    ``g_ref`` make its own blend pick the surface light wherever there is a
    gradient), then the student mixes it with the volume light."""
    reference = _shading.surface_shading

    def stage(xp, grad, g_ref, w_l, d, albedo, E, L_direct, weight, s_volume, ambient=0.0):
        s_surf = reference(xp, grad, 1e-30, w_l, d, albedo, E, L_direct, 1.0,
                           xp.zeros_like(s_volume), ambient)
        mag = xp.sqrt(xp.sum(grad * grad, axis=-1, keepdims=True))               # (P, 1)
        return surface_blend(np.asarray(s_volume), np.asarray(s_surf), np.asarray(mag),
                             float(g_ref), float(weight))
    return stage


def check_render(indirect_extinction, surface_blend, size: int = 20) -> Passed:
    """The wax block lit from behind (chromatic absorption) and from the front
    (transport colour) in ``multiple`` with your indirect extinction, and the
    leaves in ``shadowed`` with your blend, against the reference's renders.

    Tolerance: ``4 (slices + 8) EPS32`` of the brightest pixel."""
    tol = Tolerance(rtol=4 * (size + 8) * EPS32, why="float32 roundings over the slices")
    worst = 0.0
    runs = [("wax lit from behind, chromatic absorption",) + builtin(
                "wax_back", pixels=size, slices=size, volume=size, light_buffer=size)
            + ("multiple", {"indirect_extinction": indirect_from(indirect_extinction)}),
            ("wax lit from the front, transport colour",) + builtin(
                "wax_front", pixels=size, slices=size, volume=size, light_buffer=size)
            + ("multiple", {"indirect_extinction": indirect_from(indirect_extinction)}),
            ("the leaves, surface shading 1",) + leaves(pixels=size, slices=size, n=size)
            + ("shadowed", {"surface_shading": blend_from(surface_blend)})]
    for name, scene, medium, method, stages in runs:
        want = render(scene, method, "numpy", medium=medium).image
        with student_stages(**stages):
            got = render(scene, method, "numpy", medium=medium).image
        comp = compare_images("render", name, got, want, tol,
                              hint=lambda *_: "run the two checks above first")
        worst = max(worst, comp.largest)
    return Passed("render", f"the wax (both parametrisations) and the leaves render to within "
                  f"{worst:.2g} of the reference", worst)


CHECKS = (
    (check_indirect_extinction, ("indirect_extinction",)),
    (check_surface_blend, ("surface_blend",)),
    (check_render, ("indirect_extinction", "surface_blend")),
)
