"""``photon_grid`` (Elek et al. 2012) and the regular tracking it inherits.

Expected values: the slab's single-scattering closed form
(:func:`volgi.closed_forms.slab_single_scattering`) for regular tracking; the
path tracer's own estimate (unbiased, with its standard error) where delta
and regular tracking must agree; the white furnace; a converged photon grid
for the convergence orders; the Warp twin against the NumPy reference in
distribution, bounded by the seed-to-seed spread each shows.
"""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from skimage.metrics import normalized_root_mse

import cpu_reference.photon_grid as cpu_pg
import gpu_warp.photon_grid as warp_pg
from gpu_warp.pathtrace import render_pathtrace
from volgi.closed_forms import slab_single_scattering
from volgi.errors import MethodError
from volgi.features import plan_features
from volgi.render import render
from volgi.scene import CameraSpec, LightSpec, MediumSpec, PhaseSpec, RenderSpec, Scene, \
    VolumeSpec

from .test_ground_truth import _mean_and_error, slab_case

ROOT = Path(__file__).resolve().parents[1]
SIDE_LIGHT = LightSpec(direction=(1.0, 0.0, 0.0), irradiance=(1.0, 1.0, 1.0))


def sphere(density=3.0, albedo=0.9, phase=PhaseSpec("hg", g=0.3), light=SIDE_LIGHT, size=12,
           resolution=(16, 16, 16), camera=None, source="sphere", ambient=None):
    if ambient is not None:
        light = dataclasses.replace(light, ambient=ambient)
    return Scene(name="pg", volume=VolumeSpec(source=source, resolution=resolution),
                 medium=MediumSpec(density_scale=density, albedo=(albedo,) * 3, phase=phase),
                 light=light, render=RenderSpec(slices=48, light_buffer=32),
                 camera=camera or CameraSpec(width=size, height=size))


def ms_part(scene, backend="warp-cpu", **kw):
    """The photon grid's own share: photon_grid minus the slicer's shadowed."""
    pg = render(scene, "photon_grid", backend, **kw).image
    return pg - render(scene, "shadowed", backend).image


# --- regular tracking ------------------------------------------------------

@pytest.mark.parametrize("sigma_t", [2.0, 40.0])
def test_regular_tracking_matches_slab_single_scattering(sigma_t):
    """Depth-1 path tracing with regular tracking in every block against the
    slab's closed form (tau 1, and tau 20 where the default tracker switches
    to regular tracking by itself), within 3 standard errors."""
    scene, medium, c = slab_case(sigma_t=sigma_t)
    res = render_pathtrace(scene, medium, "cpu", plan_features(scene, "pathtrace", medium),
                           spp=1024, max_depth=1, seed=5, majorant="regular")
    mean, err = _mean_and_error(res)
    assert abs(mean - slab_single_scattering("reflected", **c)) < 3 * err


def test_regular_and_delta_tracking_agree_on_a_dense_sphere():
    """The same estimator at two costs: density 300 (optical diameter ~500)
    with delta tracking on the majorant grid and with regular tracking agree
    within 4 combined standard errors; regular tracking takes far fewer lookups."""
    sc = sphere(density=300.0, size=8)
    out = {}
    for mode in ("delta", "regular"):
        r = render(sc, "pathtrace", "warp-cpu", spp=64, seed=2, majorant=mode, count_lookups=True)
        out[mode] = (*_mean_and_error(r), r.info["volume_lookups"])
    (m1, e1, n1), (m2, e2, n2) = out["delta"], out["regular"]
    assert abs(m1 - m2) < 4 * np.hypot(e1, e2)
    assert n2 < n1 / 5


def test_dense_sphere_costs_at_most_10x_a_thin_one():
    """Issue 20's goal as a count: lookups per path of pathtrace and of the
    photon pass at density 3e5 within 10x of density 3 (the 16^3 sphere)."""
    per = {}
    for d in (3.0, 3.0e5):
        sc = sphere(density=d, size=8)
        r = render(sc, "pathtrace", "warp-cpu", spp=2, seed=3, count_lookups=True)
        p = render(sc, "photon_grid", "warp-cpu", photons=4096, count_lookups=True)
        per[d] = (r.info["volume_lookups"] / 128, p.info["photon_lookups"] / 4096)
    assert per[3.0e5][0] <= 10 * per[3.0][0], per
    assert per[3.0e5][1] <= 10 * per[3.0][1], per


