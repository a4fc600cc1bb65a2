"""Lesson 7's checker: the reference and other correct forms pass (another
even-in-area pattern among them); the plausible wrong answers kept here fail:
a pattern crowding the centre, one on the rim, K = 1 off the centre, a blur
that sums, ignores its rotation or its radius."""
from __future__ import annotations

import math

import numpy as np
import pytest

from cpu_reference.light_buffer import blur_light_buffer as reference_blur
from lessons import lesson07_blur as L
from lessons.checking import CheckFailed
from volgi.frame import tap_pattern

import array_api_compat.numpy as xp


def _reference_blur(I, tu, tv, r, pattern, rotation=0.0):
    return reference_blur(xp, I, tu, tv, r, pattern, rotation, np.asarray)


def _sunflower_137(K):
    """Correct too: a sunflower at 137.5 degrees (not the golden angle's
    exact value), the same even-in-area radii."""
    if K == 1:
        return np.zeros((1, 2))
    k = np.arange(K)
    r, phi = np.sqrt((k + 0.5) / K), np.radians(137.5) * k
    return np.stack([r * np.cos(phi), r * np.sin(phi)], 1)


def _blur_vectorised(I, tu, tv, r, pattern, rotation=0.0):
    """Correct too: all taps in one lookup, then a mean over the tap axis."""
    c, s = np.cos(rotation), np.sin(rotation)
    ox, oy = pattern[:, 0][:, None], pattern[:, 1][:, None]          # (K, 1)
    du, dv = r * (ox * c - oy * s), r * (ox * s + oy * c)             # (K, P)
    taps = L.bilinear_lookup(I, tu[None, :] + du, tv[None, :] + dv)   # (K, P, C)
    return taps.mean(axis=0)


def test_reference_and_other_correct_forms_pass():
    for pattern in (tap_pattern, _sunflower_137):
        L.check_tap_pattern(pattern)
    L.check_blur_radius(lambda ds, cone, du: ds * math.tan(math.radians(cone)) / du)
    L.check_blur_radius(lambda ds, cone, du: ds / du * math.sin(math.radians(cone))
                        / math.cos(math.radians(cone)))
    for blur in (_reference_blur, _blur_vectorised):
        L.check_blur(blur)
    L.check_render(tap_pattern, _blur_vectorised)
    L.check_render(_sunflower_137, _reference_blur)


def _radius_float32(ds, cone, du):
    """Correct in float32, the precision the lesson asks for (the issue's case:
    5.84e-08 from the float64 value, refused by the old 1.8e-15)."""
    f = np.float32
    return float(f(ds) * np.tan(np.radians(f(cone))) / f(du))


def _antipodal_float32(K):
    """Correct: two antipodal taps at r^2 = 1/2 for K = 2 (exactly on the bound,
    0.5000000171 after float32 rounding), a float32 Vogel spiral otherwise."""
    if K == 1:
        return np.zeros((1, 2), np.float32)
    if K == 2:
        r = np.float32(math.sqrt(0.5))
        return np.array([[r, 0], [-r, 0]], np.float32)
    return tap_pattern(K).astype(np.float32)


def test_float32_answers_accurate_to_float32_pass():
    assert abs(_radius_float32(0.05, 30.0, 0.01) / (5 * math.tan(math.radians(30))) - 1) > 1e-9
    L.check_blur_radius(_radius_float32)
    r2 = np.sort(np.hypot(*_antipodal_float32(2).astype(np.float64).T)) ** 2
    assert max(np.abs([0.5, 1.0] - r2).max(), np.abs([0.0, 0.5] - r2).max()) > 0.5 + 1e-12
    L.check_tap_pattern(_antipodal_float32)


def _linear_radius(K):
    if K == 1:
        return np.zeros((1, 2))
    k = np.arange(K)
    r, phi = (k + 1) / K, 2.39996 * k
    return np.stack([r * np.cos(phi), r * np.sin(phi)], 1)


