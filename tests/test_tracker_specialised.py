"""The path tracer built without the regular walk where no block needs it.

:func:`gpu_warp.majorant.needs_regular` decides from the medium's densest
voxel whether any majorant block can be tracked regularly; where none can,
the kernel leaves the regular walk out (:func:`gpu_warp.majorant.make_track`,
fewer registers). The decision is checked against its closed form (the
largest channel's majorant depth over one voxel against ``regular_depth``),
and the kernel without the walk against the one with it: where the walk is
never taken the two consume the same random numbers, so their images agree to
float32 rounding (expected value: the full kernel's own image).
"""
from __future__ import annotations

import numpy as np
import pytest

import gpu_warp.pathtrace as pathtrace
from gpu_warp.majorant import REGULAR_DEPTH, needs_regular
from tests.devices import DEVICES
from tests.test_majorant_invariants import BLOCK, _checker, _step
from tests.test_pathtrace_stress import _ortho_z, _stress_scene
from volgi.features import plan_features


@pytest.mark.parametrize("value, extinction, depth, expected", [
    (1.5, (1.0, 1.0, 1.0), REGULAR_DEPTH, False),   # 0.19 per voxel (voxel 0.125)
    (31.0, (1.0, 1.0, 1.0), REGULAR_DEPTH, False),  # 3.9
    (33.0, (1.0, 1.0, 1.0), REGULAR_DEPTH, True),   # 4.1
    (20.0, (1.0, 2.0, 0.5), REGULAR_DEPTH, True),   # green channel: 5.0
    (10.0, (1.0, 2.0, 0.5), REGULAR_DEPTH, False),  # green channel: 2.5 (the scale counted once)
    (1.5, (1.0, 1.0, 1.0), 0.0, True),              # majorant="regular": every non-empty block
    (0.0, (1.0, 1.0, 1.0), 0.0, False),             # an empty medium has no dense block
])
def test_needs_regular_is_the_densest_voxel_against_the_depth(value, extinction, depth, expected):
    _scene, medium = _stress_scene(_step((16, 16, 16), 2, BLOCK, value=value), _ortho_z(),
                                   extinction=extinction)
    assert needs_regular(medium, depth) is expected


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("sigma", [_step((16, 16, 16), 2, BLOCK, value=1.5),
                                   _checker((16, 16, 16), BLOCK, dense=1.2)])
def test_kernel_without_the_walk_equals_the_full_kernel(device, sigma, monkeypatch):
    scene, medium = _stress_scene(sigma, _ortho_z(px=12))
    assert not needs_regular(medium)
    feats = plan_features(scene, "pathtrace", medium)
    kw = dict(spp=16, seed=3, max_depth=8)
    lean = pathtrace.render_pathtrace(scene, medium, device, feats, **kw).image
    monkeypatch.setattr(pathtrace, "needs_regular", lambda *_a: True)
    full = pathtrace.render_pathtrace(scene, medium, device, feats, **kw).image
    assert float(full.mean()) > 0.0
    np.testing.assert_allclose(lean, full, rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("device", DEVICES)
def test_photon_kernel_without_the_walk_equals_the_full_kernel(device, monkeypatch):
    """The same for the photon grid's photon pass (the tracker it shares)."""
    import gpu_warp.photon_grid as photon_grid
    scene, medium = _stress_scene(_step((16, 16, 16), 2, BLOCK, value=1.5), _ortho_z(px=12))
    feats = plan_features(scene, "photon_grid", medium)
    kw = dict(photons=4096, grid=8)
    lean = photon_grid.render_photon_grid(scene, medium, device, feats, **kw).image
    monkeypatch.setattr(photon_grid, "needs_regular", lambda *_a: True)
    full = photon_grid.render_photon_grid(scene, medium, device, feats, **kw).image
    assert float(full.mean()) > 0.0
    np.testing.assert_allclose(lean, full, rtol=1e-5, atol=1e-7)