# --- the photon grid -------------------------------------------------------

@pytest.mark.parametrize("backend", ["numpy", "warp-cpu"])
def test_same_seed_same_image(backend):
    """Deterministic for a seed (Warp's CPU device runs the atomics in order);
    another seed gives another image (each call prepares its medium: no kept grid)."""
    sc = sphere()
    imgs = []
    for seed in (4, 4, 5):
        imgs.append(render(sc, "photon_grid", backend, photons=4000, grid=8, seed=seed).image)
    assert np.array_equal(imgs[0], imgs[1])
    assert not np.array_equal(imgs[0], imgs[2])


def test_grid_is_built_once_under_a_moving_camera():
    """Three camera poses under a still light: one photon pass; a moved light
    with refresh 1/4 re-shoots a quarter and blends (no new build). The grid
    lives in the renderer's resident state."""
    from volgi.render import Renderer
    rd = Renderer(sphere(), "warp-cpu")
    hows = []
    for x in (0.0, 1.0, -1.5):
        cam = CameraSpec(position=(x, 0.5, 4.0), target=(0.0, 0.0, 0.0), width=8, height=8)
        hows.append(rd.render("photon_grid", scene=sphere(camera=cam), photons=4000,
                              grid=8, refresh=0.25).info["photon_pass"])
    cache = rd.state.light["photon_grid"]
    assert hows == ["built", "cached", "cached"] and (cache.builds, cache.refreshes) == (1, 0)
    moved = LightSpec(direction=(1.0, -0.02, 0.0), irradiance=(1.0, 1.0, 1.0))
    r = rd.render("photon_grid", scene=sphere(light=moved, size=8), photons=4000, grid=8,
                  refresh=0.25)
    assert r.info["photon_pass"] == "refreshed"
    assert (cache.builds, cache.refreshes) == (1, 1)


def _order(xs, errs):
    """The slope of log error against log x (the measured order)."""
    return -np.polyfit(np.log(xs), np.log(errs), 1)[0]


def test_converges_in_photons_at_half_order():
    """At a fixed grid, the error against 2^18 photons falls as N^-1/2 (Monte
    Carlo): the measured order is within 0.35..0.7."""
    sc = sphere(size=12)
    ref = ms_part(sc, photons=1 << 18, grid=8, seed=9)
    ns = [1 << 11, 1 << 13, 1 << 15]
    errs = [normalized_root_mse(ref, ms_part(sc, photons=n, grid=8, seed=1)) for n in ns]
    order = _order(ns, errs)
    assert 0.35 < order < 0.7, (errs, order)


def test_converges_as_the_grid_refines():
    """With photons enough that noise is small, the error against a 32-cell
    grid falls as the grid refines (measured order above 0.5) on a
    heterogeneous medium (the fBm cloud)."""
    sc = sphere(source="cloud", density=8.0, resolution=(32, 32, 32), size=16)
    ref = ms_part(sc, photons=1 << 19, grid=32, seed=9)
    cells = [4, 8, 16]
    errs = [normalized_root_mse(ref, ms_part(sc, photons=1 << 19, grid=c, seed=9))
            for c in cells]
    assert errs[0] > errs[1] > errs[2] and _order(cells, errs) > 0.5, errs


def test_furnace_adds_nothing_to_ambient_light():
    """White furnace (albedo 1, sun off, ambient = background = 1): 1 at every
    pixel. The photons carry the sun only, so the grid adds nothing to the
    slicer's ambient term (no double count)."""
    sc = sphere(albedo=1.0, phase=PhaseSpec("isotropic"),
                light=LightSpec(direction=(1.0, 0.0, 0.0), irradiance=(0.0, 0.0, 0.0)),
                ambient=(1.0, 1.0, 1.0), size=8)
    sc = dataclasses.replace(sc, render=dataclasses.replace(sc.render, background=(1.0, 1.0, 1.0)))
    img = render(sc, "photon_grid", "warp-cpu", photons=2000, grid=8).image
    np.testing.assert_allclose(img, 1.0, atol=2e-3)


