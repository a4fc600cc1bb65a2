"""Lesson 4 checker: the light pass's attenuation and the slice loop.

Expected values: the float64 attenuation of the very float32 inputs; for the
loop, the rule of ``docs/ALGORITHM.md`` section 3 (slice ``i`` is lit by
slices ``< i`` only; no pass reads what it writes), checked on instrumented
buffers that record what each pass read; in the renderer, the reference's own
render; on the slab, the closed form of its reflected single scattering, which
the sliced value must approach from above (the light reaching slice ``i``
misses that slice's own attenuation) at first order.
"""
from __future__ import annotations

from typing import Optional

import numpy as np

from measure.metrics import convergence_order
import cpu_reference.compositing as _compositing
import cpu_reference.frame as _frame_setup
import cpu_reference.light_buffer as _light_buffer
import cpu_reference.slicer as _slicer
from volgi.render import render
from volgi.results import RenderResult

from .checking import EPS32, CheckFailed, Passed, Tolerance, call, compare, exact, matches, summary
from .plumbing import student_stages
from .scenes import lopsided, reflecting_slab
from .views import compare_images

__all__ = ["CHECKS", "check_attenuate", "check_slice_loop", "check_render", "check_convergence",
           "render_with_loop", "slab_errors", "SLICE_COUNTS"]

SLICE_COUNTS = (32, 64, 128, 256)
F32 = np.float32


def check_attenuate(attenuate, seed: int = 0) -> Passed:
    """``attenuate(D, alpha)``: the direct light after a slice, on float32 texels.

    Tolerance: relative to the light entering the slice, ``D``. Any correct
    float32 form rounds at most twice on that scale (``D (1 - alpha)``: the
    subtraction and the product; ``D - D alpha``: the product and the
    subtraction, whose error is on the scale of ``D`` even when little light is
    left), so ``2 EPS32 D``.
    """
    rng = np.random.default_rng(seed)
    tol = Tolerance(rtol=2 * EPS32, why="two float32 roundings on the scale of D")
    cases = [
        ("random texels", rng.uniform(0, 1, 256), rng.uniform(0, 1, 256)),
        ("dense slices (alpha from 0.9 to 1)", rng.uniform(0, 1, 64), rng.uniform(0.9, 1, 64)),
        ("thin slices (alpha = 1e-9)", rng.uniform(0.5, 1, 16), np.full(16, 1e-9)),
        ("empty slice (alpha = 0)", rng.uniform(0, 1, 16), np.zeros(16)),
        ("opaque slice (alpha = 1)", rng.uniform(0, 1, 16), np.ones(16)),
        ("no light left (D = 0)", np.zeros(16), rng.uniform(0, 1, 16)),
        ("a trace of light (D = 1e-30)", np.full(16, 1e-30), rng.uniform(0, 1, 16)),
        ("three channels (chromatic extinction)", rng.uniform(0, 1, (32, 3)),
         rng.uniform(0, 1, (32, 3))),
    ]
    total = None
    for name, D, alpha in cases:
        D, alpha = D.astype(F32), alpha.astype(F32)
        got = np.asarray(call("attenuate", name, attenuate, D.copy(), alpha.copy()))
        if got.dtype != F32:
            raise CheckFailed("attenuate", name, detail=f"returned {got.dtype} for float32 input",
                              hint="keep float32: the light buffer is float32 (or float16) on a GPU")
        want = D.astype(np.float64) * (1.0 - alpha.astype(np.float64))

        def hint(idx, g, w, D=D, alpha=alpha):
            d, a = float(D[idx]), float(alpha[idx])
            if g > d or g < 0:
                return "a slice can only remove light: the result lies between 0 and D"
            if matches(g, d * np.exp(-a), 1e-5):
                return "alpha is the fraction of light the slice stops, not its optical depth"
            if matches(g, d * a, 1e-5):
                return "that is the light the slice stops; the buffer keeps what gets through"
            return None
        comp = compare("attenuate", name, "D'", got, want, tol, scale=D, axes=("texel", "channel"),
                       inputs_at=lambda idx, D=D, alpha=alpha: {
                           "D": exact(D[idx]), "alpha": exact(alpha[idx]), "dtype": "float32"},
                       hint=hint)
        total = comp if total is None else total.add(comp)
    return Passed("attenuate", summary(total, tol, "texels (relative to D)"), total.largest)


# --- the loop, on instrumented buffers ---------------------------------------------


class _Probe:
    """A light buffer that knows which slices' light passes made it."""

    def __init__(self, name: str, slices: Optional[list]):
        self.name, self.slices = name, slices

    def __repr__(self) -> str:
        return self.name


