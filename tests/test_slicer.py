"""Conformance of the CPU reference slicer (``cpu_reference/``).

Expected values come from closed forms (``docs/ALGORITHM.md`` section 6), from
an independent library (SciPy's ``map_coordinates`` for trilinear sampling) or
from physical orderings (shadows only remove light).
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from skimage.metrics import normalized_root_mse

from cpu_reference.phase import phase_eval
from cpu_reference.sampling import trilinear
from volgi.closed_forms import slab_reflected, slab_scene, slab_transmitted
from volgi.features import full_features, plan_features
from volgi.medium import GridMedium
from volgi.render import render
from volgi.scene import CameraSpec, LightSpec, MediumSpec, PhaseSpec, RenderSpec, Scene, VolumeSpec

SLICERS = ("emission_absorption", "single", "shadowed", "multiple", "shadow_volume")


def test_trilinear_matches_scipy_map_coordinates():
    """Cell-centred trilinear with clamping == scipy.ndimage order-1, mode nearest."""
    ndimage = pytest.importorskip("scipy.ndimage")
    import array_api_compat.numpy as xp
    rng = np.random.default_rng(1)
    g = rng.random((5, 6, 7)).astype(np.float64)
    gx, gy, gz = (rng.uniform(-0.5, n - 0.5, 500) for n in (7, 6, 5))
    ours = trilinear(xp, g.reshape(-1), g.shape, gx, gy, gz)
    ref = ndimage.map_coordinates(g, [gz, gy, gx], order=1, mode="nearest")
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-12)


def test_trilinear_zero_outside_box():
    import array_api_compat.numpy as xp
    g = np.ones((2, 2, 2))
    v = trilinear(xp, g.reshape(-1), g.shape, np.array([-0.6, 0.0, 1.6]), np.zeros(3), np.zeros(3))
    np.testing.assert_array_equal(v, [0.0, 1.0, 0.0])


def _normal_slab(tau, n_slices, transmitted_view=True):
    """A slab that *is* the box, light and view along its normal (-y): every
    slice lies inside it, so the slab's optical depth is summed exactly."""
    scene, med, _, _, _ = slab_scene(tau, thickness=0.5, width=2.0, theta0_deg=0.0,
                                     theta_deg=0.0, albedo=0.0, slices=n_slices,
                                     light_buffer=8, pixels=4, n_xz=2, n_y=2,
                                     up=(0.0, 0.0, -1.0), background=(1.0, 1.0, 1.0))
    return scene, med


@pytest.mark.parametrize("n_slices", [1, 2, 7, 64, 1000])
@pytest.mark.parametrize("tau", [0.0, 0.3, 2.0, 200.0])
def test_slab_transmittance_any_slice_count(n_slices, tau):
    """Closed form: eye and light transmittance through a slab = exp(-tau).

    Tolerance: float32 accumulates one rounding per slice in the products
    ``(1 - A)`` and ``D (1 - alpha)``, so ``n_slices`` ulps (2**-23 each) plus 2 ulps.
    """
    scene, med = _normal_slab(tau, n_slices)
    rtol = (n_slices + 2) * 2.0 ** -23
    res = render(scene, "shadowed", "numpy", medium=med, trace={"light_buffer"},
                 features=full_features())
    np.testing.assert_allclose(res.image, math.exp(-tau), rtol=rtol, atol=1e-30)
    D = res.trace["light_buffer"][-1]
    inside = D[2:-2, 2:-2]
    np.testing.assert_allclose(inside, math.exp(-tau), rtol=rtol, atol=1e-30)


def _slab_value(method, transmitted, n, theta=20.0, g=0.5, backend="numpy"):
    scene, med, mu0, mu, ct = slab_scene(transmitted=transmitted, slices=n, theta_deg=theta, g=g,
                                         pixels=16)
    p = float(phase_eval(scene.medium.phase, np.array([ct]))[0])
    ref = (slab_transmitted if transmitted else slab_reflected)(0.8, 1.0, p, mu0, mu, 1.0)
    img = render(scene, method, backend, medium=med).image
    return float(img.mean()), ref


