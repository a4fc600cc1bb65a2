"""Regression tests for what a probe of extreme renders broke (issue 11).

Each case states its physical expectation: a closed form, a bound, agreement
between backends, or a one-line refusal naming the key. Sizes are tiny so the
cases run in the suite; Warp runs on its CPU device.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from skimage.metrics import normalized_root_mse

from cpu_reference.phase import cosine_terms, phase_eval
from gpu_warp.pathtrace import MAX_MAJORANT_DEPTH
from gpu_warp.phase import eval_phase_directions_warp
from volgi.camera import camera_rays
from volgi.errors import MethodError
from volgi.render import render
from volgi.scene import CameraSpec, LightSpec, MediumSpec, PhaseSpec, RenderSpec, Scene, \
    VolumeSpec


def _scene(density=3.0, albedo=0.9, phase=PhaseSpec("hg", g=0.3), light=None, size=16,
           camera=None, render_kw=None, source="sphere", emission=None):
    return Scene(
        name="extreme", volume=VolumeSpec(source=source, resolution=(16, 16, 16)),
        medium=MediumSpec(density_scale=density, albedo=(albedo,) * 3, phase=phase,
                          emission=emission),
        light=light or LightSpec(direction=(0.0, 0.0, 1.0), irradiance=(1.0, 1.0, 1.0)),
        render=RenderSpec(**{"slices": 64, "light_buffer": 32, **(render_kw or {})}),
        camera=camera or CameraSpec(width=size, height=size))


# --- 1. forward-peaked phase functions in float32 -----------------------------

def _angles(theta):
    """Unit light travel w_l = +z and view rays d at angle ``theta`` from -w_l,
    i.e. 1 - mu = 1 - cos(theta), in float64."""
    d = np.stack([np.sin(theta), np.zeros_like(theta), -np.cos(theta)], axis=1)
    return np.array([0.0, 0.0, 1.0]), d


@pytest.mark.parametrize("g", [0.999, 0.9999, 0.99999, -0.9999])
def test_phase_from_directions_is_exact_in_float32(g):
    """p from two float32 unit vectors against the float64 closed form of HG at
    the true angle: within 1e-4 relative for angles down to 1e-5 rad, where a
    rounded mu = 1 - 5e-11 is exactly 1 in float32."""
    theta = np.geomspace(1e-5, 3e-2, 40)
    if g < 0:
        theta = np.pi - theta                       # the backward peak
    w_l, d = _angles(theta)
    spec = PhaseSpec("hg", g=g)
    one_minus_mu = 2.0 * np.sin(theta / 2) ** 2     # exact, float64
    truth = (1 - g * g) / (4 * np.pi * ((1 - g) ** 2 + 2 * g * one_minus_mu) ** 1.5) \
        if g > 0 else (1 - g * g) / (4 * np.pi * (1 + g * g - 2 * g * np.cos(theta)) ** 1.5)
    cpu = phase_eval(spec, *cosine_terms(w_l.astype(np.float32), d.astype(np.float32)))
    assert np.max(np.abs(cpu / truth - 1)) < 1e-4
    warp = eval_phase_directions_warp(spec, w_l, d)
    assert np.max(np.abs(warp / truth - 1)) < 1e-4


def test_raymarch_forward_peak_within_the_single_scattering_bound():
    """Lit from behind, fov 1 degree, g = 0.9999: no pixel of raymarch_single
    exceeds albedo E p(mu) (the most one scattering can send), where the probe
    found 20x."""
    cam = CameraSpec(position=(0.0, 0.0, 3.0), target=(0.0, 0.0, 0.0), fov=1.0,
                     width=16, height=16)
    sc = _scene(phase=PhaseSpec("hg", g=0.9999), camera=cam)
    _, d = camera_rays(cam)
    bound = 0.9 * phase_eval(sc.medium.phase, *cosine_terms(
        np.asarray(sc.light.direction), d.reshape(-1, 3))).reshape(16, 16)
    img = render(sc, "raymarch_single", "warp-cpu").image[..., 0]
    assert np.all(img <= bound * (1 + 1e-3))
    assert img.max() > 0.01 * bound.max()        # not trivially dark


@pytest.mark.parametrize("g, toward", [(0.9999, 1.0), (0.99999, 1.0), (-0.9999, -1.0), (0.999, 1.0)])
@pytest.mark.parametrize("method", ["single", "shadowed"])
def test_slicers_agree_on_forward_peaked_lobes(g, toward, method):
    """numpy and warp-cpu on HG |g| -> 1, fov 1 degree, lit from behind (or
    from the front for g < 0): the probe found 0.36 relative L2 between them;
    with 1 - mu formed from the float64 directions on both sides they agree to
    float32 rounding (1e-5), and stay within the bound albedo E p(mu)."""
    cam = CameraSpec(position=(0.0, 0.0, 3.0), target=(0.0, 0.0, 0.0), fov=1.0,
                     width=16, height=16)
    light = LightSpec(direction=(0.0, 0.0, toward), irradiance=(1.0, 1.0, 1.0))
    sc = _scene(phase=PhaseSpec("hg", g=g), camera=cam, light=light)
    a = render(sc, method, "numpy").image
    b = render(sc, method, "warp-cpu").image
    assert normalized_root_mse(a, b) < 1e-5
    _, d = camera_rays(cam)
    bound = 0.9 * phase_eval(sc.medium.phase, *cosine_terms(
        np.asarray(light.direction), d.reshape(-1, 3))).reshape(16, 16, 1)
    assert np.all(b <= bound * (1 + 1e-4))


# --- 2. the path tracer on dense media ----------------------------------------

def test_pathtrace_tracks_density_1e8_regularly():
    """density 1e8 never finished, then was refused; regular tracking (one
    lookup a cell, gpu_warp/regular_tracking.py) renders it in few lookups a
    path, and right: lit from behind, the opaque sphere lets nothing through
    (exactly 0, as at 1e6); lit from the front, its image is the one at 1e6
    within 4 combined standard errors (at either density the skin where the
    optical depth reaches 1 is under 1e-5 world units: the surface, and so what
    it reflects, no longer depends on the density; measured 0.0237 +- 0.0008
    and 0.0246 +- 0.0009)."""
    behind = LightSpec(direction=(0.0, 0.0, 1.0), irradiance=(1.0, 1.0, 1.0))
    front = LightSpec(direction=(0.0, 0.0, -1.0), irradiance=(1.0, 1.0, 1.0))
    res = render(_scene(density=1e8, size=4, light=behind), "pathtrace", "warp-cpu", spp=16,
                 count_lookups=True)
    assert np.all(res.image == 0.0)
    assert res.info["volume_lookups"] / (4 * 4 * 16) < 100
    lit = [render(_scene(density=d, size=4, light=front), "pathtrace", "warp-cpu", spp=64)
           for d in (1e8, 1e6)]
    means = [float(r.image.astype(np.float64).mean()) for r in lit]
    se = [float(np.sqrt(np.sum(r.std_error.astype(np.float64) ** 2))) / r.image.size
          for r in lit]
    assert np.all(np.isfinite(lit[0].image)) and lit[0].image.max() <= 1.0
    assert means[0] > 10 * se[0]                  # the lit face is seen
    assert abs(means[0] - means[1]) <= 4 * math.hypot(*se), (means, se)


def test_pathtrace_refuses_a_voxel_beyond_float32():
    """Beyond an optical depth of 1e30 a voxel, the cell's cubic leaves float32:
    refused up front, naming the key."""
    sc = _scene(density=1e32, size=4)
    with pytest.raises(MethodError, match="density_scale.*pathtrace"):
        render(sc, "pathtrace", "warp-cpu", spp=2)


def test_pathtrace_dense_but_allowed_finishes():
    """Just under the limit the free flight still advances and the render ends."""
    sc = _scene(density=0.5 * MAX_MAJORANT_DEPTH / np.sqrt(12.0), albedo=0.5, size=4)
    res = render(sc, "pathtrace", "warp-cpu", spp=2)
    assert np.all(np.isfinite(res.image))


def _furnace(density, max_depth):
    return _scene(density=density, albedo=1.0, phase=PhaseSpec("isotropic"), size=6,
                  source="slab",
                  light=LightSpec(direction=(0.0, 0.0, 1.0), irradiance=(0.0, 0.0, 0.0),
                                  ambient=(1.0, 1.0, 1.0)),
                  render_kw=dict(background=(1.0, 1.0, 1.0), max_depth=max_depth))


def test_dense_furnace_is_unbiased_and_truncation_is_reported():
    """White furnace (albedo 1, ambient = background = 1): every pixel is 1.

    With max_depth far below the tau^2 scatterings a path needs to leave, the
    truncation is reported (it was hidden behind a small standard error);
    with enough depth the mean is 1 within 4 standard errors (no Russian
    roulette cap killing conserving paths)."""
    cut = render(_furnace(8.0, 4), "pathtrace", "warp-cpu", spp=16)
    assert cut.info["truncated_fraction"] > 0.05
    full = render(_furnace(8.0, 1_000_000), "pathtrace", "warp-cpu", spp=64)
    assert full.info["truncated_fraction"] == 0.0
    mean = float(full.image.mean())
    se = float(np.sqrt(np.mean(full.std_error ** 2)) / np.sqrt(full.image.size))
    assert abs(mean - 1.0) <= 4 * se + 1e-6, (mean, se)


# --- 3. light that is not the sun ---------------------------------------------

AMBIENT_ONLY = LightSpec(direction=(0.0, 0.0, 1.0), irradiance=(0.0, 0.0, 0.0),
                         ambient=(1.0, 1.0, 1.0))


@pytest.mark.parametrize("method", ["emission_absorption", "single", "shadowed", "multiple",
                                    "shadow_volume", "raymarch_single"])
def test_ambient_light_is_kept_when_the_sun_is_off(method):
    """Furnace with the sun exactly off (irradiance 0): the slicers' ambient
    model (unshadowed albedo * ambient) over a white background gives 1
    everywhere, as it does at irradiance 1e-30 (it gave 0.0085)."""
    sc = _scene(albedo=1.0, light=AMBIENT_ONLY, size=8,
                render_kw=dict(background=(1.0, 1.0, 1.0)))
    backends = ["warp-cpu"] if method == "raymarch_single" else ["numpy", "warp-cpu"]
    for backend in backends:
        img = render(sc, method, backend).image
        np.testing.assert_allclose(img, 1.0, atol=1e-5, err_msg=backend)


def test_emission_scatters_without_the_sun():
    """An emitting, scattering medium: the path-traced image at irradiance 0
    equals the one at 1e-30 within the noise (it jumped 1.0 -> 5,130)."""
    def scene(e):
        return _scene(density=2.0, albedo=0.9, phase=PhaseSpec("isotropic"), size=6,
                      emission=(1.0, 1.0, 1.0),
                      light=LightSpec(direction=(0.0, 0.0, 1.0), irradiance=(e, e, e)),
                      render_kw=dict(max_depth=64))
    a = render(scene(0.0), "pathtrace", "warp-cpu", spp=256, seed=1)
    b = render(scene(1e-30), "pathtrace", "warp-cpu", spp=256, seed=2)
    # the two kernels differ (one has next-event estimation compiled in), so
    # compare image means within their standard errors
    se = np.sqrt((a.std_error ** 2).sum() + (b.std_error ** 2).sum()) / a.image.size
    assert abs(float(a.image.mean()) - float(b.image.mean())) <= 4 * se
    assert a.image.max() > 1.0        # scattered emission adds to the local glow


def test_raymarch_ambient_matches_the_slab_closed_form():
    """Ambient only, through the homogeneous slab filling the box (2 units
    deep), viewed orthographically head on:
    L = albedo * ambient * (1 - e^-tau) + bg e^-tau with tau = 2 sigma_t."""
    sigma_t, albedo, bg = 1.5, 0.6, 0.25
    tau = 2.0 * sigma_t
    cam = CameraSpec(type="orthographic", position=(0.0, 0.0, 3.0), target=(0.0, 0.0, 0.0),
                     extent=1.0, width=4, height=4)
    sc = _scene(density=sigma_t, albedo=albedo, source="slab", camera=cam,
                phase=PhaseSpec("isotropic"), light=AMBIENT_ONLY,
                render_kw=dict(background=(bg, bg, bg)))
    img = render(sc, "raymarch_single", "warp-cpu").image
    expect = albedo * (1 - np.exp(-tau)) + bg * np.exp(-tau)
    np.testing.assert_allclose(img, expect, rtol=1e-4)


def test_light_buffer_too_small_for_a_shadow_is_refused():
    """light_buffer = 1 gave shadowed without shadows and a black shadow_volume:
    refused at load, naming the key; the smallest accepted buffer shadows."""
    from volgi.errors import SceneError
    from volgi.scene_io import check_limits
    with pytest.raises(SceneError, match="render.light_buffer"):
        check_limits(_scene(render_kw=dict(light_buffer=1)))
    sc = _scene(size=8, render_kw=dict(light_buffer=4))
    check_limits(sc)
    lit = render(sc, "single", "numpy").image
    for method in ("shadowed", "shadow_volume"):
        img = render(sc, method, "numpy").image
        assert img.max() > 0 and img.sum() < 0.95 * lit.sum(), method


def _inside(slices):
    cam = CameraSpec(position=(0.1, 0.05, 0.2), target=(0.0, 0.0, -1.0), fov=179.9,
                     width=24, height=24)
    return _scene(camera=cam, light=LightSpec(direction=(0.3, -1.0, -0.2),
                                              irradiance=(1.0, 1.0, 1.0)),
                  render_kw=dict(slices=slices))


def test_camera_inside_with_a_wide_view_converges():
    """Camera inside the volume, fov 179.9: rays at the rim meet the slices in
    the opposite order to the central ray, and compositing them with the
    central ray's operator kept shadowed 1.0-1.5 away from raymarch_single at
    any slice count. Per-ray operators make it converge (measured 0.18, 0.05
    at 64, 512 slices), on both backends alike."""
    ref = render(_inside(64), "raymarch_single", "warp-cpu").image
    errs = [normalized_root_mse(ref, render(_inside(n), "shadowed", "numpy").image)
            for n in (64, 512)]
    assert errs[1] < 0.5 * errs[0] and errs[1] < 0.1, errs
    w = render(_inside(64), "shadowed", "warp-cpu").image
    assert normalized_root_mse(render(_inside(64), "shadowed", "numpy").image, w) < 1e-4
