"""Every method on every built-in scene, at small size: finite, not empty, and
physically ordered (shadows only remove light; multiple scattering only adds it)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from volgi.transfer_functions import prepare_medium
from volgi.render import render
from volgi.scene_io import load_scene
from volgi.scenes import builtin_scenes

SLICERS = ("emission_absorption", "single", "shadowed", "multiple", "shadow_volume")


def small(scene):
    vol = scene.volume
    if vol.path is None and vol.source != "frog":          # procedural: fewer voxels
        vol = dataclasses.replace(vol, resolution=(24, 24, 24))
    scene = dataclasses.replace(scene, volume=vol)
    return scene.with_camera(width=32, height=32).with_render(slices=32, light_buffer=32, taps=4)


@pytest.fixture(scope="module", params=sorted(builtin_scenes()))
def case(request):
    scene = small(load_scene(builtin_scenes()[request.param]))
    return scene, prepare_medium(scene)


def test_every_slicer_mode_is_finite_nonempty_and_ordered(case):
    scene, medium = case
    images = {m: render(scene, m, "numpy", medium=medium).image for m in SLICERS}
    bg = np.asarray(scene.render.background, np.float32)
    for m, img in images.items():
        assert img.shape == (32, 32, 3) and np.all(np.isfinite(img)), m
        assert np.abs(img - bg).max() > 1e-6, f"{m}: image is only background"
    tol = 1e-6 * float(images["single"].max())
    assert np.all(images["single"] >= images["shadowed"] - tol)
    assert np.all(images["multiple"] >= images["shadowed"] - tol)


@pytest.mark.parametrize("method", ["raymarch_single", "pathtrace"])
def test_ground_truths_run_on_every_scene(case, method):
    scene, medium = case
    scene = scene.with_camera(width=16, height=16).with_render(spp=4, max_depth=4)
    res = render(scene, method, "warp-cpu", medium=medium)
    assert np.all(np.isfinite(res.image)) and res.image.max() > 0
