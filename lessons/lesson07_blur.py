"""Lesson 7 checker: the tap pattern, the blur radius and the blur of the
indirect light (Kniss et al. 2003, ``docs/ALGORITHM.md`` section 4).

Expected values: properties any even-in-area pattern has (inside the unit
disk, the fraction of taps within radius ``r`` tracks ``r^2`` to within one
tap, the centroid within one tap's share of the centre, the centre alone for
``K = 1``); the radius's closed form ``ds tan(cone) / texel``; for the blur, a
constant buffer that must stay constant, ``K = 1`` that must be a plain
lookup, and the reference's blur on random buffers; inside the renderer, the
reference's ``multiple`` render with the student's pattern, both blur
placements.
"""
from __future__ import annotations

import math

import array_api_compat.numpy as _xp
import numpy as np

import cpu_reference.light_buffer as _light_buffer
import cpu_reference.sampling as _sampling
from volgi.render import render

from .checking import EPS32, CheckFailed, Passed, Tolerance, call, compare, exact, \
    matches, require
from .views import compare_images
from .plumbing import student_stages
from .scenes import lopsided

__all__ = ["CHECKS", "check_tap_pattern", "check_blur_radius", "check_blur", "check_render",
           "bilinear_lookup", "blur_from"]

F32 = np.float32
#: what a float32 pattern's rounding may add to a bound on r or r^2 (a few roundings)
PATTERN_SLACK = 8 * EPS32


def bilinear_lookup(I, tu, tv):
    """Bilinear lookup in a light buffer ``I`` ``(R_v, R_u, C)`` at texel
    coordinates ``(tu, tv)`` (texel ``a`` centred at ``tu = a``), clamped at the
    border. Returns ``(..., C)``. (The lesson's helper: the renderer's own
    sampler, so the exercise is the blur and not the lookup.)"""
    nv, nu, c = I.shape
    return _sampling.bilinear(_xp, np.reshape(I, (nv * nu, c)), (nv, nu), np.asarray(tu),
                              np.asarray(tv), channels=c)


# --- the tap pattern -----------------------------------------------------------------------


def check_tap_pattern(tap_pattern) -> Passed:
    """``tap_pattern(K) -> (K, 2)`` unit-disk offsets, for K = 1 to 64.

    Bounds: a pattern even in area has, for every radius ``r``, the share of
    its taps within ``r`` equal to ``r^2`` to within one tap (``1 / K``), and a
    centroid within ``1 / K`` of the centre (a Vogel spiral: half of each).
    A pattern in float32 may sit on those bounds (two antipodal taps at
    ``r^2 = 1/2``): each bound allows the offsets' float32 rounding,
    :data:`PATTERN_SLACK`."""
    worst = 0.0
    for K in (1, 2, 3, 8, 16, 64):
        case = f"K = {K}"
        p = np.asarray(call("tap_pattern", case, tap_pattern, K), np.float64)
        require("tap_pattern", case, p.shape == (K, 2), f"shape {p.shape}, expected ({K}, 2)")
        require("tap_pattern", case, bool(np.all(np.isfinite(p))), "non-finite offsets")
        r = np.hypot(p[:, 0], p[:, 1])
        require("tap_pattern", case, bool(np.all(r <= 1 + PATTERN_SLACK)),
                f"a tap at radius {exact(r.max())}, outside the unit disk",
                hint="the pattern lives in the unit disk; the blur scales it by its radius")
        if K == 1:
            require("tap_pattern", case, bool(r[0] == 0.0), f"the one tap is at {exact(p[0])}",
                    hint="K = 1 must be no blur at all: the centre alone")
            continue
        rs = np.sort(r)
        share = np.arange(1, K + 1) / K
        D = float(max(np.max(np.abs(share - rs ** 2)), np.max(np.abs(share - 1 / K - rs ** 2))))
        if D > 1 / K + PATTERN_SLACK:
            lin = np.allclose(rs, np.linspace(rs[0], rs[-1], K), atol=1e-9) and rs[-1] > 0.9
            raise CheckFailed("tap_pattern", case, output="largest gap between the share of taps "
                              "within r and r^2", got=exact(D), expected=f"<= {exact(1 / K)}",
                              hint="all the taps sit on one circle: spread them over the disk"
                              if np.ptp(rs) < 1e-9 else
                              "radii spaced evenly crowd the centre: the area within r grows as "
                              "r^2" if lin else "cover the disk evenly in area")
        c = float(np.hypot(*p.mean(axis=0)))
        require("tap_pattern", case, c <= 1 / K + PATTERN_SLACK, f"the taps' centroid is "
                f"{exact(c)} from the centre (allowed {exact(1 / K)})",
                hint="a lopsided pattern shifts the light sideways: balance the angles")
        worst = max(worst, D * K)
    return Passed("tap_pattern", f"even in area to within {worst:.2g} taps (allowed 1), centred, "
                  "K = 1 the centre alone", worst)


