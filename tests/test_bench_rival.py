"""Tests of the bench's rival rows, noise floor, temporal stability and contact sheets.

The rival is the path tracer at a few samples per pixel, raw and denoised
(``bench.presets.RIVALS``); the noise floor is the relative L2 of the
reference's standard error (``measure.metrics.noise_rel_l2``); the stability
column is the relative L2 between two renders that differ only in seed
(``bench.stability``).

Expected values come from closed forms (the floor of a ramp image with a
constant standard error; quadrature of independent errors), from definitions
(two identical frames differ by exactly 0) and from the registries (the path
tracers run on Warp backends only). No test asserts on timing.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from measure import metrics as bm


def _tiny_scene(size=12):
    from volgi.scene import CameraSpec, Scene, VolumeSpec
    return Scene(name="tiny", volume=VolumeSpec(source="sphere", resolution=(8, 8, 8)),
                 camera=CameraSpec(width=size, height=size))


# --- the matrix -------------------------------------------------------------------
def test_rival_runs_in_the_matrix():
    """Rival rows: on the backends the registry runs them on, once per spp, at the
    reference's path depth, without a full-pipeline twin; both presets carry them."""
    from bench import presets
    from bench.config import BenchConfig, SceneCase
    from bench.matrix import build_runs
    from volgi.registry import METHODS

    assert presets.RIVALS == ("pathtrace", "pathtrace_oidn")
    for p in (presets.QUICK, presets.FULL):
        assert set(presets.RIVALS) <= set(p.methods)
        assert tuple(p.sweep["spp"]) == presets.RIVAL_SPP == (1, 2, 4, 8, 16, 64)
    cfg = BenchConfig(out=".", methods=presets.MODES + presets.RIVALS,
                      backends=("numpy", "warp-cpu"), sweep=dict(presets.FULL_SWEEP),
                      sweep_mode="axes", ref_max_depth=32)
    runs = build_runs([SceneCase("tiny", _tiny_scene(), "h")], cfg)
    rivals = [r for r in runs if r.method in presets.RIVALS]
    assert {r.role for r in rivals} == {"rival"} and {r.backend for r in rivals} == {"warp-cpu"}
    for m in presets.RIVALS:
        assert all(r.backend in METHODS[m].backends for r in rivals if r.method == m)
        spp = sorted(r.settings_dict["spp"] for r in rivals if r.method == m)
        assert spp == list(presets.RIVAL_SPP)
    assert all(r.settings_dict == {"spp": r.settings_dict["spp"], "max_depth": 32} for r in rivals)
    assert not [r for r in runs if r.method in presets.RIVALS and r.role == "full_features"]
    # the slicers keep their sweep and gain no spp
    assert not [r for r in runs if r.method in presets.MODES and "spp" in r.settings_dict]


# --- the noise floor --------------------------------------------------------------
class TestNoiseFloor:
    def test_closed_form_of_a_ramp(self):
        """ref = k (k = 1..n in every channel), std = s: the floor is
        s sqrt(n) / sqrt(n (n + 1) (2n + 1) / 6)."""
        n, s = 48, 0.25
        ref = np.repeat(np.arange(1, n + 1, dtype=np.float64)[:, None], 3, axis=1)
        ref = ref.reshape(6, 8, 3)                                  # (H, W, 3)
        expected = s * math.sqrt(n) / math.sqrt(n * (n + 1) * (2 * n + 1) / 6)
        assert bm.noise_rel_l2(ref, np.full_like(ref, s)) == pytest.approx(expected, rel=1e-12)

    def test_flags_and_quadrature(self):
        assert bm.at_noise_floor(0.199, 0.1) and not bm.at_noise_floor(0.201, 0.1)
        assert bm.at_noise_floor(0.1, None) is None and bm.at_noise_floor(None, 0.1) is None
        assert bm.noise_debiased(0.05, 0.03) == pytest.approx(0.04)
        assert bm.noise_debiased(0.02, 0.03) == 0.0 and bm.noise_debiased(0.2, None) == 0.2

    def test_measured_error_holds_the_floor_in_quadrature(self):
        """Test 2 % too bright against a reference with Gaussian noise of floor f:
        the measured error is sqrt(0.02^2 + f^2) and the debiased one 0.02, to
        the sampling spread of ||noise||^2 (relative sqrt(2 / N), N = 3 H W)."""
        rng = np.random.default_rng(5)
        truth = 1.0 + rng.random((64, 64, 3))
        sigma = 0.03 * truth
        ref = truth + sigma * rng.standard_normal(truth.shape)
        f = bm.noise_rel_l2(ref, sigma)
        e = bm.rel_l2(ref, truth * 1.02)
        tol = 4 * math.sqrt(2 / truth.size)
        assert e == pytest.approx(math.hypot(0.02, f), rel=tol)
        assert bm.noise_debiased(e, f) == pytest.approx(0.02, rel=0.1)

    def test_scorer_writes_the_floor_on_every_row(self):
        from bench.scoring import Scorer
        from measure.timing import Clock

        ref = np.ones((8, 8, 3))
        sc = Scorer(Clock())
        sc.refs[("s", "pathtrace")] = (ref, np.full_like(ref, 0.05), None)
        near, far = {}, {}
        sc.score("s", "pathtrace_oidn", ref * 1.08, near)
        sc.score("s", "pathtrace_oidn", ref * 1.3, far)
        assert near["noise_floor"] == pytest.approx(0.05) == far["noise_floor"]
        assert near["pt_at_noise_floor"] and not far["pt_at_noise_floor"]
        assert near["pt_rel_l2_debiased"] == pytest.approx(math.sqrt(0.08 ** 2 - 0.05 ** 2))


