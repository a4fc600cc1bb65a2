"""``photon_grid`` with the exact eye phase (``eye_phase="exact"``, issue 30).

Each deposit carries the phase function from the photon's direction towards
the camera, so the eye pass needs no lobe. Expected values: the isotropic
phase's closed form (``1 / 4 pi`` whatever the directions: the exact deposit
is the isotropic lobe's, photon for photon); the path tracer's unbiased
multiply-scattered share for the peaked phases a lobe cannot hold; a
converged reference of the held-out cloud lit from behind (committed); the
NumPy twin against the Warp one on the same grid (stage 2) and in
distribution (stage 1).
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from skimage.metrics import normalized_root_mse

import cpu_reference.photon_grid as cpu_pg
import gpu_warp.photon_grid as warp_pg
from volgi.errors import MethodError
from volgi.render import Renderer, render
from volgi.scene import CameraSpec, LightSpec, PhaseSpec

from .devices import DEVICES, NO_CUDA
from .test_photon_grid import EXTREMES, _pathtrace_ms, ms_part, sphere

ROOT = Path(__file__).resolve().parents[1]
#: the render backends of a Warp device
WARP = {"cpu": "warp-cpu", "cuda:0": "warp-cuda"}
TEST02_REFERENCE = ROOT / "bench/results/orders/test02_cloud_behind_32_reference.npz"


@pytest.mark.parametrize("backend", ["numpy", "warp-cpu",
                                     pytest.param("warp-cuda", marks=NO_CUDA)])
def test_isotropic_exact_deposits_are_the_isotropic_lobe(backend):
    """With an isotropic phase every deposit's phase is ``1 / 4 pi``, so the
    exact eye phase's image is the isotropic in-scattering's (``lobe=False``,
    one grid set) for the same photons, to float32 rounding."""
    sc = sphere(phase=PhaseSpec("isotropic"))
    kw = dict(photons=6000, grid=8, seed=3)
    exact = render(sc, "photon_grid", backend, eye_phase="exact", **kw).image
    iso = render(sc, "photon_grid", backend, lobe=False, lobes=1, **kw).image
    ms = iso - render(sc, "shadowed", backend).image
    assert ms.max() > 0.0
    np.testing.assert_allclose(exact, iso, rtol=2e-5, atol=1e-7 * float(iso.max()))


@pytest.mark.parametrize("g", [0.999, -0.999, 0.9])
def test_peaked_phases_are_within_the_path_tracers_bounds(g):
    """Where one lobe a cell cannot hold the radiance (HG g -> +-1: the lobe's
    bound had to be the isotropic medium's, ``test_photon_grid``'s extremes),
    the exact eye phase's multiply-scattered share is within [0.5x, 2x] of the
    path tracer's with the true phase, 4 standard errors either way."""
    sc = sphere(size=8, phase=PhaseSpec("hg", g=g))
    img = render(sc, "photon_grid", "warp-cpu", photons=8000, grid=8, eye_phase="exact").image
    assert np.all(np.isfinite(img)) and img.min() >= 0.0
    ms = float((img - render(sc, "shadowed", "warp-cpu").image)[..., 0].mean())
    pt, err = _pathtrace_ms(sc)
    assert 0.5 * pt - err <= ms <= 2.0 * pt + err, (ms, pt, err)


@pytest.mark.parametrize("backend", ["numpy", "warp-cpu"])
@pytest.mark.parametrize("case", [c for c in EXTREMES if not c.startswith("g_")])
def test_extremes_stay_finite(case, backend):
    """``test_photon_grid``'s extremes with the exact eye phase (the peaked
    phases above): finite and non-negative, and albedo 0 adds exactly nothing;
    the NumPy reference refuses the x1e6 density in one line, as with the lobe."""
    sc = sphere(size=8, **EXTREMES[case])
    if case == "density_x1e6" and backend == "numpy":
        with pytest.raises(MethodError, match="medium.density_scale"):
            render(sc, "photon_grid", backend, eye_phase="exact")
        return
    img = render(sc, "photon_grid", backend, photons=4000, grid=8, eye_phase="exact").image
    assert np.all(np.isfinite(img)) and img.min() >= 0.0
    if case == "albedo_0":
        assert np.array_equal(img, render(sc, "shadowed", backend).image)