def check_blur_radius(blur_radius_texels, seed: int = 0) -> Passed:
    """``blur_radius_texels(ds_light, cone_angle_deg, texel_size)``: the disk of a
    cone of half angle ``cone`` after a slice, in texels.

    Precision asked for: float32, like every buffer of the renderer (a radius
    is a fraction of a texel, and float64 adds nothing a GPU could use). A tan,
    a product and a quotient, each rounded in float32, plus the inputs'
    rounding to float32: ``8 EPS32``. A float64 answer passes too."""
    rng = np.random.default_rng(seed)
    tol = Tolerance(rtol=8 * EPS32, why="float32 roundings of the tan, the product and quotient")
    worst = 0.0
    for k in range(50):
        ds, cone, du = float(rng.uniform(1e-3, 0.2)), float(rng.uniform(1, 60)), float(
            rng.uniform(1e-3, 0.1))
        inputs = {"ds_light": exact(ds), "cone_angle_deg": exact(cone), "texel_size": exact(du)}
        case = f"random slice {k}"
        got = call("blur_radius_texels", case, blur_radius_texels, ds, cone, du, inputs=inputs)
        want = ds * math.tan(math.radians(cone)) / du
        comp = compare("blur_radius_texels", case, "radius", np.float64(got), np.float64(want), tol,
                       inputs_at=lambda idx, inputs=inputs: inputs,
                       hint=lambda idx, g, w, a=(ds, cone, du): _radius_hint(g, *a))
        worst = max(worst, comp.largest)
    return Passed("blur_radius_texels", f"largest relative error {worst:.2g} (allowed "
                  f"{tol.describe()}, float32) over 50 slices", worst)


def _radius_hint(g, ds, cone, du):
    """The mistake a wrong radius matches (at float32's precision)."""
    rad, m = math.radians(cone), lambda v: matches(g, v, 1e-5)
    if m(ds * math.tan(cone) / du):
        return "math.tan takes radians"
    if m(ds * math.tan(math.radians(cone / 2)) / du):
        return "the cone angle is already the half angle"
    if m(ds * math.tan(rad) * du):
        return "a radius in texels is a world length divided by the texel's size"
    if m(ds * math.tan(rad)):
        return ("that is the radius in world units; the blur reads the buffer in texels: "
                "divide by the texel's size")
    if m(ds * math.sin(rad) / du) or m(ds * math.cos(rad) / du):
        return "the sideways drift over a path ds at angle cone is ds tan(cone), not sin or cos"
    return "the radius is the sideways drift of light at the cone's half angle after one slice"


# --- the blur ----------------------------------------------------------------------------------


def _reference_blur(I, tu, tv, radius, pattern, rotation):
    return _light_buffer.blur_light_buffer(_xp, I, tu, tv, radius, pattern, rotation, np.asarray)


def _blur_cases(rng, R=12):
    tu, tv = rng.uniform(0, R - 1, 200), rng.uniform(0, R - 1, 200)
    vogel = np.array([[math.sqrt((k + 0.5) / 8) * math.cos(k * 2.39996323),
                       math.sqrt((k + 0.5) / 8) * math.sin(k * 2.39996323)] for k in range(8)])
    random_I = rng.uniform(0, 1, (R, R, 3)).astype(F32)
    return [
        ("a constant buffer (must stay constant)", np.full((R, R, 3), 0.37, F32), 2.5, vogel, 0.0),
        ("K = 1 (no blur: a plain lookup)", random_I, 2.5, np.zeros((1, 2)), 0.0),
        ("radius 0 (a plain lookup)", random_I, 0.0, vogel, 0.0),
        ("a random buffer, 8 taps", random_I, 1.7, vogel, 0.0),
        ("a random buffer, the pattern rotated by 1.1", random_I, 1.7, vogel, 1.1),
        ("a random buffer, a rotation per texel", random_I, 1.7, vogel,
         rng.uniform(0, 2 * math.pi, 200)),
    ], tu, tv


def _blur_hint(I, tu, tv, radius, pattern, rotation):
    def hint(idx, got, want):
        if np.ptp(I) == 0 and matches(got, len(pattern) * float(I.flat[0]), 1e-5):
            return "a blur averages its taps: divided by their count, a constant stays constant"
        k = idx[0]
        args = (I, tu[k:k + 1], tv[k:k + 1], radius, pattern)
        rot = rotation if np.ndim(rotation) == 0 else rotation[k:k + 1]
        if np.ndim(rot) != 0 or rot != 0:
            if matches(got, float(_reference_blur(*args, 0.0)[0, idx[1]]), 1e-5):
                return "the pattern must be rotated by the rotation given (per slice or per texel)"
            if matches(got, float(_reference_blur(*args, -rot)[0, idx[1]]), 1e-5):
                return ("the pattern turned clockwise: a positive rotation turns it "
                        "counter-clockwise, x towards y")
        if matches(got, float(_reference_blur(I, tu[k:k + 1], tv[k:k + 1], 1.0, pattern,
                                              rot)[0, idx[1]]), 1e-5):
            return "scale the unit-disk pattern by the radius (in texels)"
        if matches(got, float(_reference_blur(I, tv[k:k + 1], tu[k:k + 1], radius, pattern,
                                              rot)[0, idx[1]]), 1e-5):
            return "tu is along the buffer's columns (u), tv along its rows (v)"
        return ("compare one tap by hand: the offset rotated, then scaled by the radius, added to "
                "(tu, tv), looked up with bilinear_lookup, and the taps averaged")
    return hint


