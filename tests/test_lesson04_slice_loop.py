"""Lesson 4's checker: the reference passes with other correct forms (the
issue's ``D - D*a`` among them), and the plausible wrong answers kept here
fail: the off-by-one of the loop (bias sign on the slab), a pass that reads
what it writes, a loop that never swaps."""
from __future__ import annotations

import numpy as np
import pytest

from cpu_reference.light_buffer import draw_slice_light_view_direct
from lessons import lesson04_slice_loop as L
from lessons.checking import CheckFailed


def _loop(n, draw_slice, draw_slice_light_view, eye, light):
    src, dst = light
    for i in range(n):
        eye = draw_slice(i, src, eye)
        draw_slice_light_view(i, src, dst)
        src, dst = dst, src
    return eye


def _loop_by_parity(n, draw_slice, draw_slice_light_view, eye, light):
    """Correct too: buffer i % 2 holds slice i's light; the light pass may run
    before the eye pass since it writes the other buffer (on a GPU they overlap)."""
    for i in range(n):
        if i + 1 < n:                                   # the last light pass is never read
            draw_slice_light_view(i, light[i % 2], light[(i + 1) % 2])
        eye = draw_slice(i, light[i % 2], eye)
    return eye


def test_reference_and_other_correct_forms_pass():
    L.check_attenuate(draw_slice_light_view_direct)
    L.check_attenuate(lambda D, a: D - D * a)            # refused by the old 1e-6 tolerance
    L.check_attenuate(lambda D, a: (D.astype(np.float64) * (1 - a)).astype(np.float32))
    for loop in (_loop, _loop_by_parity):
        L.check_slice_loop(loop)
        L.check_render(loop, draw_slice_light_view_direct)
    order = L.check_convergence(_loop, lambda D, a: D - D * a)
    assert 0 < order.largest < 0.03


def test_d_minus_d_alpha_near_opaque_is_accepted():
    """The issue's case: ``D - D*a`` near alpha = 1 is off by more than the old
    1e-6 relative to its result, yet within two roundings on the scale of D."""
    rng = np.random.default_rng(0)
    D = rng.uniform(0, 1, 4096).astype(np.float32)
    a = rng.uniform(0.97, 0.99, 4096).astype(np.float32)
    truth = D.astype(np.float64) * (1 - a.astype(np.float64))
    rel = np.abs((D - D * a) - truth) / truth
    assert rel.max() > 1e-6                              # what the old checker refused
    assert np.all(np.abs((D - D * a) - truth) <= 2 * 2.0 ** -23 * D)
    L.check_attenuate(lambda D, a: D - D * a)


WRONG_ATTENUATE = [
    ("opacity taken for optical depth", lambda D, a: D * np.exp(-a), "optical depth"),
    ("subtracting the opacity", lambda D, a: D - a, r"between 0 and D"),
    ("keeping what is stopped", lambda D, a: D * a, "stops"),
    ("float64 result", lambda D, a: D.astype(np.float64) * (1 - a), "float32"),
]


def _light_first(n, draw_slice, draw_slice_light_view, eye, light):
    src, dst = light
    for i in range(n):
        draw_slice_light_view(i, src, dst)
        src, dst = dst, src
        eye = draw_slice(i, src, eye)
    return eye


def _one_buffer(n, draw_slice, draw_slice_light_view, eye, light):
    for i in range(n):
        eye = draw_slice(i, light[0], eye)
        draw_slice_light_view(i, light[0], light[0])
    return eye


def _no_swap(n, draw_slice, draw_slice_light_view, eye, light):
    for i in range(n):
        eye = draw_slice(i, light[0], eye)
        draw_slice_light_view(i, light[0], light[1])
    return eye


def _reads_the_written(n, draw_slice, draw_slice_light_view, eye, light):
    src, dst = light
    for i in range(n):
        eye = draw_slice(i, dst, eye)
        draw_slice_light_view(i, src, dst)
        src, dst = dst, src
    return eye


def _first_eye_again(n, draw_slice, draw_slice_light_view, eye, light):
    src, dst = light
    out = eye
    for i in range(n):
        out = draw_slice(i, src, eye)                   # composites into the first buffer each time
        draw_slice_light_view(i, src, dst)
        src, dst = dst, src
    return out