# --- temporal stability -------------------------------------------------------------
def test_stability_fields_and_seeds():
    from bench.stability import SEED_MODULUS, frame_seeds, reference_stability, stability_fields

    img = np.random.default_rng(0).random((4, 5, 3))
    assert stability_fields(img, img.copy())["stability_rel_l2"] == 0.0
    assert stability_fields(img, img * 1.1)["stability_rel_l2"] == pytest.approx(0.1)
    timed, warm = frame_seeds(7)
    assert len({7, timed, warm}) == 3        # neither frame reuses the reference's samples
    assert all(0 <= s < SEED_MODULUS for s in frame_seeds(SEED_MODULUS - 1))
    ref = reference_stability("pathtrace", 0.05)
    assert ref["stability_rel_l2"] is None and ref["stability_expected"] == pytest.approx(
        0.05 * math.sqrt(2)) and "not rendered twice" in ref["stability_note"]


def test_rival_rows_and_stability_in_a_tiny_bench(tmp_path):
    """A real tiny run: the rival rows appear (Warp's CPU device only, each spp,
    the denoiser's time split recorded), are scored against the reference with
    its noise floor, and join the time-to-error table; the stability column is 0
    exactly for the deterministic slicer and > 0 for the 2-spp path tracer, whose
    two frames differ in seed."""
    pytest.importorskip("pyoidn")
    from bench.runner import Bench, BenchConfig

    cfg = BenchConfig(out=tmp_path, scenes=[_tiny_scene()],
                      methods=("shadowed", "pathtrace", "pathtrace_oidn"),
                      backends=("numpy", "warp-cpu"), sweep={"slices": (8,), "spp": (1, 2)},
                      repeat=1, ref_spp=16, ref_max_depth=4, peers=(), progress=False,
                      features_check=False)
    Bench(cfg).run()
    rows = json.loads((tmp_path / "results.json").read_text())["rows"]
    rivals = [r for r in rows if r["role"] == "rival"]
    assert all(r["status"] == "ok" for r in rivals), [r["reason"] for r in rivals]
    assert sorted((r["method"], r["settings"]["spp"]) for r in rivals) == \
        [("pathtrace", 1), ("pathtrace", 2), ("pathtrace_oidn", 1), ("pathtrace_oidn", 2)]
    assert {r["backend"] for r in rivals} == {"warp-cpu"}
    floor = next(r for r in rows if r["role"] == "reference" and r["method"] == "pathtrace")
    assert floor["noise_rel_l2"] > 0 and floor["stability_rel_l2"] is None
    for r in rivals:
        assert r["ref_name"] == "pathtrace" and r["pt_rel_l2"] > 0
        assert r["noise_floor"] == pytest.approx(floor["noise_rel_l2"])
        assert r["settings"]["max_depth"] == 4 and r["seed"] not in r["stability_seeds"][1:]
    den = [r for r in rivals if r["method"] == "pathtrace_oidn"]
    assert all(r["denoise_seconds_median"] > 0 and r["pathtrace_seconds_median"] > 0 for r in den)
    slicer = [r for r in rows if r["method"] == "shadowed" and r["role"] == "mode"]
    assert slicer and all(r["stability_rel_l2"] == 0.0 for r in slicer)
    raw2 = next(r for r in rivals if r["method"] == "pathtrace" and r["settings"]["spp"] == 2)
    assert raw2["stability_rel_l2"] > 0 and raw2["stability_seeds"][0] != raw2["stability_seeds"][1]
    report = (tmp_path / "report.md").read_text()
    assert "### The rival" in report and "| tiny | pathtrace_oidn (rival) |" in report
    assert "## The reference's noise floor" in report and "flicker" in report
    assert (tmp_path / "contact_sheet.png").exists()