def _describe(events, limit: int = 8) -> str:
    out = []
    for ev in events[:limit]:
        if ev[0] == "eye":
            out.append(f"draw_slice({ev[1]}, {ev[2]})")
        else:
            out.append(f"draw_slice_light_view({ev[1]}, {ev[2]} -> {ev[3]})")
    return ", ".join(out) + (", ..." if len(events) > limit else "") if out else \
        "none (the loop called neither pass)"


def _run_probe(slice_loop, n: int):
    """Run the student's loop on probes; returns ``(events, eye_result, failure)``."""
    L0, L1 = _Probe("L0", []), _Probe("L1", None)   # L0 holds the light at slice 0
    events, problems = [], []

    def draw_slice(i, light, eye):
        if light is not L0 and light is not L1:
            problems.append(f"draw_slice({i}) got {light!r}, not one of the two light buffers")
        events.append(("eye", i, repr(light), None if light.slices is None else tuple(light.slices),
                       eye))
        return eye + [i]

    def draw_slice_light_view(i, src, dst):
        events.append(("light", i, repr(src), repr(dst),
                       None if src.slices is None else tuple(src.slices)))
        if src is dst:
            problems.append(f"draw_slice_light_view({i}) reads the buffer it writes ({src!r})")
        dst.slices = None if src.slices is None else src.slices + [i]

    eye = call("slice_loop", f"{n} slices", slice_loop, n, draw_slice, draw_slice_light_view, [],
               [L0, L1], inputs={"n_slices": str(n)})
    return events, eye, problems


def _loop_verdict(n: int, events, eye, problems) -> Optional[CheckFailed]:
    case = f"{n} slices"
    inputs = {"n_slices": str(n), "calls": _describe(events)}
    if problems:
        return CheckFailed("slice_loop", case, inputs=inputs, detail=problems[0],
                           hint="on a GPU a pass that reads the buffer it writes races: threads "
                           "read texels others already overwrote (and the blur of lesson 7 reads "
                           "neighbours); write into the other buffer, then swap the two")
    eyes = [e for e in events if e[0] == "eye"]
    drawn = [e[1] for e in eyes]
    if drawn != list(range(n)):
        return CheckFailed("slice_loop", case, inputs=inputs,
                           detail=f"eye passes for slices {drawn}, expected 0 to {n - 1} once "
                           "each, in light order", hint=_coverage_hint(drawn, n, "eye"))
    for _, i, buf, seen, eye_in in eyes:
        if eye_in != list(range(i)):
            return CheckFailed("slice_loop", case, inputs=inputs,
                               detail=f"draw_slice({i}) got the eye buffer after slices {eye_in}",
                               hint="pass each eye pass the eye buffer the previous one returned")
        if seen == tuple(range(i)):
            continue
        if seen is None:
            why = f"draw_slice({i}) read {buf}, which holds no light yet"
            hint = "the eye pass reads the buffer the last light pass wrote (slice 0: the first)"
        elif seen == tuple(range(i + 1)):
            why = f"draw_slice({i}) read light that slice {i}'s own light pass made"
            hint = ("a slice is lit by the slices before it only: its eye pass reads the light "
                    "before its own light pass takes effect")
        else:
            why = (f"draw_slice({i}) read the light after the passes of slices {list(seen)}, "
                   f"expected after slices {list(range(i))}")
            hint = "after each light pass, the buffer it wrote becomes the one to read: swap"
        return CheckFailed("slice_loop", case, inputs=inputs, detail=why, hint=hint)
    lights = [e for e in events if e[0] == "light"]
    done = [e[1] for e in lights]
    if done not in (list(range(n)), list(range(n - 1))):
        return CheckFailed("slice_loop", case, inputs=inputs,
                           detail=f"light passes for slices {done}, expected one per slice in order",
                           hint=_coverage_hint(done, n, "light"))
    if eye != list(range(n)):
        return CheckFailed("slice_loop", case, inputs=inputs,
                           detail="the loop did not return the eye buffer of the last eye pass")
    return None


def _coverage_hint(drawn: list, n: int, which: str) -> str:
    """What a loop that misses or repeats slices got wrong."""
    if drawn == list(range(1, n)):
        return (f"slice 0 gets no {which} pass: the loop starts at 1; every slice from the first "
                "(0) to the last (n - 1) is drawn")
    if drawn == list(range(n - 1)) and n > 1:
        return (f"the last slice (n - 1) gets no {which} pass: the loop stops one short; "
                "slices 0 to n - 1 are n slices")
    if drawn == list(range(n - 1, -1, -1)):
        return "the slices run backwards: the loop goes in light order, slice 0 first"
    if len(drawn) > n:
        return f"some slices get two {which} passes: one per slice"
    if not drawn:
        return f"no {which} pass was made: call it once per slice"
    return f"one {which} pass per slice, 0 to n - 1, in order"


