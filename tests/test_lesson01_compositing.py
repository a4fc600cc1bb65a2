"""Lesson 1's checker: it passes the reference and other correct forms, and
fails the plausible wrong answers kept here (the issue's among them).

Expected values inside the checker are float64 evaluations of the definitions
on the same float32 inputs; what is tested here is that a correct answer is
never refused (float32 tolerance derived in the checker) and a wrong one
always is, with the hint that fits.
"""
from __future__ import annotations

import numpy as np
import pytest

from cpu_reference.compositing import composite_over, composite_under
from cpu_reference.transfer import correct_opacity, correct_premultiplied, opacity
from lessons import lesson01_compositing as L
from lessons.checking import CheckFailed

F32 = np.float32


def _under_in_place(C, T, c, alpha):
    C += T * c
    T *= 1 - alpha
    return C, T


def _under_commuted(C, T, c, alpha):
    """Algebraically equal: the products commuted, the transmittance as a difference."""
    return C + c * T, T - T * alpha


def _corrected_through_optical_depth(alpha, ds, ds0):
    """Opacity -> optical depth per ds0 -> scaled to ds -> opacity (in float32)."""
    if ds == 0:
        return np.zeros_like(alpha)
    with np.errstate(divide="ignore"):
        tau0 = -np.log1p(-alpha)                 # inf for alpha = 1
    return -np.expm1(-tau0 * F32(ds / ds0))


def _over_in_place(C, T, c, alpha):
    C *= 1 - alpha
    C += c
    T *= 1 - alpha
    return C, T


def test_reference_and_other_correct_forms_pass():
    L.check_opacity(opacity)
    L.check_opacity(lambda s, ds: (-np.expm1(-(s.astype(np.float64) * ds))).astype(F32))
    for under in (composite_under, _under_in_place, _under_commuted):
        L.check_composite_under(under)
    for over in (composite_over, _over_in_place):
        L.check_composite_over(over)
    L.check_under_equals_over(_under_in_place, _over_in_place)
    L.check_correct_opacity(correct_opacity)
    L.check_correct_opacity(_corrected_through_optical_depth)
    L.check_correct_premultiplied(correct_premultiplied)
    L.check_render(opacity, _under_in_place, _over_in_place)


def test_the_in_place_under_is_not_fooled_by_shared_buffers():
    """The old checker gave the student and the reference one array; an
    in-place solution then double-counted. Here it passes, and a solution that
    keeps a private copy of the buffer between calls fails."""
    L.check_composite_under(_under_in_place)
    state = {}

    def stale(C, T, c, alpha):           # ignores the buffer it is given
        C0, T0 = state.get("CT", (np.zeros_like(C), np.ones_like(T)))
        state["CT"] = (C0 + T0 * c, T0 * (1 - alpha))
        return state["CT"]
    with pytest.raises(CheckFailed):
        L.check_composite_under(stale)


WRONG_OPACITY = [
    ("1 - exp(-tau) in float32", lambda s, ds: F32(1) - np.exp(-s * ds), r"exp\(x\) - 1 without"),
    ("transmittance", lambda s, ds: np.exp(-s * ds), "transmittance"),
    ("optical depth", lambda s, ds: s * ds, "optical depth"),
    ("float64 result", lambda s, ds: -np.expm1(-s.astype(np.float64) * ds), "float64"),
    ("ds forgotten", lambda s, ds: -np.expm1(-s), "ds is missing"),
]
WRONG_UNDER = [
    ("C + T (c / a) a: NaN at alpha = 0", lambda C, T, c, a: (C + T * (c / a) * a, T * (1 - a)),
     "0/0"),
    ("over instead of under", lambda C, T, c, a: (c + (1 - a) * C, T * (1 - a)), "over operator"),
    ("T updated first", lambda C, T, c, a: (C + T * (1 - a) * c, T * (1 - a)), "before this"),
    ("c premultiplied twice", lambda C, T, c, a: (C + T * a * c, T * (1 - a)), "premultiplied"),
    ("no transmittance", lambda C, T, c, a: (C + c, T * (1 - a)), "transmittance"),
    ("T keeps what is stopped", lambda C, T, c, a: (C + T * c, T * a), "lets through"),
    ("the slides' opacity A = 1 - T, round-tripped in float32",
     lambda C, T, c, a: (C + (1 - (1 - T)) * c, T * (1 - a)), "use T as it is"),
]
WRONG_OVER = [
    ("under instead of over", lambda C, T, c, a: (C + T * c, T * (1 - a)), "under operator"),
    ("nothing hidden", lambda C, T, c, a: (c + C, T * (1 - a)), "hides"),
    ("own colour hidden", lambda C, T, c, a: ((1 - a) * (C + c), T * (1 - a)), "own colour"),
    ("(c / a) a: NaN at alpha = 0", lambda C, T, c, a: (c / a * a + (1 - a) * C, T * (1 - a)), "0/0"),
]
WRONG_CORRECTION = [
    ("1 - (1 - a)^r in float32", lambda a, ds, ds0: 1 - (1 - a) ** (ds / ds0), "logarithm"),
    ("scaled linearly", lambda a, ds, ds0: a * (ds / ds0), "do not add"),
    ("ratio inverted", lambda a, ds, ds0: -np.expm1((ds0 / ds) * np.log1p(-a)) if ds else a,
     "inverted"),
    ("NaN for ds = 0 at alpha = 1", lambda a, ds, ds0: -np.expm1((ds / ds0) * np.log1p(-a)),
     "0 times -inf"),
]
WRONG_PREMULTIPLIED = [
    ("0/0 at alpha = 0", lambda c, a, an: c / a * an, "0/0"),
    ("old opacity kept", lambda c, a, an: c * an, "old opacity"),
    ("scale inverted", lambda c, a, an: np.divide(c * a, an, out=np.zeros_like(c), where=an > 0),
     None),
]


