"""The pilot planner (:mod:`volgi.pilots`, issue 29): pilots are real renders,
a stated probability of 0.9 is met, an impossible budget is answered in one
line, the plan cache and the bad-input lines.

Expected values come from the renderer itself (a pilot's error is the error of
:func:`volgi.render.render` at the pilot's size, scored by scikit-image's
``normalized_root_mse``), from a path-traced reference of the full image, and
from the binomial distribution.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from skimage.metrics import normalized_root_mse

import measure  # noqa: F401  (registers the backends)
from bench.planner_pilots_eval import blob_scene
from volgi.errors import MethodError
from volgi.medium import GridMedium
from volgi.pilot_transfer import Transfer, load_transfer, p_meets
from volgi.pilot_truth import TruthPool
from volgi.pilots import PILOT_SEED, pilot_error, plan_with_pilots, transfer_input
from volgi.render import render, resident_renderer
from volgi_cli.main import main as volgi_main

QUICK = ("shadowed", "multiple", "photon_grid", "pathtrace", "pathtrace_oidn")


def _fresh(medium: GridMedium) -> GridMedium:
    """The same voxels in a new object: a renderer of its own, nothing kept."""
    return dataclasses.replace(medium, sigma_t=medium.sigma_t.copy())


def test_the_bound_skips_only_plans_after_one_that_meets(monkeypatch):
    """Branch and bound: a plan left unpiloted comes, in the prior's time
    order, after a plan that meets the budget (so it could not be the
    cheapest that does); without the bound every candidate is piloted."""
    import volgi.pilots as vp
    sc, med = blob_scene("side", size=24, n=16)
    pp = plan_with_pilots(sc, med, 0.3, methods=QUICK, cache=False)
    skipped = [e for e in pp.estimates if e.note.startswith(vp.SKIPPED)]
    assert pp.chosen is not None and skipped
    for e in skipped:
        assert any(m.meets and m.prior.ms <= e.prior.ms for m in pp.estimates)
    monkeypatch.setattr(vp, "BOUND", math.inf)
    full = plan_with_pilots(sc, _fresh(med), 0.3, methods=QUICK, cache=False)
    assert not [e for e in full.estimates if e.note.startswith(vp.SKIPPED)]


def test_a_pilots_error_is_the_renderers_error_on_the_same_pixels():
    """Every pilot-measured plan, rendered again by render() at the pilot's
    size on a fresh medium and scored against the pilot truth, scores the
    pilot's measured error: the pilot is a render, not a model."""
    sc, med = blob_scene("side", size=24, n=16)
    pp = plan_with_pilots(sc, med, 0.3, methods=("shadowed", "multiple", "pathtrace"),
                          cache=False)
    checked = closed = 0
    for e in pp.estimates:
        if e.levels and not e.rendered:       # the truth's own estimator: not rendered
            assert e.plan.method == "pathtrace" and e.pilot_error == pytest.approx(
                pp.truths[e.side].floor * math.sqrt(pp.truths[e.side].spp / dict(e.plan.settings)["spp"]))
            closed += 1
            continue
        if not e.levels:
            continue
        small = sc.with_camera(width=e.side[0], height=e.side[1]).with_render(
            **dict(e.rendered))
        seed = PILOT_SEED if e.seed is None else e.seed      # a check's seed is the plan's
        kw = {"seed": seed} if "spp" in dict(e.rendered) else {}
        img = render(small, e.plan.method, "warp-cpu", medium=_fresh(med), **kw).image
        truth = pp.truths[e.side]
        assert e.measured == pytest.approx(normalized_root_mse(truth.image, img), rel=1e-6)
        assert pilot_error(truth, img)[0] == pytest.approx(e.measured, rel=1e-12)
        checked += 1
    assert checked >= 4 and closed >= 1


def _binomial_floor(n: int, p: float = 0.9, alpha: float = 0.05) -> tuple[int, float]:
    """The least count k with P(Bin(n, p) < k) <= alpha, and that probability."""
    cdf, k = 0.0, 0
    for i in range(n + 1):
        nxt = cdf + math.comb(n, i) * p ** i * (1 - p) ** (n - i)
        if nxt > alpha:
            return i, cdf
        cdf = nxt
    return n, cdf


#: the seeded scenes: (light, density scale, volume seed) of blobs at 24x24
SEEDED = [(li, sc, seed) for seed, (li, sc) in enumerate(
    [(li, s) for s in (3.0, 6.0, 10.0) for li in ("front", "back", "side")], start=21)]


