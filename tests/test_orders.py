"""The error by scattering order (:mod:`bench.orders`, issue 30).

Expected values come from the path tracer: converged references at
``max_depth`` 1, 2 and full, each on its own seeds, and an independently
seeded full render; the tolerances say where they come from. Tiny scenes (a
16^3 homogeneous sphere at 16x16 pixels), references cached per test session.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from bench.orders import (STREAMS, STUDY, depth_references, photon_grid_split, reference_split,
                          scene_and_medium, scene_names, score, split_from_depths)
from bench.orders_lobes import two_lobes_split
from bench.orders_table import HEADER, ORDER_PARTS, compact_table, load_order_rows
from bench.study import main
from bench.report import orders_lines
from bench.report_html import orders_html
from measure.reference_cache import converged_reference
from volgi.render import Renderer
from volgi.scene_io import scene_from_dict

#: each depth's reference is converged to this noise floor (relative L2 of its
#: standard error); the order parts' floors are then 0.01-0.04
TARGET = 0.01
MAX_SPP = 16384


def tiny_sphere():
    """A homogeneous sphere (16^3 voxels, tau 3.2 across, albedo 0.9, HG 0.3)
    lit from the side, 16x16 pixels, paths of at most 16 scatterings."""
    return scene_from_dict({
        "name": "orders_tiny_sphere", "volume": {"source": "sphere", "resolution": 16},
        "medium": {"density_scale": 2.0, "albedo": 0.9, "phase": {"type": "hg", "g": 0.3}},
        "light": {"direction": [1.0, -0.3, 0.0], "irradiance": 2.0},
        "camera": {"position": [0.0, 0.0, 4.0], "target": [0.0, 0.0, 0.0], "fov": 36.0,
                   "width": 16, "height": 16},
        "render": {"slices": 64, "light_buffer": 32, "taps": 4, "max_depth": 16}})


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    cache = tmp_path_factory.mktemp("orders_cache")
    scene = tiny_sphere()
    rd = Renderer(scene, "warp-cpu")
    refs = depth_references(scene, rd.medium, "warp-cpu", TARGET, MAX_SPP, cache)
    return scene, rd, refs, cache


def test_split_is_the_differences_of_the_depths():
    """Closed form: the parts are d1, d2 - d1, full - d2 (and 2+ = full - d1);
    independent standard errors add in quadrature."""
    d1, d2, full = np.full((2, 2, 3), 1.0), np.full((2, 2, 3), 1.5), np.full((2, 2, 3), 2.25)
    s = split_from_depths(d1, d2, full, 0.3 * d1, 0.4 * d1, 0.5 * d1)
    assert [float(s.parts[o][0, 0, 0]) for o in ORDER_PARTS] == [1.0, 0.5, 0.75, 1.25, 2.25]
    assert np.allclose(s.std["2"], 0.5) and np.allclose(s.std["3+"], np.hypot(0.5, 0.4))
    rows = score(s, s)
    assert [r["rel_l2"] for r in rows] == [0.0] * 5
    assert sum(r["ref_share"] for r in rows if r["order"] in ("1", "2", "3+")) == pytest.approx(1.0)


def test_orders_sum_to_an_independent_full_render(case):
    """The three parts (from independent streams) summed against a full render
    on a fourth stream: their difference is noise of the two full images'
    standard errors: mean z within 4 / sqrt(n) and chi^2 / n within 1 +- 0.5
    (n = 124 lit pixels: 4 sigma of chi^2 / n is 4 sqrt(2 / n) = 0.51; measured
    z mean 0.16, chi^2 / n 1.01). Every part is non-negative within 4 sigma."""
    scene, rd, refs, cache = case
    split = reference_split(refs)
    total = split.parts["1"] + split.parts["2"] + split.parts["3+"]
    check = converged_reference(scene, TARGET, max_spp=MAX_SPP, backend="warp-cpu",
                                cache_dir=cache, medium=rd.medium, stream=max(STREAMS.values()) + 1)
    sigma = np.hypot(split.std["all"], check.std_error)[..., 1]    # (H, W) green
    diff = (total - check.image)[..., 1]
    lit = sigma > 0
    assert lit.sum() > 100 and np.array_equal(diff[~lit], np.zeros(int((~lit).sum())))
    z = diff[lit] / sigma[lit]
    n = z.size
    assert abs(z.mean()) < 4.0 / np.sqrt(n), z.mean()
    assert abs(np.mean(z * z) - 1.0) < 0.5, np.mean(z * z)
    for o in ("2", "3+"):
        p, s = split.parts[o][..., 1], split.std[o][..., 1]
        assert p.sum() > 10.0 * np.sqrt(np.sum(s * s)), o
        assert np.mean(p < -4.0 * s) < 0.01, o


def test_photon_grid_order_1_is_the_slicers_single_scattering(case):
    """At ``max_depth`` 1 no photon deposits: the image is ``shadowed``'s."""
    scene, rd, _, _ = case
    one = rd.render("photon_grid", scene=scene.with_render(max_depth=1)).image
    np.testing.assert_allclose(one, rd.render("shadowed", scene=scene).image, rtol=1e-6, atol=0)


