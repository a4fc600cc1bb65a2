"""The lesson checkers accept the reference and reject classic mistakes."""
import math

import numpy as np
import pytest

from cpu_reference.compositing import composite_under
from cpu_reference.geometry import calc_vectors
from cpu_reference.light_buffer import draw_slice_light_view_direct
from cpu_reference.phase import hg_eval
from cpu_reference.transfer import opacity
from lessons import lesson01_compositing as L
from lessons import lesson02_half_angle as L2
from lessons import lesson03_light_buffer as L3
from lessons import lesson04_phase_functions as L4
from volgi.closed_forms import slab_reflected, slab_scene


def _normalize(v):
    return v / np.linalg.norm(v)


def test_checkers_accept_reference():
    L.check_opacity(opacity)
    L.check_composite_under(composite_under)


def test_checkers_reject_classic_mistakes():
    with pytest.raises(AssertionError):   # 1 - exp(-tau) cancels to 0 for thin slices
        L.check_opacity(lambda s, ds: np.float32(1) - np.exp(-s * ds))
    with pytest.raises(AssertionError):   # over instead of under
        L.check_composite_under(lambda C, T, c, a: (c + (1 - a) * C, T * (1 - a)))


# --- lesson 2: half vector and compositing order ---------------------------------

def test_half_angle_checker_accepts_reference():
    L2.check_calc_vectors(calc_vectors)                      # SliceVectors as returned
    L2.check_calc_vectors(lambda d, w: (calc_vectors(d, w).h, calc_vectors(d, w).front_to_back))


def test_half_angle_checker_rejects_always_d_plus_w():
    def always_sum(d_v, w_l):     # ignores the light facing the viewer
        d_v, w_l = _normalize(d_v), _normalize(w_l)
        with np.errstate(invalid="ignore"):
            return _normalize(d_v + w_l), bool(np.dot(d_v, w_l) >= 0)
    with pytest.raises(AssertionError, match="not finite"):
        L2.check_calc_vectors(always_sum)


def test_half_angle_checker_rejects_wrong_order_flag():
    with pytest.raises(AssertionError, match="front_to_back"):
        L2.check_calc_vectors(lambda d, w: (calc_vectors(d, w).h,
                                            not calc_vectors(d, w).front_to_back))
    def strict(d_v, w_l):         # dot > 0 instead of >= 0: wrong at exactly 90 degrees
        d_v, w_l = _normalize(d_v), _normalize(w_l)
        front = bool(np.dot(d_v, w_l) > 0)
        return _normalize(d_v + w_l if front else w_l - d_v), front
    with pytest.raises(AssertionError, match="90 degrees"):
        L2.check_calc_vectors(strict)


# --- lesson 3: light buffer and the first-order bias -----------------------------

def test_light_buffer_checkers_accept_reference():
    L3.check_attenuate(draw_slice_light_view_direct)
    order, errs = L3.check_convergence(draw_slice_light_view_direct)
    assert 0.7 < order < 1.4 and errs[-1] < errs[0]


def test_light_buffer_checkers_reject_mistakes():
    with pytest.raises(AssertionError, match="expected D"):   # opacity taken for optical depth
        L3.check_attenuate(lambda D, a: D * np.exp(-a))
    with pytest.raises(AssertionError, match=r"\[0, D\]"):    # subtracting the opacity
        L3.check_attenuate(lambda D, a: D - a)
    with pytest.raises(AssertionError, match="convergence"):  # subtracting, in the renderer
        L3.check_convergence(lambda D, a: D - a)
    with pytest.raises(AssertionError, match="convergence"):  # no attenuation: no shadows
        L3.check_convergence(lambda D, a: D.copy())


def test_light_buffer_lesson_slab_matches_closed_forms():
    """The lesson's slab is volgi.closed_forms' slab (same closed form)."""
    scene, medium, expected = L3.slab_scene(64)
    ref_scene, ref_medium, mu0, mu, ct = slab_scene(slices=64, pixels=16, g=0.5)
    p = float(hg_eval(np.array([ct]), 0.5)[0])
    assert math.isclose(expected, slab_reflected(0.8, 1.0, p, mu0, mu, 1.0), rel_tol=1e-12)
    assert scene.light == ref_scene.light and scene.camera == ref_scene.camera
    assert scene.render == ref_scene.render and scene.medium == ref_scene.medium
    np.testing.assert_array_equal(medium.sigma_t, ref_medium.sigma_t)
    assert medium.box_min == ref_medium.box_min and medium.box_max == ref_medium.box_max


# --- lesson 4: Henyey-Greenstein, stable -----------------------------------------

def test_phase_checker_accepts_reference():
    L4.check_hg(hg_eval)


def test_phase_checker_rejects_naive_form():
    def naive(mu, g):             # 1 + g^2 - 2 g mu cancels to 0 at g = 0.9999, mu = 1
        with np.errstate(divide="ignore", invalid="ignore"):
            return (1 - g * g) / (4 * np.pi * (1 + g * g - 2 * g * mu) ** 1.5)
    with pytest.raises(AssertionError, match="forward peak"):
        L4.check_hg(naive)
    assert not np.isfinite(naive(np.array([1.0], np.float32), L4.G_EXTREME)[0])


def test_phase_checker_rejects_other_mistakes():
    def forward_only(mu, g):      # stable for g >= 0 only: cancels at g = -0.9999, mu = -1
        d = (1 - g) ** 2 + 2 * g * (1 - mu)
        with np.errstate(divide="ignore", invalid="ignore"):
            return (1 - g) * (1 + g) / (4 * np.pi) / (d * np.sqrt(d))
    with pytest.raises(AssertionError, match="g < 0"):
        L4.check_hg(forward_only)
    with pytest.raises(AssertionError, match="4 pi"):        # normalised to 4 pi
        L4.check_hg(lambda mu, g: 4 * np.pi * hg_eval(mu, g))
    with pytest.raises(AssertionError):                      # mu sign flipped
        L4.check_hg(lambda mu, g: hg_eval(-mu, g))