@pytest.mark.parametrize("label, wrong, hint", WRONG_OPACITY, ids=[w[0] for w in WRONG_OPACITY])
def test_wrong_opacity_fails(label, wrong, hint):
    with pytest.raises(CheckFailed, match=hint):
        L.check_opacity(wrong)


@pytest.mark.parametrize("label, wrong, hint", WRONG_UNDER, ids=[w[0] for w in WRONG_UNDER])
def test_wrong_under_fails_with_the_fitting_hint(label, wrong, hint):
    with pytest.raises(CheckFailed, match=hint):
        L.check_composite_under(wrong)


@pytest.mark.parametrize("label, wrong, hint", WRONG_OVER, ids=[w[0] for w in WRONG_OVER])
def test_wrong_over_fails_with_the_fitting_hint(label, wrong, hint):
    with pytest.raises(CheckFailed, match=hint):
        L.check_composite_over(wrong)


@pytest.mark.parametrize("label, wrong, hint", WRONG_CORRECTION,
                         ids=[w[0] for w in WRONG_CORRECTION])
def test_wrong_opacity_correction_fails(label, wrong, hint):
    with pytest.raises(CheckFailed, match=hint):
        L.check_correct_opacity(wrong)


@pytest.mark.parametrize("label, wrong, hint", WRONG_PREMULTIPLIED,
                         ids=[w[0] for w in WRONG_PREMULTIPLIED])
def test_wrong_premultiplied_fails(label, wrong, hint):
    with pytest.raises(CheckFailed, match=hint):
        L.check_correct_premultiplied(wrong)


def test_a_wrong_value_no_known_mistake_explains_still_gets_a_hint():
    from lessons.checking import UNMATCHED_HINT
    inverted = {w[0]: w[1] for w in WRONG_PREMULTIPLIED}["scale inverted"]
    with pytest.raises(CheckFailed) as e:
        L.check_correct_premultiplied(inverted)
    assert f"hint: {UNMATCHED_HINT}" in str(e.value) and "inputs: " in str(e.value)


def test_alpha_0_and_1_are_tried():
    """The old checker drew alpha from (0, 0.3) only; the stacks now hold both ends."""
    rng = np.random.default_rng(0)
    alpha, _ = L._slice_stack(rng, "transparent", 16, 40)
    assert (alpha == 0).any()
    alpha, c = L._slice_stack(rng, "opaque", 16, 40)
    assert (alpha == 1).any() and np.all(c <= np.broadcast_to(alpha, c.shape))


def test_the_thin_slice_hint_only_where_it_fits():
    """The old checker printed "(thin slices need expm1)" for every failure."""
    with pytest.raises(CheckFailed) as e:
        L.check_opacity(lambda s, ds: np.exp(-s * ds))
    assert "exp(x) - 1" not in str(e.value)


def test_under_equals_over_catches_a_wrong_pair():
    with pytest.raises(CheckFailed, match="look at composite_over") as e:
        L.check_under_equals_over(composite_under, lambda C, T, c, a: (c + C, T * (1 - a)))
    assert "output your over's C[" in str(e.value)


def test_under_equals_over_never_calls_the_students_output_expected():
    """The issue's case: under written as over, against a right over, printed
    the student's broken under as "expected"."""
    under_as_over = {w[0]: w[1] for w in WRONG_UNDER}["over instead of under"]
    with pytest.raises(CheckFailed) as e:
        L.check_under_equals_over(under_as_over, _over_in_place)
    text = str(e.value)
    assert "your under, front to back, against the stack's composite (float64)" in text
    assert "output your under's C[" in text and "look at composite_under" in text


@pytest.mark.parametrize("stage, wrong", [
    ("composite_under", {w[0]: w[1] for w in WRONG_UNDER}["over instead of under"]),
    ("composite_over", {w[0]: w[1] for w in WRONG_OVER}["under instead of over"])], ids=["under as over",
                                                                         "over as under"])
def test_an_operator_in_the_wrong_order_fails_the_render(stage, wrong, tmp_path):
    """On the old symmetric blob with one albedo the order of the slices did
    not change the image, so these passed the render check; the lopsided
    scene's albedo differs front and back."""
    from lessons.views import pictures_to
    ops = {"composite_under": composite_under, "composite_over": composite_over, stage: wrong}
    with pictures_to(tmp_path), pytest.raises(CheckFailed, match="render") as e:
        L.check_render(opacity, ops["composite_under"], ops["composite_over"])
    assert f"{stage} fails its own check" in str(e.value)
    assert len(list(tmp_path.glob("check_render_*.png"))) >= 1


def test_wrong_operator_in_the_renderer_fails():
    with pytest.raises(CheckFailed, match="render"):
        L.check_render(opacity, lambda C, T, c, a: (C + c, T * (1 - a)), composite_over)


FORMULAS = ("expm1(-", "-expm1", "(1 - alpha) C", "C + T c", "T * c", "log1p")


def test_messages_never_print_the_formula():
    cases = [(L.check_opacity, w) for _, w, _ in WRONG_OPACITY] + \
        [(L.check_composite_under, w) for _, w, _ in WRONG_UNDER] + \
        [(L.check_composite_over, w) for _, w, _ in WRONG_OVER] + \
        [(L.check_correct_opacity, w) for _, w, _ in WRONG_CORRECTION]
    for check, wrong in cases:
        with pytest.raises(CheckFailed) as e:
            check(wrong)
        assert not any(f in str(e.value) for f in FORMULAS), str(e.value)
