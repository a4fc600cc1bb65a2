"""``diffusion`` (flux-limited diffusion, ``docs/ALGORITHM.md`` section 4b).

Expected values: the diffusion closed form of a point source in an infinite
homogeneous medium (``phi = P exp(-r / L) / (4 pi D r)``, ``L = sqrt(D /
sigma_a)``); energy conservation of a white slab (reflected + transmitted =
incident); the white furnace; agreement of the CPU reference and the Warp twin
stage by stage. Grids are 8-33 cells, images 16^2.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

import cpu_reference.diffusion as cd
import gpu_warp.diffusion as gd
from gpu_warp.medium_grid import upload_medium
from volgi.diffusion_grid import FLUX_LIMITERS, diffusion_grid, limiter
from volgi.medium import GridMedium
from volgi.render import render
from volgi.scene import CameraSpec, LightSpec, MediumSpec, PhaseSpec, RenderSpec, Scene, VolumeSpec
from volgi.transfer_functions import prepare_medium


def _scene(density=3.0, albedo=0.9, phase=PhaseSpec("hg", g=0.3), light=None, size=16,
           source="sphere", res=16, grid=12, **render_kw):
    return Scene(
        name="diffusion", volume=VolumeSpec(source=source, resolution=(res, res, res)),
        medium=MediumSpec(density_scale=density, albedo=(albedo,) * 3 if np.isscalar(albedo)
                          else tuple(albedo), phase=phase),
        light=light or LightSpec(direction=(0.3, -1.0, 0.2), irradiance=(1.0, 1.0, 1.0)),
        render=RenderSpec(slices=48, light_buffer=32, diffusion_grid=grid, **render_kw),
        camera=CameraSpec(width=size, height=size))


def _homogeneous(grid, sigma, albedo):
    shape = (3,) + grid.shape
    return np.full(shape, float(sigma)), np.full(shape, float(albedo))


# --- the flux limiters ------------------------------------------------------------

def test_limiters_meet_both_regimes():
    """lambda -> 1/3 where light is diffuse (R -> 0) and R lambda -> 1 where it
    streams (R -> inf: |D grad phi| -> phi, light no faster than light); the
    Levermore-Pomraning series joins the closed form at R = 0.5."""
    R = np.array([0.0, 1e-4, 0.49999, 0.5, 1e4])
    for name in ("levermore_pomraning", "wilson"):
        lam = limiter(name, R)
        assert lam[0] == pytest.approx(1 / 3) and lam[1] == pytest.approx(1 / 3, rel=1e-4)
        assert R[-1] * lam[-1] == pytest.approx(1.0, rel=1e-3)
        assert np.all(R * lam <= 1.0 + 1e-12)
    lp = limiter("levermore_pomraning", R)
    assert lp[2] == pytest.approx(lp[3], rel=1e-6)
    x = 0.5
    assert lp[3] == pytest.approx((1 / math.tanh(x) - 1 / x) / x, rel=1e-6)


# --- closed form: a point source in an infinite medium -------------------------------

def test_point_source_matches_the_diffusion_closed_form():
    """Classic diffusion (``none``) of a point source of power P in the centre
    cell of a 33^3 grid whose half-width is 5 diffusion lengths (the vacuum
    boundary is then e^-5 away): phi(r) against P exp(-r/L) / (4 pi D r)
    within 6% from 4 cells out to 9 (measured 1.056 at 4 cells falling to
    1.028 at 9: the discrete Green's function of the 7-point stencil
    approaches the continuous one as h/r shrinks; h/L is 0.33 here)."""
    n, sigma, albedo = 33, 10.0, 0.9
    grid = diffusion_grid((-1, -1, -1), (1, 1, 1), n)
    sig_t, alb = _homogeneous(grid, sigma, albedo)
    q0 = np.zeros((3,) + grid.shape)
    V = float(np.prod(grid.h))
    c = n // 2
    q0[:, c, c, c] = 1.0 / V                                    # P = 1
    phi, _, info = cd.solve_diffusion(grid, sig_t, alb, q0, 0.0, (0, -1, 0), "none")
    D = 1.0 / (3.0 * sigma)                                     # g = 0: sigma_tr = sigma_t
    L = math.sqrt(D / (sigma * (1 - albedo)))
    assert c * grid.h[0] / L > 4.9
    r = np.arange(4, 10) * grid.h[0]
    exact = np.exp(-r / L) / (4 * math.pi * D * r)
    got = phi[0, c, c, c + 4:c + 10]
    assert np.allclose(got / exact, 1.0, atol=0.06), got / exact
    assert np.all(np.diff(got / exact) < 0)          # and closer further out
    assert info["residual"][0] <= cd.CG_RTOL


def test_flux_limited_point_source_is_causal():
    """With either limiter the flux of the same point source never exceeds
    the fluence (|E| <= phi), where classic diffusion's does next to it."""
    n = 17
    grid = diffusion_grid((-1, -1, -1), (1, 1, 1), n)
    sig_t, alb = _homogeneous(grid, 2.0, 0.99)
    q0 = np.zeros((3,) + grid.shape)
    q0[:, n // 2, n // 2, n // 2] = 1.0 / float(np.prod(grid.h))
    for name in ("levermore_pomraning", "wilson"):
        phi, flux, _ = cd.solve_diffusion(grid, sig_t, alb, q0, 0.0, (0, -1, 0), name)
        E = np.sqrt((flux[:, 0] ** 2).sum(axis=0))
        assert np.all(E <= phi[0] * (1 + 1e-6)), name
    phi, flux, _ = cd.solve_diffusion(grid, sig_t, alb, q0, 0.0, (0, -1, 0), "none")
    assert np.any(np.sqrt((flux[:, 0] ** 2).sum(axis=0)) > phi[0])


# --- energy: the white slab -----------------------------------------------------------

@pytest.mark.parametrize("name", FLUX_LIMITERS)
def test_white_slab_conserves_energy(name):
    """A white slab (albedo 1, tau = 2, g = 0.5) lit straight down: the sun
    light the source scatters once is exactly what the beam loses (1 - T), and
    the diffusion solve sends all of it out through the faces: reflected +
    transmitted (diffuse and uncollided) = incident, up to the solver's
    residual. The finite-volume balance makes that exact: what is missing is
    the sum of the last solve's residual ``b - A phi`` over the cells, at most
    ``||r|| sqrt(N) V`` with ``||r||`` the CG's stopping point."""
    sc = _scene(density=10.0, albedo=1.0, phase=PhaseSpec("hg", g=0.5), source="slab",
                light=LightSpec(direction=(0.0, -1.0, 0.0)))
    sc = Scene(**{**sc.__dict__, "volume": VolumeSpec(source="slab", resolution=(16, 4, 16),
                                                     size=(2.0, 0.2, 2.0))})
    medium = prepare_medium(sc)
    grid = diffusion_grid(medium.box_min, medium.box_max, 16)
    sig_t, alb = cd.coarse_medium(grid, medium)
    q0 = cd.sun_source(grid, medium, sc, float(min(medium.voxel_size)))
    V = float(np.prod(grid.h))
    area = 2.0 * 2.0
    tau = 10.0 * 0.2
    assert q0[0].sum() * V == pytest.approx(area * (1 - math.exp(-tau)), rel=1e-6)
    g = 0.5
    phi, _, info = cd.solve_diffusion(grid, sig_t, alb, q0, g, (0, -1, 0), name)
    q1n = tuple(q0[0] * g * w for w in (0.0, -1.0, 0.0))
    D = info["D"][0]
    out = cd.boundary_outflow(grid, D, phi[0], q1n)
    total = sum(out.values()) + area * math.exp(-tau)
    A, b = cd.diffusion_operator(grid, D, np.zeros(grid.shape), q0[0], q1n)
    r = b - A @ phi[0].ravel()
    assert total - area == pytest.approx(-r.sum() * V, rel=1e-6, abs=1e-12)
    assert abs(total - area) <= np.linalg.norm(r) * math.sqrt(r.size) * V
    assert np.linalg.norm(r) <= 1.01 * info["residual"][0] * np.linalg.norm(b)
    assert abs(total - area) <= 5e-3 * area, out
    assert out["-y"] > out["+y"] > 0            # g = 0.5: more goes on than back


# --- convergence with the grid ----------------------------------------------------

def _held_power(sc, medium, n, name):
    grid = diffusion_grid(medium.box_min, medium.box_max, n)
    sig_t, alb = cd.coarse_medium(grid, medium)
    q0 = cd.sun_source(grid, medium, sc, float(min(medium.voxel_size)))
    phi, _, _ = cd.solve_diffusion(grid, sig_t, alb, q0, 0.3, sc.light.direction, name)
    return float(phi[0].sum() * np.prod(grid.h))


def test_fluence_converges_with_the_grid():
    """The power a lit homogeneous cube (tau 4 across, albedo 0.95) holds as
    fluence, sum(phi) V, as the grid is refined. Classic diffusion at 8, 16
    and 32 cells converges at an observed order of 1.8 (measured; the
    cell-centred stencil is second order); with the Wilson limiter the
    differences at 4, 8, 16 shrink more slowly (measured order 0.35 then 0.8:
    the limiter reads |grad phi| / phi, first order at the Marshak boundary)."""
    sc = _scene(density=2.0, albedo=0.95, source="slab")
    sc = Scene(**{**sc.__dict__, "volume": VolumeSpec(source="slab", resolution=(16, 16, 16),
                                                     size=(2.0, 2.0, 2.0))})
    medium = prepare_medium(sc)
    t = [_held_power(sc, medium, n, "none") for n in (8, 16, 32)]
    order = math.log2(abs(t[1] - t[0]) / abs(t[2] - t[1]))
    assert order >= 1.5, (t, order)
    w = [_held_power(sc, medium, n, "wilson") for n in (4, 8, 16)]
    assert abs(w[2] - w[1]) < 0.9 * abs(w[1] - w[0]), w


# --- the furnace and no double counting ---------------------------------------------

def test_white_furnace_gives_one():
    """Albedo 1, ambient 1, background 1, sun off: 1 everywhere (the slicer's
    unshadowed ambient is already every order of scattering there, so
    diffusion adds nothing without the sun)."""
    sc = _scene(albedo=1.0, light=LightSpec(irradiance=(0.0, 0.0, 0.0), ambient=(1.0,) * 3),
                background=(1.0, 1.0, 1.0))
    for backend in ("numpy", "warp-cpu"):
        img = render(sc, "diffusion", backend).image
        assert np.allclose(img, 1.0, atol=1e-4), backend


def test_adds_only_what_shadowed_lacks():
    """diffusion - shadowed is the multiply-scattered part alone: zero for
    albedo 0 (nothing is scattered twice) and positive where light scatters."""
    black = _scene(albedo=0.0)
    assert np.array_equal(render(black, "diffusion").image, render(black, "shadowed").image)
    sc = _scene()
    ms = render(sc, "diffusion").image - render(sc, "shadowed").image
    assert ms.min() >= -1e-7 and ms.max() > 1e-3


# --- extremes ------------------------------------------------------------------------

EXTREMES = {
    "density 1e6": dict(density=3e6),
    "albedo 1": dict(albedo=1.0),
    "g 0.999": dict(phase=PhaseSpec("hg", g=0.999), albedo=1.0),
    "g -0.999": dict(phase=PhaseSpec("hg", g=-0.999), albedo=1.0),
    "one voxel": dict(res=1, grid=1),
    "grazing light": dict(light=LightSpec(direction=(1.0, -1e-4, 0.0))),
    "chromatic": dict(albedo=(1.0, 0.5, 0.0)),
}


#: how far the twins may differ (relative to the image's peak), where not 1e-3
TWIN_TOLERANCE = {
    # float32 positions: 1e-7 world units of rounding are 0.3 optical depths at
    # sigma_t 3e6, so Warp's shadow march and first stratum differ from float64:
    # the twins agree in size only (measured 5% to 78% of the peak apart, moved
    # by unrelated changes to the Warp sampler's arithmetic)
    "density 1e6": 1.0,
    # where light streams (sigma_s (1 - g) ~ 0) the lagged-D iteration does not
    # settle (phi still changes 15-25% a step at step 40): the twins stop at
    # different iterates of the same bounded cycle
    "g 0.999": 0.5,
}
#: where the twins agree in size only, how far their image totals may differ
#: (relative): measured 0.21 (density 1e6) and 0.044 (g 0.999), 2026-12-24;
#: elsewhere the pixel tolerance above holds and 1e-3 here with it. So a twin
#: that adds nothing (an all-zero image) fails every case.
TWIN_TOTAL = {"density 1e6": 0.4, "g 0.999": 0.15}


@pytest.mark.parametrize("case", EXTREMES)
def test_extremes_are_finite_and_bounded(case):
    """Finite, non-negative and at most ``4 E / pi`` added to ``shadowed``:
    a white surface under irradiance E sends radiance E / pi, and the P1 term
    at most quadruples the isotropic share where |E| <= phi (the limiter's
    bound; the source's first moment may exceed it, so the bound is checked
    here, not implied); CPU and Warp agree (:data:`TWIN_TOLERANCE` says where
    less and why), and where they agree in size only their totals agree
    (:data:`TWIN_TOTAL`)."""
    sc = _scene(**EXTREMES[case])
    medium = prepare_medium(sc)
    ms_cpu, _ = cd.multiple_scattering(sc, medium)
    ms_warp, _ = gd.multiple_scattering(sc, medium, "cpu")
    for ms in (ms_cpu, ms_warp):
        assert np.all(np.isfinite(ms)) and ms.min() >= 0.0
        assert ms.max() <= 4.0 / math.pi, ms.max()
    scale = max(float(np.abs(ms_cpu).max()), 1e-12)
    assert np.abs(ms_cpu - ms_warp).max() <= TWIN_TOLERANCE.get(case, 1e-3) * scale + 1e-7
    total_cpu = float(np.sum(ms_cpu, dtype=np.float64))
    total_warp = float(np.sum(ms_warp, dtype=np.float64))
    assert total_cpu > 0.0 and abs(total_warp / total_cpu - 1.0) <= TWIN_TOTAL.get(case, 1e-3), \
        (total_cpu, total_warp)


# --- CPU reference against the Warp twin, stage by stage --------------------------

def test_cpu_and_warp_agree_stage_by_stage():
    """Every stage on a 16^3 cloud with an RGB albedo, on a 10^3 grid: the
    coarse medium and the source to float32 rounding, the fluence and flux to
    the solver's tolerance, the image to 1e-4."""
    sc = _scene(source="cloud", albedo=(0.95, 0.8, 0.6), density=6.0, grid=10)
    medium = prepare_medium(sc)
    grid = diffusion_grid(medium.box_min, medium.box_max, 10)
    step = float(min(medium.voxel_size))
    m = upload_medium(medium, "cpu")
    sig_c, alb_c = cd.coarse_medium(grid, medium)
    sig_w, alb_w = gd.coarse_medium(grid, medium, m, "cpu")
    _close(sig_c, sig_w.numpy(), 1e-5)
    _close(alb_c, alb_w.numpy(), 1e-5)
    q_c = cd.sun_source(grid, medium, sc, step)
    q_w = gd.sun_source(grid, medium, m, sc, step, "cpu")
    _close(q_c, q_w.numpy(), 1e-5)
    g = 0.3
    phi_c, flux_c, info_c = cd.solve_diffusion(grid, sig_c, alb_c, q_c, g, sc.light.direction)
    phi_w, flux_w, info_w = gd.solve_diffusion(grid, sig_w, alb_w, q_w, g, sc.light.direction,
                                               device="cpu")
    assert info_c["outer"] == info_w["outer"]
    _close(phi_c, phi_w.numpy(), 1e-4)
    for k in range(3):
        _close(flux_c[k], flux_w[k].numpy(), 1e-4, scale=float(np.abs(phi_c).max()))
    img_c = cd.eye_march(sc, medium, grid, phi_c, flux_c, g)
    img_w = gd.eye_march(sc, medium, m, grid, phi_w, flux_w, g, device="cpu").fetch()
    _close(img_c, img_w, 1e-4)
    full_c = render(sc, "diffusion", "numpy").image
    full_w = render(sc, "diffusion", "warp-cpu").image
    _close(full_c, full_w, 2e-3)


def _close(cpu: np.ndarray, warp: np.ndarray, rel: float, scale=None):
    """``warp`` ``(..., 3)`` channel-last against ``cpu`` channel-first, or alike."""
    warp = np.asarray(warp, np.float64)
    if cpu.shape != warp.shape:
        warp = np.moveaxis(warp, -1, 0)
    scale = scale or max(float(np.abs(cpu).max()), 1e-30)
    assert np.abs(cpu - warp).max() <= rel * scale, np.abs(cpu - warp).max() / scale


def test_solve_is_cached_for_a_moving_camera():
    """A second frame from another camera under the same light reuses the
    solve (counted), a new light direction solves again: the solves live in
    the medium's resident state."""
    from gpu_warp.resident import WarpResident
    sc = _scene()
    medium = prepare_medium(sc)
    state = WarpResident(medium, "cpu")
    _, a = gd.multiple_scattering(sc, medium, "cpu", state=state)
    moved = Scene(**{**sc.__dict__, "camera": CameraSpec(position=(4.0, 0.0, 0.0), width=16,
                                                         height=16)})
    _, b = gd.multiple_scattering(moved, medium, "cpu", state=state)
    relit = Scene(**{**sc.__dict__, "light": LightSpec(direction=(1.0, 0.0, 0.0))})
    _, c = gd.multiple_scattering(relit, medium, "cpu", state=state)
    assert (a["cached"], b["cached"], c["cached"]) == (False, True, False)


def test_a_medium_of_nothing_renders_black():
    """An empty box: no source, phi = 0, nothing added (no 0/0)."""
    sig = np.zeros((4, 4, 4), np.float32)
    medium = GridMedium(sig, (-1, -1, -1), (1, 1, 1))
    sc = _scene()
    ms, st = cd.multiple_scattering(sc, medium)
    assert np.all(ms == 0.0) and np.all(st["fluence"] == 0.0)


def test_a_thin_axis_gets_cells_as_far_as_its_voxels_go():
    """A slab 0.4 thick in a 3-wide box, 16x8x16 voxels: 16 cells along its
    long sides gave it 2 across; now MIN_AXIS_CELLS (8) of them, or its voxels
    where it has fewer (4)."""
    from volgi.diffusion_grid import MIN_AXIS_CELLS, medium_grid
    thin = GridMedium(sigma_t=np.ones((16, 4, 16), np.float32), box_min=(-1.5, -0.2, -1.5),
                      box_max=(1.5, 0.2, 1.5), albedo_const=(0.9, 0.9, 0.9))
    assert medium_grid(thin, 32).shape == (16, 4, 16)         # (z, y, x): all 4 voxels
    slab = GridMedium(sigma_t=np.ones((16, 8, 16), np.float32), box_min=(-1.5, -0.2, -1.5),
                      box_max=(1.5, 0.2, 1.5), albedo_const=(0.9, 0.9, 0.9))
    assert medium_grid(slab, 32).shape == (16, MIN_AXIS_CELLS, 16)


def test_the_held_out_slab_lit_from_behind_against_its_reference():
    """The held-out calibration slab lit from behind (tau 7.2 across, albedo
    0.81, g 0.35), against its committed 8192-spp pathtrace reference
    (bench/results/calibration/references.npz; noise floor 0.079): with 2
    cells across the slab the transmitted light came out 2x too bright (rel
    L2 0.99); with 8, 0.15."""
    from bench.calibration_sets import generated_set
    from bench.heldout import _reference
    sc = next(s for s in generated_set("test") if s.name == "test05_slab_behind")
    ref, _ = _reference(sc.name)
    img = render(sc, "diffusion", "warp-cpu").image
    err = np.linalg.norm(img - ref) / np.linalg.norm(ref)
    assert err < 0.2 and 0.8 < img.mean() / ref.mean() < 1.2, (err, img.mean() / ref.mean())