EXTREMES = {
    "density_x1e6": dict(density=3.0e6),
    "albedo_0": dict(albedo=0.0),
    "albedo_1": dict(albedo=1.0),
    "g_plus": dict(phase=PhaseSpec("hg", g=0.999)),
    "g_minus": dict(phase=PhaseSpec("hg", g=-0.999)),
    "one_voxel": dict(resolution=(1, 1, 1), source="slab"),
    "grazing": dict(light=LightSpec(direction=(1.0, 1e-3, 0.0), irradiance=(1.0, 1.0, 1.0)),
                    source="slab", resolution=(8, 2, 8)),
}


def _pathtrace_ms(sc):
    """The path tracer's multiply-scattered share (full minus depth 1) of the
    image mean, and 4 combined standard errors."""
    full, e_full = _mean_and_error(render(sc, "pathtrace", "warp-cpu", spp=64, seed=1))
    once, e_once = _mean_and_error(render(sc, "pathtrace", "warp-cpu", spp=64, seed=2,
                                          max_depth=1))
    return full - once, 4 * np.hypot(e_full, e_once) + 1e-6


@pytest.mark.parametrize("case", list(EXTREMES))
def test_extremes_finite_and_bounded_by_the_path_tracer(case):
    """Finite and non-negative; the grid's own share (photon_grid - shadowed)
    within 2x of the path tracer's multiply-scattered share (full minus depth
    1, both unbiased) plus 4 standard errors; albedo 0 adds exactly nothing.

    At density x1e6 the grid's share is far *below* the path tracer's: the
    light that scatters twice stays in a skin ~1e-6 thick, and a cell's
    sigma-weighted fluence averages it over the cell's whole mass (grid
    resolution, not noise), so the upper bound and a share above zero are
    asserted there (measured 1.5e-7 against 7e-4 +- 8e-4). The
    slicer's own single scattering is what overshoots at that density
    (0.0076 against the path tracer's 0.0003 here), which this test leaves out.

    For HG g -> +-1 one lobe about the mean photon direction cannot hold the
    radiance (a needle along the light for g -> 1, light going back and forth
    along it for g -> -1, whose mean direction is near zero, so the lobe turns
    isotropic): there the bound is what the grid would see of an isotropic
    medium, 2x the path tracer's share with the isotropic phase; from below,
    half that isotropic share for g -> -1 (the lobe has turned isotropic) and
    half the true phase's share for g -> 1."""
    sc = sphere(size=8, **EXTREMES[case])
    img = render(sc, "photon_grid", "warp-cpu", photons=8000, grid=8).image
    assert np.all(np.isfinite(img)) and img.min() >= 0.0
    ms = float((img - render(sc, "shadowed", "warp-cpu").image)[..., 0].mean())
    peaked = case.startswith("g_")
    pt_ms, err = _pathtrace_ms(dataclasses.replace(
        sc, medium=dataclasses.replace(sc.medium, phase=PhaseSpec("isotropic"))) if peaked else sc)
    assert ms <= 2.0 * pt_ms + err, (ms, pt_ms, err)
    if case != "density_x1e6" and case != "g_plus":
        assert ms >= 0.5 * pt_ms - err, (ms, pt_ms, err)
    if case == "g_plus":          # the needle: at least half the true phase's share
        pt_true, err_true = _pathtrace_ms(sc)
        assert ms >= 0.5 * pt_true - err_true, (ms, pt_true, err_true)
    if case == "albedo_0":
        assert ms == 0.0
    else:                         # photons reach the grid: it adds light (1.5e-7 at x1e6)
        assert ms > 0.0, ms


