"""Lesson 3 checker: the half vector, the slice planes and the path per slice.

Expected values: the half vector and order flag of
:func:`volgi.frame.calc_vectors`, the planes of :func:`volgi.frame.slice_planes`,
the properties any correct half vector has (unit, ``dot(h, w_l) > 0``, equal
crossing angles for eye and light), and a closed form: a slab that is the box,
seen and lit at the same angle from its normal, has transmittance
``exp(-tau / mu)`` through the slicer for *any* slice count.

Geometry may be computed in float32 or float64: tolerances allow a float32
normalisation (a few roundings of ``EPS32 / 2``), which no mistake comes near.
"""
from __future__ import annotations

import numpy as np

import volgi.frame as _frame
from volgi.render import render

from .checking import EPS32, CheckFailed, Passed, Tolerance, call, compare, exact, matches, require
from .views import compare_images
from .plumbing import student_stages
from .scenes import mirrored_slab

__all__ = ["CHECKS", "check_calc_vectors", "check_slice_planes", "check_slice_ds",
           "check_sliced_transmittance"]

#: a float32 normalisation rounds a handful of times; 8 EPS32 is about 1e-6
GEOMETRY_TOL = 8 * EPS32


def _unit(v):
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v)


def direction_cases(seed: int):
    """``(name, d_v, w_l)``: the extremes first, then random pairs of random lengths."""
    x, y, z = np.eye(3)
    cases = [
        ("light parallel to the view (d_v = w_l)", -z, -z),
        ("light antiparallel to the view (d_v = -w_l, light faces the viewer)", -z, z),
        ("light at exactly 90 degrees to the view", -z, x),
        ("light a hair behind 90 degrees (dot = +1e-6)", -z, _unit(x - 1e-6 * z)),
        ("light a hair past 90 degrees (dot = -1e-6)", -z, _unit(x + 1e-6 * z)),
        ("nearly antiparallel (1e-7 rad apart)", x, _unit(-x + 1e-7 * y)),
        ("unnormalised inputs, light facing the viewer", 5.0 * y, 0.2 * _unit([0.1, -1, 0.2])),
    ]
    rng = np.random.default_rng(seed)
    for k in range(200):
        d_v, w_l = rng.normal(size=3), rng.normal(size=3)
        d_v *= rng.uniform(0.1, 10.0)
        w_l *= rng.uniform(0.1, 10.0)
        cases.append((f"random pair {k}", d_v, w_l))
    return cases


def unpack_vectors(result):
    """``(h, front_to_back)`` from a pair or from a :class:`volgi.frame.SliceVectors`."""
    if hasattr(result, "h") and hasattr(result, "front_to_back"):
        return result.h, result.front_to_back
    h, front = result
    return h, front


def _check_one_pair(name, d_v, w_l, h, front, ref):
    inputs = {"d_v": exact(d_v), "w_l": exact(w_l)}
    fail = lambda detail, hint=None: CheckFailed(  # noqa: E731
        "calc_vectors", name, inputs=inputs, detail=detail, hint=hint)
    if h.shape != (3,):
        raise fail(f"h has shape {h.shape}, expected (3,)")
    if not np.all(np.isfinite(h)):
        raise fail(f"h = {exact(h)} is not finite",
                   "when the light faces the viewer the two directions (nearly) cancel: build "
                   "the half vector from the inverted view there")
    if abs(np.linalg.norm(h) - 1.0) > GEOMETRY_TOL:
        raise fail(f"|h| = {exact(np.linalg.norm(h))}, not 1", "normalise h")
    dv, wl = _unit(d_v), _unit(w_l)
    if not float(h @ wl) > 0.0:
        raise fail(f"dot(h, w_l) = {exact(h @ wl)} <= 0",
                   "the light would meet the slices last to first: h must point along the "
                   "light's travel")
    if abs(abs(h @ dv) - h @ wl) > GEOMETRY_TOL:
        raise fail(f"|dot(h, d_v)| = {exact(abs(h @ dv))} but dot(h, w_l) = {exact(h @ wl)}",
                   "eye and light must cross the slices at the same angle: h lies halfway "
                   "between them (normalise both directions first)")
    if bool(front) != ref.front_to_back:
        at90 = float(np.dot(dv, wl)) == 0.0
        raise fail(f"front_to_back = {bool(front)}, expected {ref.front_to_back}",
                   "at exactly 90 degrees the convention is front to back" if at90 else
                   "front to back exactly when the light is behind the viewer (it travels "
                   "the way the eye looks)")
    if np.max(np.abs(h - ref.h)) > GEOMETRY_TOL:
        raise CheckFailed("calc_vectors", name, inputs=inputs, output="h", got=exact(h),
                          expected=exact(ref.h), error=f"allowed {GEOMETRY_TOL:.2g} per component",
                          hint="h must lie in the plane of the view and the light, halfway "
                          "between the light and the view (or the inverted view)")