def check_slice_loop(slice_loop) -> Passed:
    """``slice_loop(n, draw_slice, draw_slice_light_view, eye, light) -> eye`` on
    instrumented buffers, for 3, 1, 2 and 8 slices (3 first: a loop that skips
    the first or the last slice shows which; with 1 both look alike)."""
    for n in (3, 1, 2, 8):
        verdict = _loop_verdict(n, *_run_probe(slice_loop, n))
        if verdict is not None:
            raise verdict
    return Passed("slice_loop", "eye before light for every slice, slice i lit by slices < i, "
                  "no pass reading what it writes (1, 2, 3 and 8 slices)")


# --- the loop in the renderer ---------------------------------------------------------


class LightBuffers:
    """One of the two light buffers the loop ping-pongs: direct ``D`` and
    indirect ``I`` (or None), backend arrays, written in place by a light pass."""

    def __init__(self, D, I=None):
        self.D, self.I = D, I


def render_with_loop(slice_loop):
    """:func:`cpu_reference.slicer.render_half_angle` with the student's loop
    driving the reference's stages (same signature, so it can replace it)."""
    def render_half_angle(scene, medium, B, features, *, method, trace=None, progress=False,
                          **options):
        xp = B.xp
        n = scene.render.slices
        use_light = features.light_pass
        F = _frame_setup.setup_frame(B, scene, medium, features, n, light_buffer=use_light,
                        light_pass=use_light)
        H, W = F.shape_hw
        ce = 3 if F.medium.extinction is not None else 1
        cl = 3 if F.medium.extinction_light is not None else 1
        C = xp.zeros((H * W, 3), dtype=B.dtype, device=B.device)
        T = xp.ones((H * W, ce), dtype=B.dtype, device=B.device)
        Q = F.light.res_u * F.light.res_v if use_light else 1

        def buffers(value):
            return LightBuffers(xp.full((Q, cl), value, dtype=B.dtype, device=B.device),
                                xp.full((Q, 3), value, dtype=B.dtype, device=B.device)
                                if features.indirect else None)

        def draw_slice(i, light, eye):
            state = _light_buffer.LightState(light.D, light.I) if use_light else None
            return _slicer.draw_slice(B, F, i, state, eye[0], eye[1], method, features, scene)

        def draw_slice_light_view(i, src, dst):
            if use_light:
                new = _light_buffer.draw_slice_light_view(B, F, i, _light_buffer.LightState(
                    src.D, src.I), scene)
                src_D, src_I = new.D, new.I
            else:
                src_D, src_I = src.D, src.I
            dst.D[...] = src_D
            if dst.I is not None:
                dst.I[...] = src_I

        # the second buffer starts as garbage: a loop that reads it early shows it
        light = [buffers(1.0), buffers(float("nan"))]
        C, T = slice_loop(n, draw_slice, draw_slice_light_view, (C, T), light)
        img = _compositing.composite_result(C, T, F.background)
        return RenderResult(B.to_numpy(xp.reshape(img, (H, W, 3))).astype(np.float32), features)
    return render_half_angle


def check_render(slice_loop, attenuate, slices: int = 24) -> Passed:
    """Your loop and ``attenuate`` render the lopsided scene (medium up to the
    box's corners, so the first and last slices count; an albedo that differs
    front and back) in ``shadowed``, light behind and facing the viewer, and
    ``single``, as the reference does.

    Tolerance: ``4 (slices + 2) EPS32`` of the brightest pixel (a rounding per
    slice and operation, in whatever order your code does them).
    """
    tol = Tolerance(rtol=4 * (slices + 2) * EPS32, why="float32 roundings over the slices")
    worst = 0.0
    for method, direction in (("shadowed", (0.6, -0.7, -0.2)), ("shadowed", (-0.3, 0.2, 1.0)),
                              ("single", (0.6, -0.7, -0.2))):
        scene, medium = lopsided(method, direction=direction, slices=slices)
        want = render(scene, method, "numpy", medium=medium).image
        stages = {"render_half_angle": render_with_loop(slice_loop)}
        if method == "shadowed":
            stages["attenuate"] = attenuate
        side = "light behind the viewer" if direction[2] < 0 else "light facing the viewer"
        try:
            with student_stages(**stages):
                got = render(scene, method, "numpy", medium=medium).image
        except FloatingPointError:
            raise CheckFailed("render", f"{method} lopsided scene, {side}",
                              detail="the image has NaN pixels",
                              hint="an eye pass read the second light buffer before any light "
                              "pass wrote it (it starts as NaN here)") from None
        side = "light behind the viewer" if direction[2] < 0 else "light facing the viewer"
        comp = compare_images("render", f"{method} lopsided scene, {side}, {slices} slices",
                              got, want, tol, hint=lambda *_: _render_hint(slice_loop, attenuate))
        worst = max(worst, comp.largest)
    return Passed("render", f"your loop renders shadowed (both orders) and single of the "
                  f"lopsided scene to within "
                  f"{worst:.2g} of the reference (allowed {tol.describe()})", worst)