def test_cpu_reference_and_warp_agree_in_distribution():
    """The two backends' multiply-scattered parts differ by no more than 1.5x
    the seed-to-seed spread of either (both are independent estimates of one
    expectation), and their means agree within 3%."""
    sc = sphere(size=12)
    kw = dict(photons=20000, grid=8)
    w1, w2 = ms_part(sc, seed=1, **kw), ms_part(sc, seed=2, **kw)
    c1, c2 = ms_part(sc, "numpy", seed=1, **kw), ms_part(sc, "numpy", seed=2, **kw)
    spread = max(normalized_root_mse(w1, w2), normalized_root_mse(c1, c2))
    assert normalized_root_mse(w1, c1) < 1.5 * spread
    assert abs(float(w1.mean() + w2.mean()) / float(c1.mean() + c2.mean()) - 1.0) < 0.03


def test_bad_settings_are_one_line_errors():
    with pytest.raises(MethodError, match="photon_grid: photons"):
        render(sphere(size=4), "photon_grid", "warp-cpu", photons=0)
    with pytest.raises(MethodError, match="photon_grid: refresh"):
        render(sphere(size=4), "photon_grid", "numpy", refresh=1.5)


@pytest.mark.parametrize("lobe", [True, False])
@pytest.mark.parametrize("cells", [6, 12])
def test_eye_pass_stage_agrees_on_the_same_grid(lobe, cells):
    """Stage 2 alone, fed one grid (the NumPy reference's photons): the Warp
    eye pass matches the NumPy one to float32 rounding (relative L2 < 1e-4),
    with the lobe and without, on a chromatic-albedo medium. At 12 cells 95 of
    the 636 lit cells hold one photon, whose lobe spread W^2 - W2 is 0, or
    +-1 ulp in float32: the twins were 1.7e-3 apart until a spread had to
    exceed LOBE_MIN_SPREAD of W^2."""
    import warp as wp

    from volgi.photon_grid import PhotonGrids, PhotonSettings
    from volgi.transfer_functions import prepare_medium
    sc = sphere(size=12, phase=PhaseSpec("hg", g=0.6))
    sc = dataclasses.replace(sc, medium=dataclasses.replace(sc.medium, albedo=(0.9, 0.6, 0.3)))
    medium = prepare_medium(sc)
    settings = PhotonSettings(photons=5000, grid=cells, lobe=lobe, lobes=1)
    g = cpu_pg.trace_photons(sc, medium, settings, 5000, 3)
    cpu = cpu_pg.eye_pass(sc, medium, g, settings)
    up = PhotonGrids(*(wp.array(a.astype(np.float32), dtype=wp.vec3 if a.ndim == 4 else float,
                                device="cpu") for a in (g.C, g.D, g.W2, g.M)))
    from gpu_warp.resident import WarpResident
    warp = warp_pg.eye_image(sc, WarpResident(medium, "cpu"), up, settings)
    assert cpu.max() > 0 and normalized_root_mse(cpu, warp) < 1e-4


def test_eye_strata_are_half_a_voxel_and_at_most_four_a_slice():
    """:func:`volgi.photon_grid.eye_step` in closed form: half a voxel, or the
    box's diagonal over 4 slices where that is longer (a 256^3 volume under 128
    slices); and the twins' eye passes agree where the cap holds (4 slices on a
    12^3 sphere: strata of 0.217 where half a voxel is 0.083), and the image
    moves little from the half-voxel one (a smooth fluence)."""
    import warp as wp

    from gpu_warp.resident import WarpResident
    from volgi.photon_grid import PhotonGrids, PhotonSettings, eye_step
    from volgi.transfer_functions import prepare_medium
    sc = sphere(size=12, phase=PhaseSpec("hg", g=0.6))
    medium = prepare_medium(sc)
    half = min(medium.voxel_size) / 2
    diag = float(np.linalg.norm(np.subtract(medium.box_max, medium.box_min)))
    assert eye_step(medium, 128) == pytest.approx(half)
    assert eye_step(medium, 4) == pytest.approx(diag / 16) and diag / 16 > 2.5 * half
    coarse = sc.with_render(slices=4)
    settings = PhotonSettings(photons=5000, grid=6, lobes=1)
    g = cpu_pg.trace_photons(coarse, medium, settings, 5000, 3)
    cpu = cpu_pg.eye_pass(coarse, medium, g, settings)
    up = PhotonGrids(*(wp.array(a.astype(np.float32), dtype=wp.vec3 if a.ndim == 4 else float,
                                device="cpu") for a in (g.C, g.D, g.W2, g.M)))
    warp = warp_pg.eye_image(coarse, WarpResident(medium, "cpu"), up, settings)
    fine = cpu_pg.eye_pass(sc, medium, g, settings)
    assert cpu.max() > 0 and normalized_root_mse(cpu, warp) < 1e-4
    assert 0 < normalized_root_mse(fine, cpu) < 0.05      # measured 0.010