@pytest.mark.parametrize("transmitted", [False, True])
@pytest.mark.parametrize("method", ["shadowed", "shadow_volume"])
def test_single_scattering_slab_converges_first_order(transmitted, method):
    """shadowed and shadow_volume converge to the closed-form single scattering
    of a slab; the measured convergence order is about 1 (the light that
    reaches slice i omits that slice's own attenuation: an O(ds) bias)."""
    ns = [32, 64, 128, 256]
    errs = []
    for n in ns:
        v, ref = _slab_value(method, transmitted, n)
        errs.append(abs(v - ref) / ref)
    order = -np.polyfit(np.log(ns), np.log(errs), 1)[0]
    assert errs[-1] < 0.03, errs
    assert 0.7 < order < 1.4, (order, errs)


def _small_scene(method="shadowed", phase=PhaseSpec("hg", g=0.6), direction=(0.6, -0.7, -0.2),
                 position=(0.3, 0.2, 3.5), n=20, px=24, slices=24, albedo=(0.9, 0.8, 0.7),
                 extinction=(1.0, 1.0, 1.0), scale=6.0, size=None, **render_kw):
    rng = np.random.default_rng(3)
    nz, ny, nx = (n, n, n) if size is None else size
    z, y, x = np.meshgrid(*(np.linspace(-1, 1, k) for k in (nz, ny, nx)), indexing="ij")
    blob = np.clip(1.0 - (x * x + y * y + z * z), 0.0, 1.0)
    sig = (scale * blob * (0.6 + 0.4 * rng.random(blob.shape))).astype(np.float32)
    d = np.asarray(direction, float)
    d /= np.linalg.norm(d)
    med = GridMedium(sig, (-1.0, -1.0, -1.0), (1.0, 1.0, 1.0), albedo_const=albedo, extinction=extinction)
    scene = Scene("blob", VolumeSpec("blob"),
                  MediumSpec(density_scale=scale, albedo=albedo, phase=phase, extinction=extinction),
                  LightSpec(direction=tuple(d), irradiance=(1.0, 1.0, 1.0)),
                  CameraSpec(position=position, width=px, height=px, fov=45.0),
                  RenderSpec(method=method, slices=slices, light_buffer=px, **render_kw))
    return scene, med


def test_single_is_at_least_shadowed_everywhere():
    """Shadows only remove light: single >= shadowed per pixel and channel, and
    multiple (adds indirect light) >= shadowed."""
    scene, med = _small_scene()
    single = render(scene, "single", medium=med).image
    shadowed = render(scene, "shadowed", medium=med).image
    multiple = render(scene, "multiple", medium=med).image
    assert shadowed.max() > 0
    assert np.all(single >= shadowed - 1e-7)
    assert np.all(multiple >= shadowed - 1e-7)
    assert single.mean() > 1.2 * shadowed.mean()