def _rim(K):
    phi = 2 * np.pi * np.arange(K) / K
    return np.stack([np.cos(phi), np.sin(phi)], 1) if K > 1 else np.zeros((1, 2))


def _vogel_without_k1(K):
    k = np.arange(K)
    r, phi = np.sqrt((k + 0.5) / K), 2.39996 * k
    return np.stack([r * np.cos(phi), r * np.sin(phi)], 1)


def _random(K):
    rng = np.random.default_rng(K)
    r, phi = np.sqrt(rng.random(K)), 2 * np.pi * rng.random(K)
    return np.stack([r * np.cos(phi), r * np.sin(phi)], 1) if K > 1 else np.zeros((1, 2))


WRONG_PATTERNS = [
    ("radii spaced evenly", _linear_radius, "crowd the centre"),
    ("all on the rim", _rim, "one circle"),
    ("K = 1 off the centre", _vogel_without_k1, "centre alone"),
    ("random taps", _random, "tap_pattern"),
]
WRONG_RADII = [
    ("degrees into tan", lambda ds, cone, du: ds * math.tan(cone) / du, "radians"),
    ("half of the half angle", lambda ds, cone, du: ds * math.tan(math.radians(cone / 2)) / du,
     "half angle"),
    ("multiplied by the texel", lambda ds, cone, du: ds * math.tan(math.radians(cone)) * du,
     "divided by the texel"),
    ("in world units", lambda ds, cone, du: ds * math.tan(math.radians(cone)), "world units"),
    ("sin for tan", lambda ds, cone, du: ds * math.sin(math.radians(cone)) / du, "not sin"),
]


def _summed(I, tu, tv, r, pattern, rotation=0.0):
    return _reference_blur(I, tu, tv, r, pattern, rotation) * len(pattern)


WRONG_BLURS = [
    ("sums the taps", _summed, "averages"),
    ("ignores the rotation", lambda I, tu, tv, r, p, rot=0.0: _reference_blur(I, tu, tv, r, p, 0.0),
     "rotated"),
    ("ignores the radius", lambda I, tu, tv, r, p, rot=0.0: _reference_blur(I, tu, tv, 1.0, p, rot),
     "radius"),
    ("u and v swapped", lambda I, tu, tv, r, p, rot=0.0: _reference_blur(I, tv, tu, r, p, rot),
     "columns"),
    ("rotated clockwise", lambda I, tu, tv, r, p, rot=0.0: _reference_blur(I, tu, tv, r, p, -rot),
     "clockwise"),
]


@pytest.mark.parametrize("label, wrong, hint", WRONG_PATTERNS, ids=[w[0] for w in WRONG_PATTERNS])
def test_wrong_pattern_fails(label, wrong, hint):
    with pytest.raises(CheckFailed, match=hint):
        L.check_tap_pattern(wrong)


@pytest.mark.parametrize("label, wrong, hint", WRONG_RADII, ids=[w[0] for w in WRONG_RADII])
def test_wrong_radius_fails(label, wrong, hint):
    with pytest.raises(CheckFailed, match=hint):
        L.check_blur_radius(wrong)


@pytest.mark.parametrize("label, wrong, hint", WRONG_BLURS, ids=[w[0] for w in WRONG_BLURS])
def test_wrong_blur_fails(label, wrong, hint):
    with pytest.raises(CheckFailed, match=hint):
        L.check_blur(wrong)


@pytest.mark.parametrize("label", ["sums the taps", "ignores the radius", "u and v swapped"])
def test_a_wrong_blur_fails_the_render(label):
    """Three wrong blurs in the renderer, on the lopsided scene (whose light is
    not symmetric in u and v)."""
    wrong = {w[0]: w[1] for w in WRONG_BLURS}[label]
    with pytest.raises(CheckFailed, match="render"):
        L.check_render(tap_pattern, wrong)