def check_calc_vectors(calc_vectors, seed: int = 0) -> Passed:
    """``calc_vectors(d_v, w_l) -> (h, front_to_back)`` on 207 pairs of 3-vectors
    (any length), against :func:`volgi.frame.calc_vectors`."""
    worst = 0.0
    cases = direction_cases(seed)
    for name, d_v, w_l in cases:
        out = call("calc_vectors", name, calc_vectors, d_v.copy(), w_l.copy(),
                   inputs={"d_v": exact(d_v), "w_l": exact(w_l)})
        try:
            h, front = unpack_vectors(out)
        except (TypeError, ValueError):
            raise CheckFailed("calc_vectors", name, detail="expected (h, front_to_back), got "
                              f"{type(out).__name__}") from None
        h = np.asarray(h, np.float64).reshape(-1)
        ref = _frame.calc_vectors(d_v, w_l)
        _check_one_pair(name, d_v, w_l, h, front, ref)
        worst = max(worst, float(np.max(np.abs(h - ref.h))))
    return Passed("calc_vectors", f"largest error of h {worst:.2g} (allowed {GEOMETRY_TOL:.2g}) "
                  f"over {len(cases)} pairs, order flag right in all", worst)


# --- slice planes ---------------------------------------------------------------------


def _plane_cases(rng):
    """``(name, h, box_min, box_max, n)``."""
    cases = [("cube, h along +y", np.array([0.0, 1.0, 0.0]), (-1, -1, -1), (1, 1, 1), 1),
             ("cube, h along -x", np.array([-1.0, 0.0, 0.0]), (-1, -1, -1), (1, 1, 1), 2),
             ("thin slab, diagonal h", _unit([1, -1, 1]), (-2, -0.1, -2), (2, 0.1, 2), 7)]
    for k in range(40):
        lo = rng.uniform(-2, 0, 3)
        hi = lo + rng.uniform(0.05, 3, 3)
        cases.append((f"random box and h {k}", _unit(rng.normal(size=3)), tuple(lo), tuple(hi),
                      int(rng.choice([1, 3, 16, 64, 257]))))
    return cases


def _planes_hint(s_got, s_want, dh_want):
    def hint(idx, got, want):
        s_got_ = np.asarray(s_got, np.float64)
        if s_got_.size == s_want.size > 1 and np.allclose(s_got_[::-1], s_want, atol=1e-6 * dh_want):
            return ("the light must meet the slices first to last: order them along h, which "
                    "points the way the light travels")
        lo, hi = s_want[0] - dh_want / 2, s_want[-1] + dh_want / 2
        if s_got_.size > 1 and np.allclose(s_got_, np.linspace(lo, hi, s_got_.size), atol=1e-9):
            return ("slices at the box's extreme corners cut no medium: place each at the "
                    "centre of one of N equal intervals across the box")
        return ("the slices span the box's whole extent along h, which comes from all 8 of "
                "its corners, in N equal intervals")
    return hint


def check_slice_planes(slice_planes, seed: int = 0) -> Passed:
    """``slice_planes(h, box_min, box_max, n_slices) -> (s, dh)`` against
    :func:`volgi.frame.slice_planes` (offsets ``dot(h, x) = s_i``).

    Tolerance: ``GEOMETRY_TOL`` times the box's extent along ``h``.
    """
    rng = np.random.default_rng(seed)
    worst, count = 0.0, 0
    for name, h, lo, hi, n in _plane_cases(rng):
        inputs = {"h": exact(h), "box_min": exact(np.asarray(lo, float)),
                  "box_max": exact(np.asarray(hi, float)), "n_slices": str(n)}
        case = f"{name} ({n} slices)"
        out = call("slice_planes", case, slice_planes, h.copy(), lo, hi, n, inputs=inputs)
        try:
            s, dh = out
        except (TypeError, ValueError):
            raise CheckFailed("slice_planes", case, inputs=inputs,
                              detail=f"expected (s, dh), got {type(out).__name__}") from None
        s_want, dh_want = _frame.slice_planes(h, lo, hi, n)
        extent = dh_want * n
        tol = Tolerance(atol=GEOMETRY_TOL * extent, why="float32 geometry allowed")
        s = np.asarray(s, np.float64).reshape(-1)
        require("slice_planes", case, s.size == n, f"{s.size} offsets for {n} slices",
                inputs=inputs)
        compare("slice_planes", case, "dh", np.float64(dh), np.float64(dh_want), tol,
                inputs_at=lambda idx: inputs,
                hint=lambda *_: "N slices must tile the box's extent along h, which comes from "
                "all 8 of its corners")
        comp = compare("slice_planes", case, "s", s, s_want, tol, axes=("slice",),
                       inputs_at=lambda idx: inputs, hint=_planes_hint(s, s_want, dh_want))
        worst, count = max(worst, comp.largest / extent), count + n
    return Passed("slice_planes", f"largest error {worst:.2g} of the box's extent (allowed "
                  f"{GEOMETRY_TOL:.2g}) over {count} slice offsets", worst)