@pytest.mark.parametrize("method", SLICERS)
def test_torch_backend_matches_numpy(method):
    """The same reference code on Torch tensors gives the NumPy image."""
    pytest.importorskip("torch")
    scene, med = _small_scene(extinction=(1.0, 0.7, 0.4))
    a = render(scene, method, "numpy", medium=med).image
    b = render(scene, method, "torch", medium=med).image
    np.testing.assert_allclose(b, a, rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize("method", SLICERS)
def test_planned_pipeline_equals_full_pipeline(method):
    """Modelling only what the scene needs changes nothing in the image:
    an isotropic, achromatic scene without surfaces rendered with the full
    feature set (phase evaluated, three light channels...) gives the same
    pixels as the planned minimal pipeline."""
    scene, med = _small_scene(phase=PhaseSpec("isotropic"))
    planned = plan_features(scene, method, med)
    assert not planned.anisotropic and not planned.chromatic
    a = render(scene, method, medium=med).image
    full = full_features()
    b = render(scene, method, medium=med, features=full).image
    np.testing.assert_allclose(b, a, rtol=1e-5, atol=1e-7)


def test_planner_turns_off_what_a_scene_lacks():
    scene, med = _small_scene(phase=PhaseSpec("isotropic"))
    ea = plan_features(scene, "emission_absorption", med)
    assert not (ea.light_pass or ea.scattering or ea.indirect or ea.anisotropic)
    sh = plan_features(scene, "shadowed", med)
    assert sh.light_pass and not sh.indirect and not sh.chromatic and not sh.anisotropic
    mu = plan_features(scene, "multiple", med)
    assert mu.indirect
    scene2, med2 = _small_scene(extinction=(1.0, 0.5, 0.2))
    assert plan_features(scene2, "shadowed", med2).chromatic


def test_float32_close_to_float64():
    """The float32 reference stays within 1e-4 (relative L2) of float64."""
    scene, med = _small_scene()
    for m in ("shadowed", "multiple"):
        a = render(scene, m, medium=med).image
        b = render(scene, m, medium=med, precision="float64").image
        assert normalized_root_mse(b, a) < 1e-4  # relative L2: ||a - b|| / ||b||


@pytest.mark.parametrize("blur", ["propagate", "lookup"])
@pytest.mark.parametrize("jitter", ["fixed", "rotated", "blue_noise"])
@pytest.mark.parametrize("indirect", ["absorption", "transport"])
def test_multiple_variants_finite_and_bounded(blur, jitter, indirect):
    """Every multiple-scattering variant: finite, >= shadowed, and the indirect
    buffer stays in [0, 1] (it only loses light)."""
    scene, med = _small_scene(blur=blur, jitter=jitter, taps=4)
    from dataclasses import replace
    scene = replace(scene, medium=replace(scene.medium, indirect=indirect,
                                          transport_colour=(0.9, 0.5, 0.3)))
    res = render(scene, "multiple", medium=med, trace={"indirect_buffer"})
    I = np.stack(res.trace["indirect_buffer"])
    assert np.all(I >= 0) and np.all(I <= 1.0 + 1e-6)
    shadowed = render(scene, "shadowed", medium=med).image
    assert np.all(res.image >= shadowed - 1e-7)


EXTREMES = {
    "sigma_zero": dict(scale=0.0),
    "sigma_huge": dict(scale=1e30),
    "one_slice": dict(slices=1),
    "many_slices": dict(slices=2000, px=8, n=8),
    "light_parallel_to_view": dict(direction=(0.0, 0.0, -1.0), position=(0.0, 0.0, 3.5)),
    "light_antiparallel": dict(direction=(0.0, 0.0, 1.0), position=(0.0, 0.0, 3.5)),
    "light_at_90_degrees": dict(direction=(1.0, 0.0, 0.0), position=(0.0, 0.0, 3.5)),
    "camera_inside": dict(position=(0.1, 0.05, 0.2)),
    "non_cubic_voxels": dict(size=(5, 9, 17)),
    "hg_near_one": dict(phase=PhaseSpec("hg", g=0.9999)),
    "hg_near_minus_one": dict(phase=PhaseSpec("hg", g=-0.9999)),
    "chromatic": dict(extinction=(1.0, 0.3, 0.05)),
}


#: background of the extremes: not black, so each image carries its transmittance
EXTREME_BG = (0.1, 0.2, 0.3)
#: shadow_volume against shadowed on the cases where both sample the blob alike:
#: measured at most 0.0041 relative L2 (2026-12-24); the degenerate cases (one
#: slice, the camera inside, opaque at 1e30 where the two sample its edge at
#: different points) differ by up to 0.29 and are held to the bounds only
SHADOW_VOLUME_GAP = 0.02
SHADOW_VOLUME_DEGENERATE = {"one_slice", "camera_inside", "sigma_huge"}


@pytest.mark.parametrize("case", sorted(EXTREMES))
def test_extremes_give_bounded_images(case):
    """``docs/ALGORITHM.md`` section 7 on every slicer: no NaN or inf, and each
    image where the shading formula of ``cpu_reference/shading.py`` puts it.

    With constant albedo ``w`` and no emission, ``emission_absorption`` shades
    ``s = w E / (4 pi)``, so its image is ``a (1 - T) + bg T`` with ``a = w E /
    (4 pi)``: that gives each pixel's transmittance ``T``. Then (closed forms of
    the compositing sum ``sum T_k alpha_k = 1 - T``, the phase at the pixel's
    ``mu = dot(w_l, -d)``, :func:`cpu_reference.phase.phase_eval`):

    - ``single`` (every sample sees ``E``) is ``bg T + w E p(mu) (1 - T)``, to 1e-5;
    - ``shadowed`` lies between ``bg T`` (no light arrives) and ``single``;
    - ``multiple`` at least ``shadowed`` and at most ``bg T + w E (p + 1/(4 pi))
      (1 - T)`` (light and indirect buffers in [0, 1]);
    - ``shadow_volume`` in ``[0, bg + w E p]`` and within :data:`SHADOW_VOLUME_GAP`
      of ``shadowed`` where the two sample alike.
    A black, NaN or constant image fails these wherever the medium is seen.
    """
    from dataclasses import replace

    from cpu_reference.phase import phase_eval
    from volgi.camera import camera_rays
    scene, med = _small_scene(**EXTREMES[case])
    scene = replace(scene, render=replace(scene.render, background=EXTREME_BG))
    imgs = {}
    for m in SLICERS:
        img = render(scene, m, medium=med).image
        assert img.dtype == np.float32 and img.shape == (scene.camera.height, scene.camera.width, 3)
        assert np.all(np.isfinite(img)) and np.all(img >= 0), m
        imgs[m] = img.astype(np.float64)
    bg, w = np.asarray(EXTREME_BG), np.asarray(med.albedo_const)
    E = np.asarray(scene.light.irradiance)
    a = w * E / (4 * np.pi)
    T = (a - imgs["emission_absorption"]) / (a - bg)                   # (H, W, 3)
    assert np.all(T >= -1e-5) and np.all(T <= 1 + 1e-5)
    _o, d = camera_rays(scene.camera)
    w_l = np.asarray(scene.light.direction, float)
    p = phase_eval(scene.medium.phase, -(d @ (w_l / np.linalg.norm(w_l))))[..., None]
    single = bg * T + w * E * p * (1 - T)
    tol = 1e-5 * max(float(single.max()), 1e-30) + 1e-7
    np.testing.assert_allclose(imgs["single"], single, rtol=0, atol=tol)
    assert np.all(imgs["shadowed"] >= bg * T - tol) and np.all(imgs["shadowed"] <= single + tol)
    assert np.all(imgs["multiple"] >= imgs["shadowed"] - tol)
    assert np.all(imgs["multiple"] <= bg * T + w * E * (p + 1 / (4 * np.pi)) * (1 - T) + tol)
    assert np.all(imgs["shadow_volume"] <= np.maximum(bg, w * E * p) + tol)
    if case not in SHADOW_VOLUME_DEGENERATE:
        assert normalized_root_mse(imgs["shadowed"], imgs["shadow_volume"]) <= SHADOW_VOLUME_GAP
    if case == "sigma_zero":
        for m, img in imgs.items():
            np.testing.assert_allclose(img, np.broadcast_to(bg, img.shape), rtol=1e-6, err_msg=m)
    if case in ("sigma_huge", "one_slice"):          # opaque: the blob hides the background
        assert T.min() < 1e-5


def test_empty_and_one_voxel_volumes():
    for sig in (np.zeros((4, 4, 4), np.float32), np.full((1, 1, 1), 3.0, np.float32)):
        scene, _ = _small_scene()
        med = GridMedium(sig, (-1.0, -1.0, -1.0), (1.0, 1.0, 1.0), albedo_const=(0.9, 0.8, 0.7))
        for m in SLICERS:
            img = render(scene, m, medium=med).image
            assert np.all(np.isfinite(img))
            assert (img.max() > 0) == bool(sig.max() > 0)


def test_trace_records_every_slice():
    scene, med = _small_scene(slices=10)
    res = render(scene, "multiple", medium=med, trace={"all"})
    assert len(res.trace["eye_buffer"]) == 10
    assert len(res.trace["light_buffer"]) == 10
    assert len(res.trace["indirect_buffer"]) == 10
    D = np.stack(res.trace["light_buffer"])   # light only decreases slice by slice
    assert np.all(np.diff(D, axis=0) <= 1e-7)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -1.0])
@pytest.mark.parametrize("backend", ["numpy", "warp-cpu"])
def test_bad_densities_are_rejected_with_a_clear_error(bad, backend):
    """NaN, inf and negative extinction never reach a kernel (spec section 7)."""
    scene, med = _small_scene(n=6, px=8, slices=4)
    sig = med.sigma_t.copy()
    sig[2, 3, 1] = bad
    from dataclasses import replace
    with pytest.raises(ValueError, match="medium.sigma_t: expected finite, non-negative"):
        render(scene, "shadowed", backend, medium=replace(med, sigma_t=sig))