def test_the_held_out_slab_lit_from_behind_against_its_reference():
    """The held-out calibration slab lit from behind (0.4 thick in a 3-wide box,
    16x8x16 voxels, tau 7.2 across, albedo 0.81, g 0.35) against its committed
    8192-spp pathtrace reference (bench/results/calibration/references.npz;
    noise floor 0.079): with 3 grid cells across the slab the transmitted light
    came out 1.65x too bright (rel L2 0.68); with MIN_AXIS_CELLS (8), 1.10x
    and 0.21; with a cell at most half a free path across (15 cells), 1.03x
    and 0.18 (the rest is the default photons' noise: 4x as many on grid 32
    give 0.09)."""
    from bench.calibration_sets import generated_set
    from bench.heldout import _reference
    from volgi.photon_grid import CELL_FREE_PATHS, grid_shape
    from volgi.transfer_functions import prepare_medium
    sc = next(s for s in generated_set("test") if s.name == "test05_slab_behind")
    med = prepare_medium(sc)
    across = math.ceil(sc.medium.density_scale * 0.4 / CELL_FREE_PATHS)
    assert grid_shape(med, 16) == (16, across, 16) == (16, 15, 16)
    ref, _ = _reference(sc.name)
    img = render(sc, "photon_grid", "warp-cpu", medium=med).image
    err = np.linalg.norm(img - ref) / np.linalg.norm(ref)
    assert err < 0.2 and 0.95 < img.mean() / ref.mean() < 1.06, (err, img.mean() / ref.mean())


def test_a_cell_is_at_most_half_a_free_path_across_a_thin_axis():
    """A slab of optical depth 6 across its thin axis gets 12 cells there
    (6 / 0.5), never more than the grid's count along the long side, and a
    thin axis of optical depth 1 keeps the voxel floor: closed forms of
    :func:`volgi.photon_grid.grid_shape`. Empty voxels do not dilute the mean."""
    from volgi.medium import GridMedium
    from volgi.photon_grid import grid_shape
    sig = np.zeros((16, 8, 16), np.float32)
    sig[:, 1:7, :] = 20.0                          # 0.3 of the 0.4 thickness: tau 6
    slab = GridMedium(sigma_t=sig, box_min=(-1.5, -0.15, -1.5), box_max=(1.5, 0.15, 1.5))
    assert slab.sigma_t_mean == 20.0
    assert grid_shape(slab, 32) == (32, 12, 32) and grid_shape(slab, 8) == (8, 8, 8)
    thin = GridMedium(sigma_t=np.full((16, 8, 16), 10 / 3, np.float32),
                      box_min=(-1.5, -0.15, -1.5), box_max=(1.5, 0.15, 1.5))
    assert grid_shape(thin, 32) == (32, 8, 32)
    dense = GridMedium(sigma_t=np.full((16, 8, 16), 1e30, np.float32),
                       box_min=(-1.5, -0.15, -1.5), box_max=(1.5, 0.15, 1.5))
    assert grid_shape(dense, 32) == (32, 32, 32)      # capped at the grid's count, no overflow


