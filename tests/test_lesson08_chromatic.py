"""Lesson 8's checker: the reference parametrisations and other correct forms
pass; the plausible wrong answers kept here fail (albedo for absorption, the
transport colour taken as what is removed, an unclamped or swapped blend)."""
from __future__ import annotations

import numpy as np
import pytest

from lessons import lesson08_chromatic as L
from lessons.checking import CheckFailed


def _indirect(sigma, albedo, colour=None):
    keep = albedo if colour is None else colour
    return sigma[:, None] * (1 - keep)


def _indirect_as_difference(sigma, albedo, colour=None):
    """Correct too: extinction minus what survives (scattering, or the colour's share)."""
    keep = albedo if colour is None else colour
    return sigma[:, None] - sigma[:, None] * keep


def _blend(sv, ss, m, g, w):
    k = w * np.clip(m / g, 0, 1)
    return (1 - k) * sv + k * ss


def _blend_lerp(sv, ss, m, g, w):
    """Correct too: a lerp from volume to surface light."""
    k = w * np.minimum(m / g, 1.0)
    return sv + k * (ss - sv)


def test_reference_and_other_correct_forms_pass():
    for fn in (_indirect, _indirect_as_difference):
        L.check_indirect_extinction(fn)
    for fn in (_blend, _blend_lerp):
        L.check_surface_blend(fn)
    L.check_render(_indirect_as_difference, _blend_lerp)


WRONG_INDIRECT = [
    ("albedo as the absorption", lambda s, a, c=None: s[:, None] * (a if c is None else 1 - c),
     "scattering coefficient"),
    ("transport colour as what is removed", lambda s, a, c=None: s[:, None] * (1 - a if c is None
                                                                                else c), "survives"),
    ("transport colour ignored", lambda s, a, c=None: s[:, None] * (1 - a), "replaces the albedo"),
]
WRONG_BLEND = [
    ("weight not clamped", lambda sv, ss, m, g, w: (1 - w * m / g) * sv + w * m / g * ss, "clamp"),
    ("gradient ignored", lambda sv, ss, m, g, w: (1 - w) * sv + w * ss, "volume light only"),
    ("weights swapped", lambda sv, ss, m, g, w: _blend(ss, sv, m, g, w), "swapped"),
]


@pytest.mark.parametrize("label, wrong, hint", WRONG_INDIRECT, ids=[w[0] for w in WRONG_INDIRECT])
def test_wrong_indirect_extinction_fails(label, wrong, hint):
    with pytest.raises(CheckFailed, match=hint):
        L.check_indirect_extinction(wrong)


@pytest.mark.parametrize("label, wrong, hint", WRONG_BLEND, ids=[w[0] for w in WRONG_BLEND])
def test_wrong_blend_fails(label, wrong, hint):
    with pytest.raises(CheckFailed, match=hint):
        L.check_surface_blend(wrong)


def test_wrong_parametrisation_shows_in_the_wax():
    with pytest.raises(CheckFailed, match="wax"):
        L.check_render(WRONG_INDIRECT[0][1], _blend)
