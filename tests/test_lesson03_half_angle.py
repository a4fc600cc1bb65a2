"""Lesson 3's checker: the reference and other correct forms pass, the
plausible wrong answers kept here fail (the issue's rounding complaint among
them: the near-90-degree inputs are printed exactly)."""
from __future__ import annotations

import itertools

import numpy as np
import pytest

from lessons import lesson03_half_angle as L
from lessons.checking import CheckFailed
from volgi.frame import calc_vectors, slice_planes


def _n(v):
    return v / np.linalg.norm(v)


def _pair(d_v, w_l):
    r = calc_vectors(d_v, w_l)
    return r.h, r.front_to_back


def _by_angles(d_v, w_l):
    """Another correct form: the bisector from the angle, through a rotation-free sum
    of unit vectors scaled by 1 / (2 cos(theta/2))."""
    d, w = _n(np.asarray(d_v, float)), _n(np.asarray(w_l, float))
    front = bool(d @ w >= 0)
    a = d if front else -d
    return (a + w) / np.sqrt(2.0 * (1.0 + a @ w)), front


def _corners(lo, hi):
    return np.array(list(itertools.product(*zip(lo, hi))), float)


def _planes_with_linspace(h, lo, hi, n):
    """Another correct form: interval centres from a linspace of the edges."""
    along = _corners(lo, hi) @ h
    edges = np.linspace(along.min(), along.max(), n + 1)
    return 0.5 * (edges[1:] + edges[:-1]), (along.max() - along.min()) / n


def test_reference_and_other_correct_forms_pass():
    L.check_calc_vectors(calc_vectors)              # SliceVectors as the core returns it
    L.check_calc_vectors(_pair)
    L.check_calc_vectors(_by_angles)
    L.check_slice_planes(slice_planes)
    L.check_slice_planes(_planes_with_linspace)
    L.check_slice_ds(lambda h, d, dh: dh / abs(np.dot(h, d)))
    L.check_slice_ds(lambda h, d, dh: dh / np.float32(abs(np.dot(h, d))))   # float32 cosine
    L.check_sliced_transmittance(_pair, slice_planes)
    L.check_sliced_transmittance(_by_angles, _planes_with_linspace)


def _always_sum(d_v, w_l):
    d, w = _n(d_v), _n(w_l)
    with np.errstate(invalid="ignore"):
        return _n(d + w), bool(d @ w >= 0)


def _strict(d_v, w_l):
    d, w = _n(d_v), _n(w_l)
    front = bool(d @ w > 0)
    return _n(d + w if front else w - d), front


def _unnormalised(d_v, w_l):
    front = bool(np.dot(d_v, w_l) >= 0)
    return _n(d_v + w_l if front else w_l - d_v), front


def _inverted_light(d_v, w_l):
    d, w = _n(d_v), _n(w_l)
    front = bool(d @ w >= 0)
    return _n(d + w if front else d - w), front


def _flag_flipped(d_v, w_l):
    h, front = _pair(d_v, w_l)
    return h, not front


WRONG_VECTORS = [
    ("normalize(d_v + w_l) always: 0/0 when the light faces the viewer", _always_sum,
     "(?s)not finite.*inverted view"),
    ("dot > 0 instead of >= 0", _strict, "exactly 90 degrees"),
    ("inputs not normalised", _unnormalised, "same angle"),
    ("h against the light when it faces the viewer", _inverted_light, "last to first"),
    ("order flag flipped", _flag_flipped, "front_to_back = False, expected True"),
]


def _planes_at_edges(h, lo, hi, n):
    along = _corners(lo, hi) @ h
    return np.linspace(along.min(), along.max(), n), (along.max() - along.min()) / max(n - 1, 1)


def _planes_descending(h, lo, hi, n):
    s, dh = slice_planes(h, lo, hi, n)
    return s[::-1], dh


def _planes_from_two_corners(h, lo, hi, n):
    a, b = float(np.dot(lo, h)), float(np.dot(hi, h))
    return a + (np.arange(n) + 0.5) * (b - a) / n, (b - a) / n


WRONG_PLANES = [
    ("planes at the interval edges", _planes_at_edges, "equal intervals"),
    ("planes in the wrong order", _planes_descending, "first to last"),
    ("extent from box_min and box_max only", _planes_from_two_corners, "8 of its corners"),
]
WRONG_DS = [
    ("multiplied by the cosine", lambda h, d, dh: dh * abs(np.dot(h, d)), "further than dh"),
    ("signed cosine", lambda h, d, dh: dh / np.dot(h, d), "positive"),
    ("dh itself", lambda h, d, dh: dh, "at an angle"),
]


@pytest.mark.parametrize("label, wrong, hint", WRONG_VECTORS, ids=[w[0] for w in WRONG_VECTORS])
def test_wrong_half_vector_fails(label, wrong, hint):
    with pytest.raises(CheckFailed, match=hint):
        L.check_calc_vectors(wrong)


@pytest.mark.parametrize("label, wrong, hint", WRONG_PLANES, ids=[w[0] for w in WRONG_PLANES])
def test_wrong_planes_fail(label, wrong, hint):
    with pytest.raises(CheckFailed, match=hint):
        L.check_slice_planes(wrong)


@pytest.mark.parametrize("label, wrong, hint", WRONG_DS, ids=[w[0] for w in WRONG_DS])
def test_wrong_ds_fails(label, wrong, hint):
    with pytest.raises(CheckFailed, match=hint):
        L.check_slice_ds(wrong)


@pytest.mark.parametrize("wrong", [_planes_at_edges, _planes_from_two_corners])
def test_misplaced_planes_break_the_sliced_transmittance(wrong):
    with pytest.raises(CheckFailed, match="sliced_transmittance"):
        L.check_sliced_transmittance(_pair, wrong)


def test_near_perpendicular_inputs_are_printed_exactly():
    """The old message rounded to 4 decimals, hiding the 1e-6 tilt."""
    def wrong_near_90(d_v, w_l):
        d, w = _n(d_v), _n(w_l)
        front = bool(d @ w >= -1e-3)              # a tolerance where none belongs
        return _n(d + w if front else w - d), front
    with pytest.raises(CheckFailed) as e:
        L.check_calc_vectors(wrong_near_90)
    text = str(e.value)
    assert "a hair past 90 degrees" in text
    w_l = np.array([float(v) for v in text.split("w_l = [")[1].split("]")[0].split(",")])
    assert float(np.dot(w_l, [0.0, 0.0, -1.0])) < 0       # the tilt survives the message


FORMULAS = ("normalize(", "w_l - d_v", "d_v + w_l", "dh /", "/ |")


def test_messages_never_print_the_formula():
    for check, wrongs in ((L.check_calc_vectors, WRONG_VECTORS), (L.check_slice_planes, WRONG_PLANES),
                          (L.check_slice_ds, WRONG_DS)):
        for _, wrong, _ in wrongs:
            with pytest.raises(CheckFailed) as e:
                check(wrong)
            assert not any(f in str(e.value) for f in FORMULAS), str(e.value)
