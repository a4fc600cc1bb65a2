"""Lesson 1 checker: opacity, the under and over operators, opacity correction.

Every expected value is the float64 evaluation of the definition on the very
float32 inputs the student's function got (``alpha = 1 - exp(-tau)``, ``C +=
T c``, ``C = c + (1 - alpha) C``, ``1 - (1 - alpha)^(ds/ds0)``), so the
tolerance is only what float32 arithmetic must lose: a few roundings of
``EPS32 / 2`` each, counted per check. Compositing is checked one slice at a
time against the exact step applied to the student's own buffers, so the
message names the slice and pixel where the first wrong step happened.
"""
from __future__ import annotations

import numpy as np

from volgi.render import render

from .checking import EPS32, CheckFailed, Passed, Tolerance, call, compare, exact, matches, summary
from .plumbing import student_stages
from .scenes import lopsided
from .views import compare_images

__all__ = ["CHECKS", "check_opacity", "check_composite_under", "check_composite_over",
           "check_under_equals_over", "check_correct_opacity", "check_correct_premultiplied",
           "check_render"]

F32 = np.float32


def _true_opacity(sigma, ds):
    tau = np.asarray(sigma, np.float64) * np.asarray(ds, np.float64)
    return -np.expm1(-tau)


def _opacity_cases(rng):
    """``(name, sigma_t, ds)`` in float32."""
    tau_thin = 10.0 ** rng.uniform(-12, -3, 400)
    return [
        ("random slices", rng.uniform(0, 50, 1000), F32(0.01)),
        ("thin slices (tau from 1e-12 to 1e-3)", tau_thin / 0.01, F32(0.01)),
        ("thick slices (tau up to 1e4)", 10.0 ** rng.uniform(0, 6, 200), F32(0.01)),
        ("empty space (sigma_t = 0)", np.zeros(16), F32(0.01)),
        ("opaque matter (sigma_t = 1e30)", np.full(16, 1e30), F32(0.01)),
        ("zero-length slice (ds = 0)", rng.uniform(0, 50, 16), F32(0.0)),
        ("a path length per sample (ds an array)", rng.uniform(0, 50, 400),
         rng.uniform(0, 0.1, 400).astype(F32)),
    ]


def _opacity_hint(sigma, ds):
    def hint(idx, got, want):
        s, d = float(np.float32(sigma[idx])), float(np.broadcast_to(ds, sigma.shape)[idx])
        tau = s * d
        if not np.isfinite(got):
            return "a huge sigma_t must give opacity 1: a number, not inf or NaN"
        if matches(got, 1.0 - want, 1e-4) and want != 0.5:
            return ("that is the transmittance, the fraction that gets through; opacity is "
                    "the fraction the slice stops")
        if matches(got, tau, 1e-4) and tau > 1e-3:
            return "that is the optical depth; opacity is a fraction and saturates at 1"
        if d != 1.0 and matches(got, -np.expm1(-s), 1e-4):
            return "the slice's length ds is missing"
        if 0 < tau < 1e-3:
            return ("for so thin a slice exp(-tau) rounds to within a few ulps of 1 in float32, "
                    "and subtracting it from 1 leaves rounding noise; NumPy has a function "
                    "that computes exp(x) - 1 without forming exp(x)")
        return None
    return hint


def check_opacity(opacity, seed: int = 0) -> Passed:
    """``opacity(sigma_t, ds)`` on float32 arrays against float64 truth.

    Tolerance: the product ``sigma_t ds`` rounds once (``EPS32/2``), exp(x) - 1
    rounds once (at most ``EPS32``), the condition number of the opacity in
    ``tau`` is at most 1: ``1.5 EPS32``, doubled for margin.
    """
    rng = np.random.default_rng(seed)
    tol = Tolerance(rtol=3 * EPS32, why="two float32 roundings, with margin")
    total = None
    for name, sigma, ds in _opacity_cases(rng):
        sigma = np.asarray(sigma).astype(F32)
        inputs_of = (lambda s, d: lambda idx: {
            "sigma_t": exact(s[idx]), "ds": exact(np.broadcast_to(d, s.shape)[idx]),
            "dtype": "float32"})(sigma, ds)
        got = call("opacity", name, opacity, sigma.copy(), ds.copy() if np.ndim(ds) else ds)
        got = np.asarray(got)
        if got.dtype != F32:
            raise CheckFailed("opacity", name, detail=f"returned {got.dtype} for float32 input",
                              hint="keep float32: a GPU has no float64 to fall back on")
        comp = compare("opacity", name, "alpha", got, _true_opacity(sigma, ds), tol,
                       axes=("sample",), inputs_at=inputs_of, hint=_opacity_hint(sigma, ds))
        total = comp if total is None else total.add(comp)
    return Passed("opacity", summary(total, tol), total.largest)