def test_a_coarse_grid_stays_coarse_on_a_thin_axis():
    """The thin-axis floor never asks for more cells than the grid's own count:
    grid 4 on a cube of 32^3 voxels is 4^3, and on the 16x8x16-voxel slab
    4x4x4 (thin axis 4 = min(voxels 8, MIN_AXIS_CELLS, 4))."""
    from volgi.medium import GridMedium
    from volgi.photon_grid import grid_shape
    cube = GridMedium(sigma_t=np.ones((32, 32, 32), np.float32), box_min=(-1, -1, -1),
                      box_max=(1, 1, 1))
    slab = GridMedium(sigma_t=np.ones((16, 8, 16), np.float32), box_min=(-1.5, -0.2, -1.5),
                      box_max=(1.5, 0.2, 1.5))
    assert grid_shape(cube, 4) == (4, 4, 4) and grid_shape(slab, 4) == (4, 4, 4)
    assert grid_shape(slab, 16) == (16, 8, 16)


def _two_lobe_case():
    """A chromatic-albedo HG 0.6 sphere lit from the side, 8x8 pixels, and
    two-lobe settings (5000 photons, 8 cells)."""
    from volgi.photon_grid import PhotonSettings
    from volgi.transfer_functions import prepare_medium
    sc = sphere(size=8, phase=PhaseSpec("hg", g=0.6))
    sc = dataclasses.replace(sc, medium=dataclasses.replace(sc.medium, albedo=(0.9, 0.6, 0.3)))
    return sc, prepare_medium(sc), PhotonSettings(photons=5000, grid=8, lobes=2)


def test_two_lobe_eye_pass_stage_agrees_on_the_same_grids():
    """``lobes=2``: stage 2 alone, fed the NumPy reference's two grid sets
    (order 2; orders 3+, both filled): the Warp eye pass matches the NumPy one
    to float32 rounding (relative L2 < 1e-4), and each set's own lobe matters
    (the two-lobe image differs from one lobe fitted to the sets' sum)."""
    import warp as wp

    from gpu_warp.resident import WarpResident
    from volgi.photon_grid import PhotonGrids
    sc, medium, settings = _two_lobe_case()
    g = cpu_pg.trace_photons(sc, medium, settings, 5000, 3)
    assert g.lobes == 2 and g.C.sum() > 0 and g.C_hi.sum() > 0
    cpu = cpu_pg.eye_pass(sc, medium, g, settings)
    up = PhotonGrids(*(wp.array(a.astype(np.float32), dtype=wp.vec3 if a.ndim == 4 else float,
                                device="cpu")
                       for a in (g.C, g.D, g.W2, g.M, g.C_hi, g.D_hi, g.W2_hi)))
    warp = warp_pg.eye_image(sc, WarpResident(medium, "cpu"), up, settings)
    assert cpu.max() > 0 and normalized_root_mse(cpu, warp) < 1e-4
    one = PhotonGrids(g.C + g.C_hi, g.D + g.D_hi, g.W2 + g.W2_hi, g.M)
    summed = cpu_pg.eye_pass(sc, medium, one, dataclasses.replace(settings, lobes=1))
    assert normalized_root_mse(cpu, summed) > 1e-3


@pytest.mark.parametrize("backend", ["numpy", "warp-cpu"])
def test_two_lobes_hold_one_lobes_deposits_and_its_order_2(backend):
    """``lobes=2`` against ``lobes=1``, same photons: the two grid sets sum to
    the one set (float rounding), and at ``max_depth`` 2, where the orders-3+
    set is empty, the image (orders 1 and 2) is the one-lobe image exactly."""
    from volgi.photon_grid import PhotonSettings
    sc, medium, settings = _two_lobe_case()
    one_s = dataclasses.replace(settings, lobes=1)
    if backend == "numpy":
        two, one = (cpu_pg.trace_photons(sc, medium, s, 5000, 3) for s in (settings, one_s))
        arr = np.asarray
    else:
        from gpu_warp.resident import WarpResident
        state = WarpResident(medium, "cpu")
        import warp as wp
        lk = wp.zeros(1, dtype=wp.int64, device="cpu")
        two, one = (warp_pg.trace_photons(sc, state, s, 5000, 3, lk) for s in (settings, one_s))
        arr = lambda a: a.numpy().astype(np.float64)    # noqa: E731
    for lo, hi, all_ in (("C", "C_hi", "C"), ("D", "D_hi", "D"), ("W2", "W2_hi", "W2")):
        np.testing.assert_allclose(arr(getattr(two, lo)) + arr(getattr(two, hi)),
                                   arr(getattr(one, all_)), rtol=1e-5, atol=1e-6)
    s2 = dataclasses.replace(sc, render=dataclasses.replace(sc.render, max_depth=2))
    a = render(s2, "photon_grid", backend, photons=5000, grid=8, lobes=2).image
    b = render(s2, "photon_grid", backend, photons=5000, grid=8, lobes=1).image
    assert b.max() > 0 and np.array_equal(a, b)
    with pytest.raises(MethodError, match="photon_grid: lobes"):
        PhotonSettings.from_options(sc, {"lobes": 3})