def test_photon_grid_order_2_against_the_path_tracers(case):
    """``photon_grid`` at 2^18 photons, grid 16: its order 2 against the path
    tracer's (``max_depth`` 2 minus 1). Tolerance: relative L2 at most 0.10
    (the issue's goal; measured 0.070 against an order-2 noise floor of 0.032,
    0.062 with the floor taken out) and the order's energy within 5% (the
    collision estimator is unbiased in energy: measured 1.01; the reference
    part's sum is known to 0.3%)."""
    scene, rd, refs, _ = case
    ref = reference_split(refs)
    rows = {r["order"]: r for r in score(ref, photon_grid_split(rd, scene, photons=1 << 18))}
    assert rows["2"]["noise"] < 0.05
    assert rows["2"]["rel_l2"] < 0.10, rows["2"]
    assert abs(rows["2"]["energy"] - 1.0) < 0.05, rows["2"]
    assert rows["2"]["ref_share"] == pytest.approx(0.25, abs=0.05)   # measured 0.254


def test_study_writes_the_table_and_the_report_shows_it(tmp_path):
    """The study into a bench folder (here one of no rows): rows for every
    part, ``orders.md``, and the bench report rewritten with the section (none
    without ``orders.json``)."""
    assert orders_lines(tmp_path) == [] and orders_html(tmp_path) == ""
    (tmp_path / "results.json").write_text(json.dumps({"meta": {}, "rows": []}))
    rc = main(STUDY, ["--scenes", "blob_side", "--size", "8", "--methods", "photon_grid",
               "--target-noise", "0.05", "--photons", "4096", "--no-figures",
               "--cache", str(tmp_path / "cache"), "--out", str(tmp_path)])
    assert rc == 0
    rows = load_order_rows(tmp_path)
    got = {(r["method"], r["order"]) for r in rows}
    assert got == {(m, o) for m in ("pathtrace", "photon_grid") for o in ORDER_PARTS}
    assert "| blob_side |" in (tmp_path / "orders.md").read_text()
    assert compact_table(rows).count("| blob_side |") == 1
    md = "\n".join(orders_lines(tmp_path))
    assert "## Error by scattering order" in md and "`photon_grid`" in md
    assert all(h in orders_html(tmp_path) for h in HEADER[:3])
    assert "## Error by scattering order" in (tmp_path / "report.md").read_text()
    assert 'id="orders-table"' in (tmp_path / "report.html").read_text()


def test_no_ambient_variants():
    """``no_ambient``: the built-ins with ambient light (frog, head), named
    ``<scene>_no_ambient``, with the ambient light off and nothing else changed."""
    names = scene_names("no_ambient")
    assert names == ["frog_no_ambient", "head_no_ambient"]
    scene, medium = scene_and_medium("head_no_ambient", 8)
    base, _ = scene_and_medium("head", 8)
    assert medium is None and scene.light.ambient == (0.0, 0.0, 0.0) and base.light.has_ambient
    assert scene.medium == base.medium and scene.camera == base.camera


def test_heldout_set_is_the_calibration_test_set():
    """``heldout``: the 15 ``calib-test`` scenes of :mod:`bench.calibration_sets`,
    at the asked size and otherwise as calibrated."""
    from bench.calibration_sets import generated_set
    names = scene_names("heldout")
    assert names == [sc.name for sc in generated_set("test")] and len(names) == 15
    scene, medium = scene_and_medium(names[2], 8)
    calib = generated_set("test")[2]
    assert medium is None and (scene.camera.width, scene.camera.height) == (8, 8)
    assert scene.medium == calib.medium and scene.light == calib.light


def test_two_lobes_lever_has_photon_grids_photons(case):
    """:mod:`bench.orders_lobes`: from ``photon_grid``'s own photons, so its
    order 1 and order 2 are ``photon_grid``'s (the same eye pass of the same
    grid: equal to float32 rounding), and its orders 3+ hold the same photon
    power (the energy of the two orders-3+ parts within 10% of each other: only
    the lobe differs)."""
    scene, rd, _, _ = case
    one = photon_grid_split(rd, scene, photons=1 << 14)
    two = two_lobes_split(rd, scene, photons=1 << 14)
    np.testing.assert_allclose(two.parts["1"], one.parts["1"], rtol=0, atol=0)
    np.testing.assert_allclose(two.parts["2"], one.parts["2"], rtol=1e-4, atol=1e-6)
    assert two.parts["3+"].sum() == pytest.approx(one.parts["3+"].sum(), rel=0.1)


def test_two_lobes_built_in_is_the_lever(case):
    """``photon_grid`` with ``lobes=2`` (built in: one trace into two grid
    sets, one eye pass summing two lobes) gives :mod:`bench.orders_lobes`'s
    split (two traces subtracted, two eye passes) to float32 rounding, every
    order; with ``lobes=1`` its orders 3+ differ (the one lobe)."""
    scene, rd, _, _ = case
    lever = two_lobes_split(rd, scene, photons=1 << 14)
    built = photon_grid_split(rd, scene, photons=1 << 14, lobes=2)
    one = photon_grid_split(rd, scene, photons=1 << 14, lobes=1)
    scale = float(np.abs(lever.parts["all"]).max())
    for o in ("1", "2", "3+", "all"):
        np.testing.assert_allclose(built.parts[o], lever.parts[o], rtol=0, atol=1e-5 * scale)
    assert np.abs(one.parts["3+"] - built.parts["3+"]).max() > 1e-3 * scale