def test_plans_stated_at_90_percent_meet_their_budget_on_seeded_scenes(tmp_path):
    """Blobs the fit never saw (9 scenes: three lights x three densities, 24x24),
    budget 0.2, confidence 0.9: each chosen plan rendered at full size against a
    path-traced reference whose floor is under a quarter of the budget.
    Binomial margin: with n chosen plans each meeting with probability 0.9, the
    count met falls under the bound k of :func:`_binomial_floor` (alpha 0.05)
    with probability at most 5%; for n = 9 the bound is 6 (P(X < 6) = 0.0083;
    P(X < 7) = 0.053 is over alpha), so the test asserts at least 6 of 9 where
    the goal is 90%: it catches a planner met at 50%, not one met at 80%.
    Measured 2026-12-24: 9 chosen, 8 met (the miss: 0.202 against a reference
    of floor 0.049, the dense blob lit from behind, stated 0.92)."""
    from measure.reference_cache import converged_reference
    met, n = 0, 0
    for light, scale, seed in SEEDED:
        sc, med = blob_scene(light, size=24, n=16, scale=scale, seed=seed)
        pp = plan_with_pilots(sc, med, 0.2, methods=QUICK, cache=False)
        if pp.chosen is None:
            continue
        ref = converged_reference(sc, 0.05, max_spp=8192, medium=med, max_depth=1024,
                                  cache_dir=tmp_path)
        e = pp.chosen.plan
        kw = {"seed": PILOT_SEED + 1} if "spp" in dict(e.settings) else {}
        img = render(sc.with_render(**e.scene_changes()), e.method, "warp-cpu", medium=med,
                     **kw).image
        n += 1
        met += normalized_root_mse(ref.image, img) <= 0.2
    k, _ = _binomial_floor(n)
    assert n >= 7, "the planner declined most of the seeded budgets"
    assert met >= k, (met, n, k)


def test_an_impossible_budget_names_the_closest_plan_and_the_floor():
    sc, med = blob_scene("front", size=16, n=16)
    pp = plan_with_pilots(sc, med, 1e-5, methods=("shadowed", "pathtrace"), max_truth_spp=64,
                          cache=False)
    assert pp.impossible and pp.chosen is None
    line = pp.message
    assert "\n" not in line and f"noise floor {pp.truth_floor:.3g}" in line
    assert "pathtrace at 64 spp" in line and f"the closest is {pp.estimates[0].plan.label}" in line


def test_the_plan_is_cached_by_scene_view_class_and_budget():
    sc, med = blob_scene("back", size=16, n=16)
    first = plan_with_pilots(sc, med, 0.3, methods=("shadowed",))
    again = plan_with_pilots(sc, med, 0.3, methods=("shadowed",))
    assert not first.cached and again.cached and again.chosen == first.chosen
    nudged = sc.with_camera(position=(0.05, 0.0, 3.5))       # same view class
    assert plan_with_pilots(nudged, med, 0.3, methods=("shadowed",)).cached
    other = plan_with_pilots(sc, med, 0.25, methods=("shadowed",))
    assert not other.cached


@pytest.mark.parametrize("kw, flag", [({"confidence": 1.5}, "--confidence"),
                                      ({"max_ms": -1.0}, "--max-ms")])
def test_bad_planner_input_is_one_line(kw, flag):
    sc, med = blob_scene("front", size=16, n=16)
    with pytest.raises(MethodError, match=flag):
        plan_with_pilots(sc, med, 0.1, **kw)
    with pytest.raises(MethodError, match="--max-error"):
        plan_with_pilots(sc, med, float("nan"))