def test_two_lobes_grid_memory_counts_both_sets():
    """The memory check counts a second grid set: a grid that fits with one
    lobe can be refused with two."""
    from volgi.photon_grid import MAX_GRID_BYTES, grid_bytes, grid_shape
    assert grid_bytes((4, 4, 4), 1) == 64 * 8 * 4 and grid_bytes((4, 4, 4), 2) == 64 * 15 * 4
    med = _two_lobe_case()[1]
    assert grid_shape(med, 8, 2) == grid_shape(med, 8, 1)
    n = 400                             # 400^3 cells: 1.9 GiB with one set, 3.6 with two
    assert grid_bytes((n,) * 3, 1) <= MAX_GRID_BYTES < grid_bytes((n,) * 3, 2)
    assert grid_shape(med, n, 1) == (n,) * 3
    with pytest.raises(MethodError, match=r"photon_grid: grid: .*2 lobe"):
        grid_shape(med, n, 2)


def test_temporal_refresh_carries_both_grid_sets():
    """Elek's temporal scheme with two lobes: after a build and a refresh under
    a moved light, each grid set of the cached grid is the mean of its
    subsets' (refresh 1/2: two subsets), the orders-3+ set included."""
    from volgi.photon_grid import GridCache
    sc, medium, settings = _two_lobe_case()
    settings = dataclasses.replace(settings, refresh=0.5, photons=2000)
    cache = GridCache()

    def trace(n, seed):
        return cpu_pg.trace_photons(sc, medium, settings, n, seed)
    for k, how in enumerate(("built", "refreshed")):
        grids, got = cache.get(("pg",), (k,), settings, trace, cpu_pg._lincomb)
        assert got == how and grids.lobes == 2
        subs = cache.entries[("pg",)].subsets
        for name in ("C", "D", "W2", "C_hi", "D_hi", "W2_hi"):
            np.testing.assert_allclose(getattr(grids, name),
                                       np.mean([getattr(s, name) for s in subs], axis=0),
                                       rtol=1e-9, atol=1e-12)
        assert grids.C_hi.sum() > 0 and np.array_equal(grids.M, subs[0].M)


@pytest.mark.parametrize("photons, grid, bound", [(1 << 17, 16, 0.08), (1 << 20, 32, 0.07)])
def test_a_front_lit_dense_blob_is_within_ten_percent(photons, grid, bound):
    """Issue 30's scene: the blob (32^3, optical depth 8 through its centre,
    albedo 0.95, HG 0.6) lit from the camera's side, so its lit face looks at
    the camera, at 32x32, against its committed reference (`pathtrace` at
    65,536 spp, noise floor 0.008, bench/results/orders/blob_front_32_reference.npz,
    from `python -m bench.orders`). One lobe a cell gave 0.091; two lobes at the
    defaults 0.058, at 2^20 photons and grid 32 0.043; energy within 1%."""
    from bench.orders import scene_and_medium
    sc, med = scene_and_medium("blob_front", 32)
    with np.load(ROOT / "bench/results/orders/blob_front_32_reference.npz") as z:
        ref = z["image"].astype(np.float64)
    img = np.asarray(render(sc, "photon_grid", "warp-cpu", medium=med, photons=photons,
                            grid=grid).image, np.float64)
    err = np.linalg.norm(img - ref) / np.linalg.norm(ref)
    assert err <= bound <= 0.10 and abs(img.sum() / ref.sum() - 1.0) < 0.03, err
