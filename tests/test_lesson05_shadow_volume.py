"""Lesson 5's checker: the reference sweep and other correct forms pass; the
plausible wrong answers kept here fail (the off-by-one plane, passes that do
not chain, a plane too many)."""
from __future__ import annotations

import numpy as np
import pytest

from lessons import lesson05_shadow_volume as L
from lessons.checking import CheckFailed


def _sweep_all_passes(n, light_pass, light):
    """Correct too: every slice's light pass, the last one's result unused."""
    planes, D = [], light
    for i in range(n):
        planes.append(D)
        D = light_pass(i, D)
    return np.stack(planes)


def _sweep_preallocated(n, light_pass, light):
    """Correct too: written into a volume allocated up front."""
    vol = np.empty((n,) + light.shape, light.dtype)
    vol[0] = light
    for i in range(1, n):
        vol[i] = light_pass(i - 1, vol[i - 1])
    return vol


def test_reference_like_and_other_correct_forms_pass():
    for sweep in (_sweep_all_passes, _sweep_preallocated):
        L.check_sweep(sweep)
        L.check_render(sweep)
    L.check_slab(_sweep_preallocated)


def _after_own_slice(n, light_pass, light):
    planes, D = [], light
    for i in range(n):
        D = light_pass(i, D)
        planes.append(D)
    return np.stack(planes)


def _not_chained(n, light_pass, light):
    return np.stack([light] + [light_pass(i, light) for i in range(n - 1)])


def _one_plane_too_many(n, light_pass, light):
    planes, D = [light], light
    for i in range(n):
        D = light_pass(i, D)
        planes.append(D)
    return np.stack(planes)


def _out_of_order(n, light_pass, light):
    planes, D = [], light
    for i in reversed(range(n)):
        planes.append(D)
        D = light_pass(i, D)
    return np.stack(planes)


WRONG = [
    ("plane k after its own slice", _after_own_slice, "before its light pass"),
    ("passes not chained", _not_chained, "previous one returned"),
    ("one plane too many", _one_plane_too_many, "one plane per slice"),
    ("slices in reverse order", _out_of_order, "light order"),
]


@pytest.mark.parametrize("label, wrong, hint", WRONG, ids=[w[0] for w in WRONG])
def test_wrong_sweep_fails(label, wrong, hint):
    with pytest.raises(CheckFailed, match=hint):
        L.check_sweep(wrong)


def test_off_by_one_sweep_renders_too_dark_and_breaks_the_slab():
    with pytest.raises(CheckFailed, match="render"):
        L.check_render(_after_own_slice)
    errs = L.slab_errors("shadow_volume", _after_own_slice)
    reference = L.slab_errors("shadow_volume")
    assert all(e < r for e, r in zip(errs, reference))


@pytest.mark.parametrize("label", ["passes not chained", "slices in reverse order"])
def test_other_wrong_sweeps_fail_the_render_too(label):
    """On the lopsided scene, whose light differs from one end of the sweep to the other."""
    with pytest.raises(CheckFailed, match="render"):
        L.check_render({w[0]: w[1] for w in WRONG}[label])