WRONG_LOOPS = [
    ("light pass before the eye pass (off by one)", _light_first, "own light pass"),
    ("one buffer: a pass reads what it writes", _one_buffer, "reads the buffer it writes"),
    ("never swaps", _no_swap, "swap"),
    ("eye reads the buffer being written", _reads_the_written, "holds no light yet"),
    ("eye buffer not carried", _first_eye_again, "previous one returned"),
]


@pytest.mark.parametrize("label, wrong, hint", WRONG_ATTENUATE, ids=[w[0] for w in WRONG_ATTENUATE])
def test_wrong_attenuation_fails(label, wrong, hint):
    with pytest.raises(CheckFailed, match=hint):
        L.check_attenuate(wrong)


@pytest.mark.parametrize("label, wrong, hint", WRONG_LOOPS, ids=[w[0] for w in WRONG_LOOPS])
def test_wrong_loop_fails(label, wrong, hint):
    with pytest.raises(CheckFailed, match=hint):
        L.check_slice_loop(wrong)


def test_the_off_by_one_shows_as_the_bias_sign_on_the_slab():
    with pytest.raises(CheckFailed, match="below the closed form"):
        L.check_convergence(_light_first, draw_slice_light_view_direct)
    errs = L.slab_errors(_light_first)
    assert all(e < 0 for e in errs)                     # lit through itself: too dark


@pytest.mark.parametrize("wrong", [_light_first, _no_swap])
def test_wrong_loop_renders_a_wrong_image(wrong):
    with pytest.raises(CheckFailed, match="render"):
        L.check_render(wrong, draw_slice_light_view_direct)


def test_wrong_attenuation_breaks_convergence():
    with pytest.raises(CheckFailed, match="convergence"):
        L.check_convergence(_loop, lambda D, a: D - a)
    with pytest.raises(CheckFailed, match="0.03"):       # no attenuation: no shadows
        L.check_convergence(_loop, lambda D, a: D.copy())


def test_messages_never_print_the_formula():
    for _, wrong, _ in WRONG_ATTENUATE:
        with pytest.raises(CheckFailed) as e:
            L.check_attenuate(wrong)
        assert "(1 - alpha)" not in str(e.value) and "D (1" not in str(e.value)


def _from_one(n, draw_slice, draw_slice_light_view, eye, light):
    src, dst = light
    for i in range(1, n):
        eye = draw_slice(i, src, eye)
        draw_slice_light_view(i, src, dst)
        src, dst = dst, src
    return eye


def _one_short(n, draw_slice, draw_slice_light_view, eye, light):
    src, dst = light
    for i in range(n - 1):
        eye = draw_slice(i, src, eye)
        draw_slice_light_view(i, src, dst)
        src, dst = dst, src
    return eye


def _forgot_swap(n, draw_slice, draw_slice_light_view, eye, light):
    src, dst = light
    for i in range(n):
        eye = draw_slice(i, src, eye)
        draw_slice_light_view(i, src, dst)
    return eye


@pytest.mark.parametrize("wrong, hint", [(_from_one, "slice 0 gets no eye pass"),
                                         (_one_short, "last slice")], ids=["range(1, n)",
                                                                           "range(n - 1)"])
def test_a_skipped_first_or_last_slice_is_named(wrong, hint):
    """The issue's case: "eye passes for slices [], expected 0 to 0" and no hint."""
    with pytest.raises(CheckFailed, match=hint) as e:
        L.check_slice_loop(wrong)
    assert "calls = ," not in str(e.value) and "calls = \n" not in str(e.value)


@pytest.mark.parametrize("wrong", [_from_one, _one_short], ids=["range(1, n)", "range(n - 1)"])
def test_a_skipped_slice_fails_the_render_too(wrong, tmp_path):
    """On the old symmetric blob the first and last slices were empty and
    these loops rendered the reference's image; the lopsided scene has medium
    in them. The failure writes yours / reference / difference."""
    from lessons.views import pictures_to
    with pictures_to(tmp_path), pytest.raises(CheckFailed, match="render") as e:
        L.check_render(wrong, draw_slice_light_view_direct)
    assert "slice_loop fails its own check" in str(e.value)
    assert "picture: " in str(e.value) and list(tmp_path.glob("check_render_*.png"))


def test_a_forgotten_swap_is_blamed_on_the_loop_not_attenuate():
    with pytest.raises(CheckFailed, match="convergence") as e:
        L.check_convergence(_forgot_swap, draw_slice_light_view_direct)
    assert "swap" in str(e.value) and "check attenuate first" not in str(e.value)