def test_cli_confidence_outside_0_1_is_refused_in_one_line(capsys):
    rc = volgi_main(["plan", "slab", "--max-error", "0.1", "--confidence", "0",
                     "--width", "16", "--height", "16"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "--confidence" in err[0]


def test_transfer_is_the_identity_at_full_size_and_its_probability_is_a_normal_cdf(tmp_path):
    t = Transfer((0.3, 0.8, 0.2), 0.5)
    assert t.predict(math.log(0.1), 0.2, 1.0) == (math.log(0.1), 0.2)
    mu, s = t.predict(math.log(0.1), 0.2, 4.0)
    assert mu == pytest.approx(0.3 + 0.8 * math.log(0.1) + 0.2 * math.log(4.0))
    assert s == pytest.approx(math.hypot(0.5, 0.16))
    assert p_meets(math.log(0.1), 0.3, 0.1) == pytest.approx(0.5)
    assert p_meets(math.log(0.1), 0.3, 0.1 * math.exp(0.3 * 1.2816)) == pytest.approx(0.9, abs=1e-4)
    bad = tmp_path / "t.toml"
    bad.write_text("[transfer.shadowed]\ncoef = [1, 2]\nsigma = 1\n")
    with pytest.raises(MethodError, match="coef"):
        load_transfer(bad)


def test_pilot_error_removes_the_truths_own_noise():
    """A test image equal to the noise-free truth scores about 0 once the
    truth's noise is taken out, though its raw error is the truth's floor."""
    rng = np.random.default_rng(5)
    clean = rng.uniform(0.5, 1.5, (32, 32, 3))
    std = np.full_like(clean, 0.05)

    class T:
        image = clean + rng.normal(0.0, 0.05, clean.shape)
        std_error = std
    raw, e_hat, sd_log = pilot_error(T, clean)
    floor = np.sqrt((std ** 2).sum() / (T.image ** 2).sum())
    assert raw == pytest.approx(floor, rel=0.05)
    assert e_hat < 0.5 * floor


def test_the_truths_own_estimator_has_the_truths_noise_scaled_by_its_samples():
    """A ``pathtrace`` candidate's transfer input is the pilot truth's floor
    scaled by ``sqrt(truth_spp / spp)`` (closed form), any other method's is its
    pilot error; and the closed form predicts a real render: ``pathtrace`` at 64
    spp, scored against a converged ``pathtrace`` of the same pixels, comes
    on average over 8 seeds within 8% of ``floor sqrt(truth_spp / 64)`` of a
    truth at 1,024 spp (the converged one at 8,192 and its noise removed by
    :func:`pilot_error`; the error of an unbiased estimate falls as
    1 / sqrt(spp)). One seed's ratio has an sd of 6.5% here (12 seeds), so the
    mean of 8 has 2.3%: the margin is 3.5 sd."""
    log_e, sd = transfer_input("pathtrace", {"spp": 16}, 0.01, 4096, 0.5, 0.3)
    assert log_e == pytest.approx(math.log(0.01 * 16.0)) and 0 < sd < 0.1
    assert transfer_input("shadowed", {"slices": 64}, 0.01, 4096, 0.5, 0.3) == \
        (math.log(0.5), 0.3)
    sc, med = blob_scene("side", size=16, n=16)
    rd = resident_renderer(sc, med, "warp-cpu")
    truth = TruthPool(rd, sc, max_spp=8192).truth((16, 16), 1e-9)     # its most samples
    t1024 = TruthPool(rd, sc, max_spp=1024).truth((16, 16), 1e-9)
    predicted = math.exp(transfer_input("pathtrace", {"spp": 64}, t1024.floor, t1024.spp,
                                        1.0, 0.0)[0])
    one = _fresh(med)
    measured = np.mean([pilot_error(truth, render(sc, "pathtrace", "warp-cpu", medium=one,
                                                  spp=64, seed=PILOT_SEED + k).image)[1]
                        for k in range(8)])
    assert measured == pytest.approx(predicted, rel=0.08), (measured, predicted, truth.floor)


def test_a_kept_full_table_measures_only_the_plans_the_grid_gained(tmp_path, monkeypatch):
    """``kept_table``: a scene kept with every plan but one renders that one
    alone (``only``) and keeps the rest as they were; a scene not kept renders
    the whole grid."""
    import json
    from types import SimpleNamespace

    from bench import planner_pilots_eval as ev
    keys = sorted(ev.grid_keys())
    asked = []

    def fake(scene, medium, ref, log=print, only=None):
        asked.append(only)
        return {k: {"seconds": 2.0} for k in (only if only is not None else keys)}

    monkeypatch.setattr(ev, "full_table_of", fake)
    path = tmp_path / "kept.json"
    path.write_text(json.dumps({"s": [{"method": m, "settings": dict(s), "seconds": 1.0}
                                      for m, s in keys[1:]]}))
    table = ev.kept_table(path, SimpleNamespace(name="s"), None, None, log=lambda *_: None)
    assert asked == [{keys[0]}] and table[keys[0]]["seconds"] == 2.0
    assert all(table[k]["seconds"] == 1.0 for k in keys[1:]) and len(table) == len(keys)
    ev.kept_table(path, SimpleNamespace(name="s"), None, None, log=lambda *_: None)
    assert len(asked) == 1                                  # nothing missing: nothing rendered
    ev.kept_table(path, SimpleNamespace(name="new"), None, None, log=lambda *_: None)
    assert asked[-1] is None