@pytest.mark.parametrize("device", DEVICES)
def test_cpu_reference_and_warp_agree_in_distribution(device):
    """Stage 1 with the exact eye phase: the two backends' multiply-scattered
    parts differ by at most 1.5x the seed-to-seed spread of either, and their
    means agree within 3% (a forward HG, a perspective camera off the light)."""
    cam = CameraSpec(position=(1.5, 0.8, 3.5), target=(0.0, 0.0, 0.0), width=12, height=12)
    sc = sphere(phase=PhaseSpec("hg", g=0.7), camera=cam)
    kw = dict(photons=20000, grid=8, eye_phase="exact")
    w1, w2 = (ms_part(sc, WARP[device], seed=s, **kw) for s in (1, 2))
    c1, c2 = ms_part(sc, "numpy", seed=1, **kw), ms_part(sc, "numpy", seed=2, **kw)
    spread = max(normalized_root_mse(w1, w2), normalized_root_mse(c1, c2))
    assert normalized_root_mse(w1, c1) < 1.5 * spread
    assert abs(float(w1.mean() + w2.mean()) / float(c1.mean() + c2.mean()) - 1.0) < 0.03


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("ortho", [False, True])
def test_eye_pass_stage_agrees_on_the_same_grid(ortho, device):
    """Stage 2 alone, fed the NumPy twin's exact grid: the Warp eye pass
    matches the NumPy one to float32 rounding (chromatic albedo), for a
    perspective and an orthographic camera."""
    import warp as wp

    from gpu_warp.resident import WarpResident
    from volgi.photon_grid import PhotonGrids, PhotonSettings
    from volgi.transfer_functions import prepare_medium
    cam = CameraSpec(position=(0.5, 0.4, 3.0), target=(0.0, 0.0, 0.0), width=12, height=12,
                     type="orthographic" if ortho else "perspective", extent=2.2)
    sc = sphere(phase=PhaseSpec("hg", g=0.6), camera=cam)
    sc = dataclasses.replace(sc, medium=dataclasses.replace(sc.medium, albedo=(0.9, 0.6, 0.3)))
    medium = prepare_medium(sc)
    settings = PhotonSettings(photons=5000, grid=8, lobes=1, eye_phase="exact")
    g = cpu_pg.trace_photons(sc, medium, settings, 5000, 3)
    cpu = cpu_pg.eye_pass(sc, medium, g, settings)
    up = PhotonGrids(*(wp.array(a.astype(np.float32), dtype=wp.vec3 if a.ndim == 4 else float,
                                device=device) for a in (g.C, g.D, g.W2, g.M)))
    warp = warp_pg.eye_image(sc, WarpResident(medium, device), up, settings)
    assert cpu.max() > 0 and normalized_root_mse(cpu, warp) < 1e-4


def test_the_grid_follows_the_camera():
    """The exact grid is built again when a perspective camera moves (the
    lobe's stays, test_photon_grid), and refreshed by a subset under
    ``refresh``; an orthographic camera moved along its own image plane keeps
    its direction, so its grid is kept."""
    rd = Renderer(sphere(), "warp-cpu")
    kw = dict(photons=4000, grid=8, eye_phase="exact")

    def how(cam, **more):
        return rd.render("photon_grid", scene=sphere(camera=cam), **kw, **more).info["photon_pass"]

    persp = [CameraSpec(position=(x, 0.5, 4.0), target=(0.0, 0.0, 0.0), width=8, height=8)
             for x in (0.0, 1.0, 1.0)]
    assert [how(c) for c in persp] == ["built", "built", "cached"]
    assert [how(c, refresh=0.25) for c in persp[:2]] == ["built", "refreshed"]
    ortho = [CameraSpec(position=(x, 0.5, 4.0), target=(x, 0.5, 0.0), width=8, height=8,
                        type="orthographic", extent=2.0) for x in (0.0, 0.7)]
    assert [how(c) for c in ortho] == ["built", "cached"]


def test_a_bad_eye_phase_is_a_one_line_error():
    with pytest.raises(MethodError, match=r"^photon_grid: eye_phase: expected one of lobe, exact"):
        render(sphere(size=4), "photon_grid", "warp-cpu", eye_phase="view")
    with pytest.raises(MethodError, match="photon_grid: eye_phase"):
        render(sphere(size=4), "photon_grid", "numpy", eye_phase=1)


@pytest.mark.parametrize("device", DEVICES)
def test_the_held_out_cloud_lit_from_behind_within_ten_percent(device):
    """Issue 30's one held-out miss: ``test02_cloud_behind`` (HG g 0.887, lit
    from behind, the camera 30 degrees off the light), 32x32, against its
    committed reference (``pathtrace`` at 65,536 spp, noise floor 0.016; made
    by ``python -m bench.orders``, see the file's ``made_by``). The lobe stays
    near 0.17 however many photons (a bias: its orders 3+ are 1.14x too bright
    there); the exact eye phase converges. Measured on this CPU at 2^22
    photons, grid 32, three seeds: exact 0.054-0.055, lobe 0.165-0.170."""
    from bench.orders import scene_and_medium
    sc, _ = scene_and_medium("test02_cloud_behind", 32)
    with np.load(TEST02_REFERENCE) as z:
        ref = z["image"].astype(np.float64)
    rd = Renderer(sc, WARP[device])
    err = {}
    for phase in ("exact", "lobe"):
        img = np.asarray(rd.render("photon_grid", photons=1 << 22, grid=32, eye_phase=phase,
                                   seed=0).image, np.float64)
        err[phase] = np.linalg.norm(img - ref) / np.linalg.norm(ref)
    assert err["exact"] <= 0.08 and err["lobe"] >= 0.13, err
