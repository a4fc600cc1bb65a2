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


def test_a_summing_blur_brightens_the_render():
    with pytest.raises(CheckFailed, match="render"):
        L.check_render(tap_pattern, _summed)