def check_blur(blur_light_buffer, seed: int = 0) -> Passed:
    """``blur_light_buffer(I, tu, tv, radius_texels, pattern, rotation)`` on a
    12^2 RGB float32 buffer: constant stays constant, ``K = 1`` and radius 0
    are plain lookups, random buffers against the reference's blur.

    Tolerance: ``K`` bilinear taps summed and divided in float32, on the scale
    of the buffer's largest value: ``(K + 8) EPS32``."""
    rng = np.random.default_rng(seed)
    cases, tu, tv = _blur_cases(rng)
    worst = 0.0
    for name, I, radius, pattern, rotation in cases:
        tol = Tolerance(rtol=(len(pattern) + 8) * EPS32, why="float32 sums of the taps")
        got = call("blur_light_buffer", name, blur_light_buffer, I.copy(), tu.copy(), tv.copy(),
                   radius, pattern.copy(), rotation if np.ndim(rotation) == 0 else rotation.copy())
        want = _reference_blur(I, tu, tv, radius, pattern, rotation)
        if len(pattern) == 1 or radius == 0:
            want = bilinear_lookup(I, tu, tv)
        comp = compare("blur_light_buffer", name, "I", got, want.astype(np.float64), tol,
                       scale=np.full(want.shape, float(np.abs(I).max())), axes=("sample", "channel"),
                       inputs_at=lambda idx: {"tu": exact(tu[idx[0]]), "tv": exact(tv[idx[0]]),
                                              "radius_texels": exact(radius),
                                              "taps": str(len(pattern))},
                       hint=_blur_hint(I, tu, tv, radius, pattern, rotation))
        worst = max(worst, comp.largest)
    return Passed("blur_light_buffer", f"largest error {worst:.2g} of the buffer's scale: constant "
                  "stays constant, K = 1 and radius 0 are plain lookups, random buffers as the "
                  "reference", worst)


# --- in the renderer ---------------------------------------------------------------------------


def blur_from(blur_light_buffer):
    """The renderer's ``blur_light_buffer(xp, I, tu, tv, r, pattern, rotation,
    asarray)`` calling the student's (NumPy arrays in, an array out)."""
    def stage(xp, I, tu, tv, radius_texels, pattern, rotation, backend_asarray):
        out = blur_light_buffer(np.asarray(I), np.asarray(tu), np.asarray(tv), float(radius_texels),
                                np.asarray(pattern, np.float64), rotation)
        return backend_asarray(np.asarray(out, np.float32))
    return stage


def check_render(tap_pattern, blur_light_buffer, slices: int = 16) -> Passed:
    """``multiple`` on the lopsided scene with your pattern and blur, blurring while the
    light propagates and at lookup, 8 taps and 1: against the reference's
    render *with your pattern* (so a different, correct pattern is no error).

    Tolerance: ``4 (slices + 8) EPS32`` of the brightest pixel."""
    worst = 0.0
    tol = Tolerance(rtol=4 * (slices + 8) * EPS32, why="float32 roundings over slices and taps")
    for placement in ("propagate", "lookup"):
        for taps in (8, 1):
            scene, medium = lopsided("multiple", slices=slices, blur=placement, taps=taps,
                                 cone_angle=30.0)
            with student_stages(tap_pattern=tap_pattern):
                want = render(scene, "multiple", "numpy", medium=medium).image
            with student_stages(tap_pattern=tap_pattern,
                                blur_light_buffer=blur_from(blur_light_buffer)):
                got = render(scene, "multiple", "numpy", medium=medium).image
            comp = compare_images("render", f"multiple lopsided scene, blur at {placement}, "
                                  f"{taps} taps", got, want, tol, hint=lambda *_: "run the blur check first")
            worst = max(worst, comp.largest)
    return Passed("render", f"your blur renders the lopsided scene (both placements, 8 taps and 1) to "
                  f"within {worst:.2g} of the reference", worst)


CHECKS = (
    (check_tap_pattern, ("tap_pattern",)),
    (check_blur_radius, ("blur_radius_texels",)),
    (check_blur, ("blur_light_buffer",)),
    (check_render, ("tap_pattern", "blur_light_buffer")),
)
