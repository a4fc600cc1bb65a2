"""Ground-truth renderers against closed forms (``docs/ALGORITHM.md`` section 6)
and against each other, plus the extremes of section 7.

Expected values: the homogeneous-slab single-scattering and transmittance
formulas, the white furnace (albedo 1 under uniform ambient returns the
ambient radiance), and ``pathtrace`` at ``max_depth=1`` == ``raymarch_single``
within 3 standard errors. Every test body runs on each Warp device present.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from cpu_reference.phase import phase_eval
from tests.devices import DEVICES
from gpu_warp.pathtrace import render_pathtrace
from gpu_warp.raymarch import render_raymarch_single
from volgi.closed_forms import slab_scene, slab_single_scattering
from volgi.features import plan_features
from volgi.medium import GridMedium
from volgi.scene import (CameraSpec, LightSpec, MediumSpec, PhaseSpec, RenderSpec, Scene,
                         VolumeSpec)

HG = PhaseSpec("hg", g=0.6)

SLAB_T = 0.5         # thickness along y
SLAB_HALF = 4.0      # half width in x and z: edges far from the pixels used


def _unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def slab_case(sigma_t=2.0, albedo=0.8, theta0=30.0, theta=50.0, side="reflected",
              phase=HG, background=(0.0, 0.0, 0.0), ambient=(0.0, 0.0, 0.0),
              irradiance=(1.0, 1.0, 1.0), extinction=(1.0, 1.0, 1.0), size_px=4):
    """Homogeneous slab ``|y| <= t/2``, light travelling down at ``theta0`` from
    the normal, orthographic camera at ``theta`` from the normal above
    (reflected) or below (transmitted) the slab, looking at its centre."""
    tau = sigma_t * SLAB_T
    scene, medium, mu0, mu, cos_theta = slab_scene(
        tau, thickness=SLAB_T, width=2 * SLAB_HALF, theta0_deg=theta0, theta_deg=theta,
        albedo=albedo, transmitted=side == "transmitted", pixels=size_px, method="pathtrace",
        n_xz=2, n_y=2, extent=0.4, phase=phase, view_azimuth_deg=90.0, distance=5.0,
        up=(1.0, 0.0, 0.0), irradiance=irradiance, ambient=ambient, background=background,
        extinction=extinction)
    p = float(phase_eval(phase, np.float64(cos_theta)))
    return scene, medium, dict(mu0=mu0, mu=mu, tau=tau, w=albedo, p=p)


def _mean_and_error(result, channel=0):
    img, se = result.image[..., channel], result.std_error[..., channel]
    return float(img.mean()), float(np.sqrt(np.sum(se.astype(np.float64) ** 2)) / img.size)


SLAB_CASES = [("reflected", 30.0, 50.0, HG), ("reflected", 60.0, 10.0, PhaseSpec("isotropic")),
              ("transmitted", 30.0, 50.0, HG), ("transmitted", 40.0, 40.0, HG)]


@pytest.mark.parametrize("device", DEVICES)
class TestSlab:
    @pytest.mark.parametrize("side,theta0,theta,phase", SLAB_CASES)
    def test_raymarch_single_matches_closed_form(self, device, side, theta0, theta, phase):
        scene, medium, c = slab_case(theta0=theta0, theta=theta, side=side, phase=phase)
        res = render_raymarch_single(scene, medium, device,
                                     plan_features(scene, "raymarch_single", medium), tol=1e-4)
        expected = slab_single_scattering(side, **c)
        assert res.info["converged"]
        np.testing.assert_allclose(res.image, expected, rtol=3e-4)

    @pytest.mark.parametrize("side,theta0,theta,phase", SLAB_CASES[::2])
    def test_pathtrace_depth1_matches_closed_form(self, device, side, theta0, theta, phase):
        scene, medium, c = slab_case(theta0=theta0, theta=theta, side=side, phase=phase)
        res = render_pathtrace(scene, medium, device, plan_features(scene, "pathtrace", medium),
                               spp=2048, max_depth=1, seed=3)
        mean, err = _mean_and_error(res)
        assert abs(mean - slab_single_scattering(side, **c)) < 3 * err

    def test_transmittance_chromatic(self, device):
        """Albedo 0, bright background: ``bg * exp(-sigma_t,c t / mu)`` per channel."""
        ext = (1.0, 2.0, 0.5)
        scene, medium, c = slab_case(sigma_t=1.5, albedo=0.0, theta=35.0, side="transmitted",
                                     background=(2.0, 2.0, 2.0), extinction=ext)
        expected = [2.0 * math.exp(-c["tau"] * e / c["mu"]) for e in ext]
        feats = plan_features(scene, "pathtrace", medium)
        rm = render_raymarch_single(scene, medium, device, feats)
        np.testing.assert_allclose(rm.image.reshape(-1, 3), np.tile(expected, (16, 1)),
                                   rtol=1e-5)
        pt = render_pathtrace(scene, medium, device, feats, spp=1024, seed=6)
        for ch in range(3):
            mean, err = _mean_and_error(pt, ch)
            assert abs(mean - expected[ch]) < 3 * err + 1e-6

    def test_emission_absorption(self, device):
        """Albedo 0, emission e per unit extinction: ``e (1 - exp(-tau/mu)) + bg exp(-tau/mu)``."""
        scene, medium, c = slab_case(sigma_t=1.5, albedo=0.0, theta=35.0, side="transmitted",
                                     background=(0.5, 0.5, 0.5))
        e = np.array([1.0, 0.5, 0.25], np.float32)
        medium = GridMedium(sigma_t=medium.sigma_t, box_min=medium.box_min,
                            box_max=medium.box_max, albedo_const=medium.albedo_const,
                            emission=np.broadcast_to(e, (2, 2, 2, 3)).copy())
        T = math.exp(-c["tau"] / c["mu"])
        expected = e * (1 - T) + 0.5 * T
        feats = plan_features(scene, "pathtrace", medium)
        rm = render_raymarch_single(scene, medium, device, feats)
        np.testing.assert_allclose(rm.image.reshape(-1, 3), np.tile(expected, (16, 1)),
                                   rtol=1e-5)
        pt = render_pathtrace(scene, medium, device, feats, spp=512, seed=8)
        for ch in range(3):
            mean, err = _mean_and_error(pt, ch)
            assert abs(mean - expected[ch]) < 3 * err + 1e-6

    def test_white_furnace(self, device):
        """Albedo 1 under uniform ambient (no sun, background = ambient) returns it."""
        amb = (0.7, 0.7, 0.7)
        scene, medium, _ = slab_case(sigma_t=4.0, albedo=1.0, irradiance=(0.0, 0.0, 0.0),
                                     ambient=amb, background=amb, phase=HG)
        res = render_pathtrace(scene, medium, device, plan_features(scene, "pathtrace", medium),
                               spp=512, max_depth=1000, seed=7)
        mean, err = _mean_and_error(res)
        assert abs(mean - 0.7) < 3 * err + 1e-6
        assert err < 0.01


def smooth_volume(n=16, seed=0):
    """Random smooth density in [0, 1]: a few Gaussian blobs, ``(z, y, x)``."""
    rng = np.random.default_rng(seed)
    z, y, x = np.meshgrid(*(np.linspace(-1, 1, n),) * 3, indexing="ij")
    rho = np.zeros((n, n, n))
    for _ in range(5):
        cx, cy, cz = rng.uniform(-0.5, 0.5, 3)
        r = rng.uniform(0.25, 0.5)
        rho += np.exp(-((x - cx) ** 2 + (y - cy) ** 2 + (z - cz) ** 2) / (2 * r * r))
    return (rho / rho.max()).astype(np.float32)


def blob_case(sigma_scale=6.0, camera=None, size_px=24, density=None):
    density = smooth_volume() if density is None else density
    cam = camera or CameraSpec(position=(0.6, 0.8, 3.5), fov=40.0, width=size_px,
                               height=size_px)
    scene = Scene("blobs", VolumeSpec("blobs"),
                  medium=MediumSpec(albedo=(0.9, 0.7, 0.5), phase=HG),
                  light=LightSpec(direction=tuple(_unit([0.3, -1.0, -0.4]))),
                  camera=cam, render=RenderSpec(method="pathtrace",
                                                background=(0.05, 0.05, 0.1)))
    medium = GridMedium(sigma_t=sigma_scale * density, box_min=(-1, -1, -1), box_max=(1, 1, 1),
                        albedo_const=(0.9, 0.7, 0.5))
    return scene, medium


@pytest.mark.parametrize("device", DEVICES)
def test_pathtrace_depth1_matches_raymarch_heterogeneous(device):
    scene, medium = blob_case()
    feats = plan_features(scene, "pathtrace", medium)
    rm = render_raymarch_single(scene, medium, device, feats, tol=3e-4)
    pt = render_pathtrace(scene, medium, device, feats, spp=256, max_depth=1, seed=11)
    assert rm.info["converged"]
    diff = pt.image.astype(np.float64) - rm.image
    se = pt.std_error.astype(np.float64)
    # image-wide mean: unbiased to 3 standard errors
    assert abs(diff.mean()) < 3 * np.sqrt((se ** 2).sum()) / diff.size + 1e-5
    # per pixel: |z| < 3 for all but a few pixels (Gaussian tail ~0.3 %)
    lit = se > 1e-4
    z = diff[lit] / se[lit]
    assert np.mean(np.abs(z) < 3) > 0.98
    assert abs(np.mean(z ** 2) - 1.0) < 0.3


@pytest.mark.parametrize("device", DEVICES)
def test_pathtrace_deterministic_and_progressive(device):
    scene, medium = blob_case(size_px=8)
    feats = plan_features(scene, "pathtrace", medium)
    a = render_pathtrace(scene, medium, device, feats, spp=32, seed=2, max_depth=8)
    b = render_pathtrace(scene, medium, device, feats, spp=32, seed=2, max_depth=8)
    np.testing.assert_array_equal(a.image, b.image)
    c = render_pathtrace(scene, medium, device, feats, spp=4096, seed=2, max_depth=8,
                         target_rel_error=0.05, batch_spp=16)
    assert c.info["spp"] < 4096 and c.info["rel_error"] < 0.05


def _raymarch_scalars(device, tau):
    """``one_minus_exp`` and ``centroid_fraction`` of :mod:`gpu_warp.raymarch`
    at float32 ``tau`` on ``device``."""
    from gpu_warp.device import init_warp
    from gpu_warp.raymarch import centroid_fraction, one_minus_exp
    wp = init_warp()

    @wp.kernel(enable_backward=False)
    def scalars(t: wp.array(dtype=float), a: wp.array(dtype=float), c: wp.array(dtype=float)):
        i = wp.tid()
        a[i] = one_minus_exp(t[i])
        c[i] = centroid_fraction(t[i])

    t = wp.array(tau.astype(np.float32), dtype=float, device=device)
    a = wp.zeros(tau.size, dtype=float, device=device)
    c = wp.zeros(tau.size, dtype=float, device=device)
    wp.launch(scalars, dim=tau.size, inputs=[t, a, c], device=device)
    return a.numpy().astype(np.float64), c.numpy().astype(np.float64)


#: one float32 ulp of 1: the absolute error of ``1 - exp(-tau)`` formed in float32
ULP1 = 2.0 ** -23


@pytest.mark.parametrize("device", DEVICES)
def test_raymarch_step_weights_match_closed_forms(device):
    """A step's opacity ``1 - exp(-tau)`` and the centroid of its weight,
    ``1/tau - e^-tau / (1 - e^-tau)``, against the closed forms in float64
    (``-expm1``) for tau from 1e-8 to 50, both sides of each series' switch
    (1e-3 and 1e-2, compared in float32 as the kernel does).

    Below a switch the series is exact to float32 (truncation ``tau^3/24``,
    ``tau^3/720``): 2e-6 relative. Above, the kernel forms ``1 - exp(-tau)`` in
    float32, exact to about one ulp of 1 (:data:`ULP1`) absolute, which the
    centroid's difference of two ~1/tau terms magnifies by ``1/tau^2``. These
    are the bounds asserted (measured 2.4e-5 relative for the opacity just
    above 1e-3, 2.1e-4 absolute for the centroid near 1e-2: an accurate
    ``expm1``, as :func:`gpu_warp.transfer.expm1`, would remove both)."""
    tau = np.concatenate([np.geomspace(1e-8, 50.0, 400), [9.99e-4, 1e-3, 1.001e-3, 9.99e-3,
                                                           1e-2, 1.001e-2]])
    a, c = _raymarch_scalars(device, tau)
    t32 = tau.astype(np.float32)
    t = t32.astype(np.float64)
    exact_a = -np.expm1(-t)
    exact_c = 1.0 / t - np.exp(-t) / exact_a
    series_a, series_c = t32 < np.float32(1e-3), t32 < np.float32(1e-2)
    err_a, err_c = np.abs(a - exact_a), np.abs(c - exact_c)
    assert np.all(err_a[series_a] <= 2e-6 * exact_a[series_a])
    assert np.all(err_a[~series_a] <= 2e-6 * exact_a[~series_a] + 2 * ULP1)
    assert np.all(err_c[series_c] <= 2e-6 * exact_c[series_c])
    assert np.all(err_c[~series_c] <= 2e-6 + 2 * ULP1 / t[~series_c] ** 2)


@pytest.mark.parametrize("device", DEVICES)
def test_russian_roulette_is_unbiased(device):
    """Roulette from the first scattering on (``rr_depth=1``) and none at all
    estimate the same expectation (every order of scattering, albedo below 1
    so the throughput falls and paths are killed): the image means agree
    within 4 combined standard errors; roulette must also have shortened the
    paths, or it was never played."""
    scene, medium = blob_case(size_px=8)
    feats = plan_features(scene, "pathtrace", medium)
    kw = dict(spp=256, seed=5, max_depth=64, count_lookups=True)
    rr = render_pathtrace(scene, medium, device, feats, rr_depth=1, **kw)
    none = render_pathtrace(scene, medium, device, feats, rr_depth=10 ** 6, **kw)
    means = [float(r.image.astype(np.float64).mean()) for r in (rr, none)]
    se = [float(np.sqrt(np.sum(r.std_error.astype(np.float64) ** 2))) / r.image.size
          for r in (rr, none)]
    assert abs(means[0] - means[1]) <= 4 * math.hypot(*se), (means, se)
    assert rr.info["volume_lookups"] < none.info["volume_lookups"]


EXTREMES = {
    "sigma_t_zero": dict(sigma_scale=0.0),
    "sigma_t_huge": dict(sigma_scale=1e5),
    "empty_volume": dict(density=np.zeros((4, 4, 4), np.float32)),
    "one_voxel": dict(density=np.ones((1, 1, 1), np.float32)),
    "camera_inside": dict(camera=CameraSpec(position=(0.1, 0.0, 0.2), target=(0.0, 0.0, -1.0),
                                            fov=90.0, width=8, height=8)),
}


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("case", list(EXTREMES))
def test_extremes_are_finite_and_agree(device, case):
    """Every extreme: finite, non-negative, and at most what one scattering can
    send, ``max(bg, w E p(mu))`` per pixel (``mu = dot(w_l, -d)``,
    :func:`cpu_reference.phase.phase_eval`) for ``raymarch_single`` and
    ``pathtrace`` at depth 1 (within 4.5 of its standard errors). Where
    ``raymarch_single`` converges (all but density 1e5, whose surface its steps
    cannot resolve), ``pathtrace`` at depth 1 equals it within 4 standard errors
    of the image mean. The full-depth path tracer stays finite."""
    from cpu_reference.phase import phase_eval
    from volgi.camera import camera_rays
    scene, medium = blob_case(size_px=8, **EXTREMES[case])
    feats = plan_features(scene, "pathtrace", medium)
    converges = case != "sigma_t_huge"
    rm = render_raymarch_single(scene, medium, device, feats, tol=1e-3,
                                max_level=8 if converges else 2)
    pt = render_pathtrace(scene, medium, device, feats, spp=256, seed=1, max_depth=1)
    full = render_pathtrace(scene, medium, device, feats, spp=8, seed=1, max_depth=16)
    for img in (rm.image, pt.image, pt.std_error, full.image, full.std_error):
        assert img.shape == (8, 8, 3) and img.dtype == np.float32
        assert np.all(np.isfinite(img)) and np.all(img >= 0)
    _o, d = camera_rays(scene.camera)
    w_l = np.asarray(scene.light.direction, np.float64)
    p = phase_eval(scene.medium.phase, -(d @ (w_l / np.linalg.norm(w_l))))[..., None]
    ceiling = np.maximum(np.asarray(scene.render.background),
                         np.asarray(medium.albedo_const) * np.asarray(scene.light.irradiance) * p)
    assert np.all(rm.image <= ceiling * (1 + 1e-4))
    assert np.all(pt.image <= ceiling + 4.5 * pt.std_error + 1e-6)
    if case in ("sigma_t_zero", "empty_volume"):     # nothing but the background
        np.testing.assert_allclose(rm.image, np.broadcast_to((0.05, 0.05, 0.1), (8, 8, 3)),
                                   rtol=1e-6)
        np.testing.assert_allclose(pt.image, rm.image, rtol=1e-6)
        np.testing.assert_allclose(full.image, rm.image, rtol=1e-6)
        return
    assert rm.image.max() > 0.01 and pt.image.max() > 0.01       # something is lit
    if converges:
        assert rm.info["converged"]
        se = float(np.sqrt(np.sum(pt.std_error.astype(np.float64) ** 2))) / pt.image.size
        assert abs(float(pt.image.mean()) - float(rm.image.mean())) <= 4 * se + 1e-3 * float(
            rm.image.mean()), (pt.image.mean(), rm.image.mean(), se)


def test_reference_cache_roundtrip(tmp_path):
    from measure.reference_cache import reference_image
    scene, medium = blob_case(size_px=4)
    a = reference_image(scene, spp=8, max_depth=4, cache_dir=tmp_path, medium=medium,
                        backend="warp-cpu")
    b = reference_image(scene, spp=8, max_depth=4, cache_dir=tmp_path, medium=medium,
                        backend="warp-cpu")
    assert a.info["cache"] == "miss" and b.info["cache"] == "hit"
    np.testing.assert_array_equal(a.image, b.image)
    np.testing.assert_array_equal(a.std_error, b.std_error)
    c = reference_image(scene, spp=16, max_depth=4, cache_dir=tmp_path, medium=medium,
                        backend="warp-cpu")
    assert c.info["cache"] == "miss"
    assert len(list(tmp_path.glob("*.npz"))) == 2 and not list(tmp_path.glob("*.tmp"))


def test_lookup_counter_counts_without_changing_the_image():
    """The bench's lookups/s figure comes from the kernel itself: the counting
    build returns the same image for the same seed and counts at least one
    lookup per sample that hits the medium."""
    from gpu_warp.pathtrace import render_pathtrace
    from volgi.features import plan_features
    from volgi.medium import GridMedium
    from volgi.scene import CameraSpec, LightSpec, MediumSpec, PhaseSpec, RenderSpec, Scene, VolumeSpec
    sig = np.full((4, 4, 4), 2.0, np.float32)
    med = GridMedium(sig, (-1.0, -1.0, -1.0), (1.0, 1.0, 1.0), albedo_const=(0.8, 0.8, 0.8))
    scene = Scene("cube", VolumeSpec("cube"), MediumSpec(density_scale=2.0, albedo=(0.8,) * 3,
                                                         phase=PhaseSpec("hg", g=0.5)),
                  LightSpec(direction=(0.0, -1.0, 0.0)),
                  CameraSpec(type="orthographic", extent=1.0, width=8, height=8),
                  RenderSpec(method="pathtrace", spp=8, max_depth=4))
    feats = plan_features(scene, "pathtrace", med)
    a = render_pathtrace(scene, med, "cpu", feats, seed=3)
    b = render_pathtrace(scene, med, "cpu", feats, seed=3, count_lookups=True)
    np.testing.assert_array_equal(a.image, b.image)
    assert b.info["volume_lookups"] >= 8 * 8 * 8