def check_slice_ds(slice_ds, seed: int = 0) -> Passed:
    """``slice_ds(h, d_v, dh) -> ds``: the eye's path between two slices, for
    unit ``h`` and ``d_v`` with ``|dot(h, d_v)|`` from 0.2 to 1, either sign."""
    rng = np.random.default_rng(seed)
    tol = Tolerance(rtol=GEOMETRY_TOL, why="float32 geometry allowed")
    worst, n = 0.0, 0
    for k in range(200):
        h = _unit(rng.normal(size=3))
        d_v = _unit(rng.normal(size=3))
        while abs(h @ d_v) < 0.2:
            d_v = _unit(rng.normal(size=3))
        dh = float(rng.uniform(1e-3, 0.5))
        sign = "the eye looks along h" if h @ d_v > 0 else "the eye looks against h (over)"
        case = f"random slices {k}, {sign}"
        inputs = {"h": exact(h), "d_v": exact(d_v), "dh": exact(dh)}
        got = call("slice_ds", case, slice_ds, h.copy(), d_v.copy(), dh, inputs=inputs)
        want = dh / abs(float(h @ d_v))

        def hint(idx, g, w, h=h, d_v=d_v, dh=dh):
            c = float(h @ d_v)
            if matches(g, dh * abs(c), 1e-6):
                return "a ray crossing the slices at a slant travels further than dh between two"
            if g < 0:
                return "a path length is positive, whichever way the eye crosses the slices"
            if matches(g, dh, 1e-6):
                return "the eye crosses the slices at an angle, not along their normal"
            return None
        comp = compare("slice_ds", case, "ds", np.float64(got), np.float64(want), tol,
                       inputs_at=lambda idx, inputs=inputs: inputs, hint=hint)
        worst, n = max(worst, comp.largest), n + 1
    return Passed("slice_ds", f"largest relative error {worst:.2g} (allowed {GEOMETRY_TOL:.2g}) "
                  f"over {n} slant crossings", worst)


# --- in the renderer --------------------------------------------------------------------


def slice_vectors_from(calc_vectors):
    """Wrap a student's ``calc_vectors -> (h, front)`` as the renderer's
    :class:`volgi.frame.SliceVectors` (the cosines from the normalised inputs)."""
    def stage(d_v, w_l):
        h, front = unpack_vectors(calc_vectors(np.array(d_v, np.float64), np.array(w_l, np.float64)))
        h = np.asarray(h, np.float64).reshape(3)
        return _frame.SliceVectors(h, bool(front), abs(float(h @ _unit(d_v))),
                                   float(h @ _unit(w_l)))
    return stage


def planes_from(slice_planes):
    """Wrap a student's ``slice_planes`` to return float64 arrays, as the renderer expects."""
    def stage(h, box_min, box_max, n_slices):
        s, dh = slice_planes(np.array(h, np.float64), box_min, box_max, n_slices)
        return np.asarray(s, np.float64).reshape(-1), float(dh)
    return stage


def check_sliced_transmittance(calc_vectors, slice_planes) -> Passed:
    """Your ``calc_vectors`` and ``slice_planes`` inside the slicer render the
    mirrored slab (``lessons.scenes.mirrored_slab``), lit from behind the viewer
    and facing it, with 1 to 300 slices: every pixel must show ``exp(-tau /
    mu)``, the closed form, whatever the count.

    Tolerance: one float32 rounding per slice in the transmittance product,
    plus two: ``(N + 2) EPS32`` relative.
    """
    worst = 0.0
    for n in (1, 2, 7, 64, 300):
        for facing in (False, True):
            scene, medium, expected = mirrored_slab(n, facing=facing)
            tol = Tolerance(rtol=(n + 2) * EPS32, why="one float32 rounding per slice")
            with student_stages(calc_vectors=slice_vectors_from(calc_vectors),
                                slice_planes=planes_from(slice_planes)):
                img = render(scene, "shadowed", "numpy", medium=medium).image
            side = "light facing the viewer (over)" if facing else "light behind the viewer (under)"
            comp = compare_images("sliced_transmittance", f"mirrored slab, {side}, {n} slices",
                                  img, np.full(img.shape, expected), tol,
                                  hint=lambda *_: "each of the N slices must lie inside the slab and "
                           "carry the same share of its optical depth: check where the slices "
                           "sit and their spacing (and run the other checks first)")
            worst = max(worst, comp.largest)
    return Passed("sliced_transmittance", f"exp(-tau/mu) for 1 to 300 slices, both orders, "
                  f"largest relative error {worst:.2g}", worst)


CHECKS = (
    (check_calc_vectors, ("calc_vectors",)),
    (check_slice_planes, ("slice_planes",)),
    (check_slice_ds, ("slice_ds",)),
    (check_sliced_transmittance, ("calc_vectors", "slice_planes")),
)
