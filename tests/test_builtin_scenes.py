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


def _sun_only(scene, medium):
    """The scene lit by its sun alone (no ambient, no emission): where
    ``pathtrace`` at ``max_depth=1`` is exact single scattering, the quantity
    ``raymarch_single`` computes (``gpu_warp/pathtrace.py``)."""
    scene = dataclasses.replace(scene, light=dataclasses.replace(scene.light,
                                                                 ambient=(0.0, 0.0, 0.0)))
    return scene, dataclasses.replace(medium, emission=None)


def test_ground_truths_agree_on_every_scene(case):
    """The two ground truths on every built-in, sun only: ``pathtrace`` at
    depth 1 equals ``raymarch_single`` (exact single scattering, converged to
    1e-3) within 4 standard errors of the image mean, and with every order of
    scattering it only adds light (at least single scattering, 4 standard errors
    below at most). A black, NaN or constant image fails either."""
    scene, medium = _sun_only(*case)
    scene = scene.with_camera(width=16, height=16).with_render(spp=64, max_depth=1)
    rm = render(scene, "raymarch_single", "warp-cpu", medium=medium).image.astype(np.float64)
    pt = render(scene, "pathtrace", "warp-cpu", medium=medium, seed=3)
    img, se = pt.image.astype(np.float64), pt.std_error.astype(np.float64)
    se_mean = float(np.sqrt(np.sum(se ** 2))) / img.size
    bg = np.asarray(scene.render.background, np.float64)
    assert np.abs(rm - bg).max() > 1e-3 * max(float(rm.max()), 1e-30), "only background"
    assert se_mean > 0 and abs(img.mean() - rm.mean()) <= 4 * se_mean, (img.mean(), rm.mean(),
                                                                        se_mean)
    full = render(scene.with_render(spp=16, max_depth=64), "pathtrace", "warp-cpu",
                  medium=medium, seed=4)
    se_full = float(np.sqrt(np.sum(full.std_error.astype(np.float64) ** 2))) / img.size
    assert full.image.astype(np.float64).mean() >= rm.mean() - 4 * se_full