def _render_hint(slice_loop, attenuate) -> str:
    for check, fn, name in ((check_slice_loop, slice_loop, "slice_loop"),
                            (check_attenuate, attenuate, "attenuate")):
        try:
            check(fn)
        except CheckFailed as e:
            return f"{name} fails its own check ({e.case}): fix that first"
    return "both pass their own checks: does the loop call the passes with the buffers it is given?"


def slab_errors(slice_loop=None, attenuate=None, slice_counts=SLICE_COUNTS):
    """Signed relative errors ``(rendered - closed form) / closed form`` of the
    reflecting slab in ``shadowed``, with the given loop and attenuation (the
    reference's where None)."""
    stages = {}
    if slice_loop is not None:
        stages["render_half_angle"] = render_with_loop(slice_loop)
    if attenuate is not None:
        stages["attenuate"] = attenuate
    errs = []
    for n in slice_counts:
        scene, medium, expected = reflecting_slab(n)
        with student_stages(**stages):
            value = float(render(scene, "shadowed", "numpy", medium=medium).image.mean())
        errs.append((value - expected) / expected)
    return errs


def _culprit(slice_loop, attenuate, what: str) -> str:
    """Which of the two the slab's error comes from: each is tried with the
    reference's other (at 256 slices only, where the error is smallest)."""
    scene, medium, expected = reflecting_slab(SLICE_COUNTS[-1])

    def off(**stages) -> bool:
        with student_stages(**stages):
            value = float(render(scene, "shadowed", "numpy", medium=medium).image.mean())
        return not 0 < (value - expected) / expected < 0.03
    if off(render_half_angle=render_with_loop(slice_loop)):
        return (f"{what}; with the reference's attenuation your loop is still off: does each "
                "slice read the light the previous light pass wrote (swap the buffers)? The "
                "slice_loop check above says where")
    if off(attenuate=attenuate):
        return f"{what}; with the reference's loop your attenuate is still off: check it first"
    return f"{what}; each is right with the reference's other: look at how your two work together"


def check_convergence(slice_loop, attenuate) -> Passed:
    """The slab with your loop and ``attenuate``: the error against the closed
    form is positive (light misses its own slice's attenuation), falls at order
    about 1 (0.7 to 1.4), and is under 3% at 256 slices."""
    errs = slab_errors(slice_loop, attenuate)
    table = ", ".join(f"{n}: {e:+.4f}" for n, e in zip(SLICE_COUNTS, errs))
    case = "reflecting slab, tau = 1, 32 to 256 slices"
    inputs = {"relative errors by slice count": table}
    if not all(np.isfinite(errs)):
        raise CheckFailed("convergence", case, inputs=inputs, detail="non-finite errors")
    if not all(e > 0 for e in errs):
        raise CheckFailed("convergence", case, inputs=inputs,
                          detail="rendered below the closed form",
                          hint=_culprit(slice_loop, attenuate, "too little light reaches the "
                                        "slices"))
    order = convergence_order(SLICE_COUNTS, np.abs(errs))
    if not abs(errs[-1]) < 0.03:
        raise CheckFailed("convergence", case, inputs=inputs,
                          detail=f"error {errs[-1]:+.4f} at 256 slices (allowed 0.03)",
                          hint=_culprit(slice_loop, attenuate, "with the right loop and light "
                                        "pass the error is about 1.6% at 256 slices"))
    if not 0.7 < order < 1.4:
        raise CheckFailed("convergence", case, inputs=inputs,
                          detail=f"measured order {order:.2f}, expected about 1 (0.7 to 1.4)")
    return Passed("convergence", f"order {order:.2f}, error {errs[-1]:+.4f} at 256 slices, "
                  "above the closed form as it must be", errs[-1])


CHECKS = (
    (check_attenuate, ("attenuate",)),
    (check_slice_loop, ("slice_loop",)),
    (check_render, ("slice_loop", "attenuate")),
    (check_convergence, ("slice_loop", "attenuate")),
)