# --- contact sheets ---------------------------------------------------------------------
def _sheet_rows(out):
    """A scene's rows and images: the truth with its std error, raymarch_single, a
    mode scored against it, and the rival raw and denoised."""
    from volgi.imageio import save_npy

    rng = np.random.default_rng(1)
    truth = 0.2 + rng.random((10, 12, 3))                     # (H, W, 3)
    noisy = truth + 0.3 * rng.standard_normal(truth.shape)
    images = {"ref_pathtrace": truth, "ref_raymarch_single": truth * 0.7,
              "shadowed": truth * 0.75, "pathtrace_4": noisy, "pathtrace_oidn_4": truth * 1.03}
    for stem, img in images.items():
        save_npy(out / "images" / f"{stem}.npy", np.abs(img).astype(np.float32))
    save_npy(out / "images" / "ref_pathtrace.std.npy", np.full_like(truth, 0.02, np.float32))
    row = lambda role, method, stem, **kw: dict(status="ok", role=role, method=method,  # noqa: E731
                                                backend="warp-cpu", npy=f"images/{stem}.npy", **kw)
    return [row("reference", "pathtrace", "ref_pathtrace", noise_rel_l2=0.02),
            row("reference", "raymarch_single", "ref_raymarch_single", ref_name="pathtrace",
                pt_rel_l2=0.3),
            row("mode", "shadowed", "shadowed", ref_name="raymarch_single", ref_rel_l2=0.07,
                pt_rel_l2=0.25, settings={"slices": 8}, settings_str="slices=8"),
            row("rival", "pathtrace", "pathtrace_4", ref_name="pathtrace", pt_rel_l2=0.4,
                settings={"spp": 4}),
            row("rival", "pathtrace_oidn", "pathtrace_oidn_4", ref_name="pathtrace",
                pt_rel_l2=0.03, settings={"spp": 4}, pt_at_noise_floor=True)]


def test_contact_sheet_has_the_truth_the_rival_and_an_error_row(tmp_path):
    """Columns: truth, denoised rival, raw rival at its spp, raymarch_single, mode;
    under every column an error map against the truth (the truth's own std
    error under it), and under the mode its error against its primary reference;
    the error maps are |dL| * exposure, and the PNG is not blank."""
    import matplotlib.image as mpimg

    from bench import contact

    rows = _sheet_rows(tmp_path)
    panels = contact.sheet_panels(tmp_path, rows, exposure=0.5)
    assert [(p.row["role"], p.row["method"]) for p in panels] == [
        ("reference", "pathtrace"), ("rival", "pathtrace_oidn"), ("rival", "pathtrace"),
        ("reference", "raymarch_single"), ("mode", "shadowed")]
    assert all(p.heats[0][0] is not None for p in panels)
    truth = np.load(tmp_path / "images" / "ref_pathtrace.npy")
    mode = np.load(tmp_path / "images" / "shadowed.npy")
    np.testing.assert_allclose(panels[4].heats[0][0], np.abs((mode - truth) @ bm.LUMINANCE) * 0.5,
                               rtol=1e-6)
    np.testing.assert_allclose(panels[0].heats[0][0], 0.02 * 0.5, rtol=1e-5)
    assert panels[4].heats[1][0] is not None and panels[1].heats[1][0] is None
    assert "at noise floor" in panels[1].heats[0][1]
    png = mpimg.imread(contact.contact_sheet(tmp_path, "s", rows, exposure=0.5))
    assert png[..., :3].std() > 0.05     # images, maps and colour bar, not a blank page
    summary = contact.summary_sheet(tmp_path, {"s": (rows, 0.5)}, tmp_path / "sheet.png")
    assert mpimg.imread(summary)[..., :3].std() > 0.05