# --- compositing ------------------------------------------------------------------


def _slice_stack(rng, kind: str, P: int, N: int, channels_T: int = 1):
    """``N`` slices of ``P`` pixels: ``(alpha (N, P, ct), c (N, P, 3))`` float32,
    premultiplied ``c = alpha s``."""
    alpha = rng.uniform(0, 1, (N, P, channels_T))
    if kind == "transparent":            # alpha = 0 (and so c = 0) on a third of the texels
        alpha[rng.random(alpha.shape) < 0.33] = 0.0
    elif kind == "opaque":               # one slice opaque everywhere, then more slices
        alpha[N // 2] = 1.0
    elif kind == "thin":
        alpha = 10.0 ** rng.uniform(-9, -4, alpha.shape)
    alpha = alpha.astype(F32)
    s = rng.uniform(0, 1, (N, P, 3)).astype(F32)
    a3 = alpha if channels_T == 3 else np.broadcast_to(alpha, (N, P, 3))
    return alpha, (a3 * s).astype(F32)


_STACKS = (("random slices", "random", 1), ("transparent slices (alpha = 0, c = 0)", "transparent", 1),
           ("an opaque slice (alpha = 1) halfway", "opaque", 1), ("thin slices (alpha < 1e-4)", "thin", 1),
           ("chromatic transmittance (T and alpha per channel)", "random", 3))


def _step_under(C, T, c, a):
    C, T, c, a = (np.asarray(x, np.float64) for x in (C, T, c, a))
    return C + T * c, T * (1.0 - a)


def _step_over(C, T, c, a):
    C, T, c, a = (np.asarray(x, np.float64) for x in (C, T, c, a))
    return c + (1.0 - a) * C, T * (1.0 - a)


#: known mistakes of each operator -> the hint that fits
_UNDER_MISTAKES = (
    (lambda C, T, c, a: c + (1 - a) * C, "C",
     "that is the over operator: it puts the new slice in front of what is there; front to "
     "back, each new slice lies behind the ones already composited"),
    (lambda C, T, c, a: C + c, "C", "a slice behind others is seen through the transmittance "
     "of the slices in front of it"),
    (lambda C, T, c, a: C + T * (1 - a) * c, "C",
     "the slice is seen through what lies in front of it: use the transmittance before this "
     "slice's own opacity is taken away"),
    (lambda C, T, c, a: C + T * a * c, "C", "c is premultiplied already (c = alpha s)"),
    (lambda C, T, c, a: T * a, "T", "the transmittance keeps what the slice lets through, not "
     "what it stops"),
    (lambda C, T, c, a: T, "T", "the transmittance must fall by the slice's opacity"),
)
_OVER_MISTAKES = (
    (lambda C, T, c, a: C + T * c, "C",
     "that is the under operator: back to front, the new slice lies in front of what is there "
     "and hides part of it"),
    (lambda C, T, c, a: c + C, "C", "the new slice in front hides part of what lies behind it"),
    (lambda C, T, c, a: (1 - a) * (C + c), "C", "the slice does not hide its own colour: only "
     "what lies behind it is attenuated"),
    (lambda C, T, c, a: a * c + (1 - a) * C, "C", "c is premultiplied already (c = alpha s)"),
    (lambda C, T, c, a: T, "T", "the transmittance must fall by the slice's opacity"),
)


def _composite_hint(mistakes, Cb, Tb, cb, ab, which):
    def hint(idx, got, want):
        p = idx[0]
        if not np.isfinite(got) and float(ab[p].min()) == 0.0:
            return ("a transparent slice (alpha = 0) must leave the buffer as it is; a "
                    "division by alpha is 0/0 there")
        args = tuple(np.asarray(x[p], np.float64) for x in (Cb, Tb, cb, ab))
        for wrong, out, text in mistakes:
            if out == which:
                with np.errstate(all="ignore"):
                    cand = np.broadcast_to(wrong(*args), np.shape(Cb[p] if which == "C" else Tb[p]))
                if matches(got, cand[idx[1]], 1e-5) and not matches(got, want, 1e-5):
                    return text
        if float(np.min(Tb[p])) < 1e-3 and abs(got - want) < 1e-4 * abs(want):
            return ("with so little light left, every rounding of T counts: use T as it is "
                    "(forming 1 - T and subtracting it from 1 again loses its digits)")
        return None
    return hint


def _check_operator(label, op, step, mistakes, seed, P=16, N=40) -> Passed:
    """Composite stacks slice by slice with the student's ``op``, each step
    compared with the exact step on the student's own buffers.

    Tolerance per step: ``C + T c`` and ``T (1 - alpha)`` (or ``T - T alpha``)
    round at most twice (``EPS32``), doubled; the scale of ``T`` is its value
    before the step (a slice removes a fraction of it).
    """
    rng = np.random.default_rng(seed)
    tol = Tolerance(rtol=2 * EPS32, why="two float32 roundings per slice, with margin")
    total = None
    for name, kind, ct in _STACKS:
        alpha, c = _slice_stack(rng, kind, P, N, ct)
        C = np.zeros((P, 3), F32)                       # the student's own buffers:
        T = np.ones((P, ct), F32)                       # never shared with the checker's
        for i in range(N):
            Cb, Tb, cb, ab = C.copy(), T.copy(), c[i].copy(), alpha[i].copy()
            case = f"{name}, slice {i}"
            inputs_at = (lambda Cb, Tb, cb, ab: lambda idx: {
                "C": exact(Cb[idx[0]]), "T": exact(Tb[idx[0]]), "c": exact(cb[idx[0]]),
                "alpha": exact(ab[idx[0]]), "dtype": "float32"})(Cb, Tb, cb, ab)
            out = call(label, case, op, C, T, c[i].copy(), alpha[i].copy(),
                       inputs=None)
            try:
                C, T = out
            except (TypeError, ValueError):
                raise CheckFailed(label, case, detail="expected the new (C, T) as a pair, got "
                                  f"{type(out).__name__}") from None
            C_want, T_want = step(Cb, Tb, cb, ab)
            for out_name, got, want, scale in (("C", C, C_want, None), ("T", T, T_want, Tb)):
                comp = compare(label, case, out_name, got, want, tol, scale=scale,
                               axes=("pixel", "channel"), inputs_at=inputs_at,
                               hint=_composite_hint(mistakes, Cb, Tb, cb, ab, out_name))
                total = comp if total is None else total.add(comp)
            C, T = np.asarray(C, F32), np.asarray(T, F32)
    return Passed(label, summary(total, tol, "buffer values, slice by slice"), total.largest)


def check_composite_under(composite_under, seed: int = 0) -> Passed:
    """``composite_under(C, T, c, alpha) -> (C, T)``, front to back; in-place code
    that changes and returns ``C`` and ``T`` is fine."""
    return _check_operator("composite_under", composite_under, _step_under, _UNDER_MISTAKES, seed)


def check_composite_over(composite_over, seed: int = 1) -> Passed:
    """``composite_over(C, T, c, alpha) -> (C, T)``, back to front."""
    return _check_operator("composite_over", composite_over, _step_over, _OVER_MISTAKES, seed)


def check_under_equals_over(composite_under, composite_over, seed: int = 2, P: int = 16,
                            N: int = 40) -> Passed:
    """The same stack composited front to back with under and back to front
    with over gives the same ``C`` and ``T``: each is compared with the stack's
    composite evaluated in float64 (the definition, front to back), so the
    message names the order that is off and never calls a student's output
    the expected one.

    Tolerance: a float32 composite rounds twice per slice, and a sum of ``N``
    positive terms loses at most ``N`` roundings: ``2 (N + 2) EPS32``.
    """
    rng = np.random.default_rng(seed)
    tol = Tolerance(rtol=2 * (N + 2) * EPS32, why="float32 roundings over the whole stack")
    total = None
    for name, kind, ct in _STACKS:
        alpha, c = _slice_stack(rng, kind, P, N, ct)
        truth = (np.zeros((P, 3)), np.ones((P, ct)))
        for i in range(N):
            truth = _step_under(*truth, c[i], alpha[i])
        ours = {}
        for label, op, order in (("under", composite_under, range(N)),
                                 ("over", composite_over, reversed(range(N)))):
            C, T = np.zeros((P, 3), F32), np.ones((P, ct), F32)
            for i in order:
                C, T = (np.asarray(x, F32) for x in call("under_equals_over", name, op, C, T,
                                                         c[i].copy(), alpha[i].copy()))
            ours[label] = (C, T)
        for label, other, order in (("under", "over", "front to back"),
                                    ("over", "under", "back to front")):
            for k, out in enumerate(("C", "T")):
                fine = _agrees(ours[other][k], truth[k], tol)
                comp = compare("under_equals_over", f"{name}: your {label}, {order}, against the "
                               "stack's composite (float64)", f"your {label}'s {out}",
                               ours[label][k], truth[k], tol, axes=("pixel", "channel"),
                               hint=lambda *_, label=label, other=other, fine=fine:
                               f"your {other} gives the right composite here and your {label} "
                               f"does not: look at composite_{label} (does it pass its own check?)"
                               if fine else f"neither order gives the stack's composite: check "
                               "composite_under and composite_over on their own first")
                total = comp if total is None else total.add(comp)
    return Passed("under_equals_over", summary(total, tol, "pixel values"), total.largest)


def _agrees(got, want, tol: Tolerance) -> bool:
    with np.errstate(all="ignore"):
        err = np.abs(np.asarray(got, np.float64) - want)
        return bool(np.all(err <= tol.allowed(want)))


# --- opacity correction -------------------------------------------------------------


def _true_corrected(alpha, ratio):
    a = np.asarray(alpha, np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = -np.expm1(ratio * np.log1p(-a))
    return np.where(ratio == 0, 0.0, np.where(a >= 1.0, 1.0, out))


def _correction_hint(alpha, ratio):
    def hint(idx, got, want):
        a = float(alpha[idx])
        if not np.isfinite(got):
            return ("a slice of length 0 is transparent, whatever its opacity, and an opaque "
                    "one stays opaque; check alpha = 1 with ds = 0 (0 times -inf is NaN)")
        if ratio != 1 and matches(got, a * ratio, 1e-4) and not matches(want, a * ratio, 1e-4):
            return "opacities do not add along a ray (optical depths do): scaling alpha is wrong"
        if ratio != 1 and matches(got, float(_true_corrected(np.array([a]), 1 / ratio)[0]), 1e-4):
            return "the exponent is inverted: a longer slice must be more opaque"
        if a < 1e-3:
            return ("small opacities lose their digits when 1 - alpha is formed in float32; "
                    "work with the logarithm of the transmittance, through functions that keep "
                    "small arguments exact")
        return None
    return hint


def check_correct_opacity(correct_opacity, seed: int = 0) -> Passed:
    """``correct_opacity(alpha, ds, ds0)`` on float32 opacities.

    Tolerance: the log of the transmittance, its scaling and exp(x) - 1 round
    once each and none amplifies the error (condition numbers at most 1):
    ``2.5 EPS32``, doubled.
    """
    rng = np.random.default_rng(seed)
    tol = Tolerance(rtol=5 * EPS32, why="three float32 roundings, with margin")
    alphas = {"random opacities": rng.uniform(0, 1, 400),
              "small opacities (1e-9 to 1e-3)": 10.0 ** rng.uniform(-9, -3, 200),
              "transparent and opaque (alpha = 0, 1)": np.array([0.0, 1.0, 0.0, 1.0])}
    total = None
    for ds, ds0 in ((0.01, 0.01), (0.005, 0.01), (0.02, 0.01), (1e-4, 0.01), (1.0, 0.01),
                    (0.0, 0.01)):
        ratio = ds / ds0
        for aname, alpha in alphas.items():
            alpha = alpha.astype(F32)
            name = f"{aname}, ds = {exact(ds)}, ds0 = {exact(ds0)}"
            got = call("correct_opacity", name, correct_opacity, alpha.copy(), ds, ds0)
            comp = compare("correct_opacity", name, "alpha'", got, _true_corrected(alpha, ratio),
                           tol, axes=("sample",),
                           inputs_at=(lambda a: lambda idx: {"alpha": exact(a[idx]),
                                                             "ds": exact(ds), "ds0": exact(ds0),
                                                             "dtype": "float32"})(alpha),
                           hint=_correction_hint(alpha, ratio))
            total = comp if total is None else total.add(comp)
    return Passed("correct_opacity", summary(total, tol), total.largest)


def check_correct_premultiplied(correct_premultiplied, seed: int = 0, P: int = 64) -> Passed:
    """``correct_premultiplied(c, alpha, alpha_new)``: colour ``(P, 3)``, opacities
    ``(P, 1)``, float32.

    Tolerance: one division and one product (``EPS32``), doubled.
    """
    rng = np.random.default_rng(seed)
    tol = Tolerance(rtol=2 * EPS32, why="two float32 roundings, with margin")
    alpha = rng.uniform(0, 1, (P, 1))
    alpha[::4] = 0.0                                   # transparent samples: c = 0
    alpha[1::8] = 1.0
    alpha = alpha.astype(F32)
    c = (alpha * rng.uniform(0, 1, (P, 3))).astype(F32)
    alpha_new = np.where(alpha > 0, rng.uniform(0, 1, (P, 1)), 0.0).astype(F32)
    alpha_new[2::8] = alpha[2::8]                      # unchanged opacity: c unchanged
    got = call("correct_premultiplied", "mixed opacities", correct_premultiplied, c.copy(),
               alpha.copy(), alpha_new.copy())
    with np.errstate(divide="ignore", invalid="ignore"):
        want = np.where(alpha > 0, c.astype(np.float64) * alpha_new / alpha.astype(np.float64), 0.0)

    def hint(idx, g, w):
        p = idx[0]
        if not np.isfinite(g) and alpha[p, 0] == 0:
            return "a transparent sample has no colour to rescale; 0/0 is NaN"
        if matches(g, float(c[p, idx[1]]) * float(alpha_new[p, 0]), 1e-5):
            return "c carries the old opacity already; it must be taken out before the new one"
        return None
    comp = compare("correct_premultiplied", "mixed opacities (0, 1, unchanged and random)", "c'",
                   got, want, tol, axes=("sample", "channel"), hint=hint,
                   inputs_at=lambda idx: {"c": exact(c[idx[0]]), "alpha": exact(alpha[idx[0]]),
                                          "alpha_new": exact(alpha_new[idx[0]]),
                                          "dtype": "float32"})
    return Passed("correct_premultiplied", summary(comp, tol), comp.largest)


# --- inside the renderer --------------------------------------------------------------


def check_render(opacity, composite_under, composite_over, slices: int = 24) -> Passed:
    """Render ``emission_absorption`` of the lopsided scene (haze to the box's
    corners, a red-to-blue albedo along a diagonal: an operator that swaps
    front and back, or a slice left out, changes the picture) with your three
    functions in the slicer, light behind the viewer (under) and facing it
    (over), against the reference's render.

    Tolerance: the same float32 operations in a possibly different order
    differ by a rounding per slice and operator: ``4 (slices + 2) EPS32`` of
    the image's brightest pixel.
    """
    tol = Tolerance(rtol=4 * (slices + 2) * EPS32, why="float32 roundings over the slices")
    worst = 0.0
    for side, direction, operator in (
            ("light behind the viewer (under)", (0.6, -0.7, -0.2), {"composite_under": composite_under}),
            ("light facing the viewer (over)", (-0.3, 0.2, 1.0), {"composite_over": composite_over})):
        scene, medium = lopsided("emission_absorption", direction=direction, slices=slices)
        want = render(scene, "emission_absorption", "numpy", medium=medium).image
        with student_stages(opacity=opacity, **operator):
            got = render(scene, "emission_absorption", "numpy", medium=medium).image
        comp = compare_images("render", f"emission_absorption of the lopsided scene, {side}",
                              got, want, tol, hint=lambda *_, op=next(iter(operator)):
                              _render_hint(op, opacity, operator[op]))
        worst = max(worst, comp.largest)
    return Passed("render", f"your operators render the lopsided scene to within {worst:.2g} of the "
                  f"reference's image (allowed {tol.describe()})", worst)


def _render_hint(name: str, opacity, operator) -> str:
    """Which of the three functions the failing render points at."""
    op_check = check_composite_under if name == "composite_under" else check_composite_over
    for check, fn, label in ((check_opacity, opacity, "opacity"), (op_check, operator, name)):
        try:
            check(fn)
        except CheckFailed:
            return f"{label} fails its own check: fix that first"
    return (f"{name} passes its own check but renders differently: in the renderer it gets "
            "(pixels, 1) transmittance and (pixels, 3) colour, and may be given the same "
            "arrays again")


CHECKS = (
    (check_opacity, ("opacity",)),
    (check_composite_under, ("composite_under",)),
    (check_composite_over, ("composite_over",)),
    (check_under_equals_over, ("composite_under", "composite_over")),
    (check_correct_opacity, ("correct_opacity",)),
    (check_correct_premultiplied, ("correct_premultiplied",)),
    (check_render, ("opacity", "composite_under", "composite_over")),
)
