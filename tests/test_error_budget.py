"""The error-budget planner: its statistics against closed forms, its fits
against coefficients they must recover, its choice at the extremes of the
budget, the shipped model against the committed held-out table, and the
command line's refusals."""
from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from bench.planner import fit_error, fit_time
from bench.planner_eval import evaluate
from volgi_cli.main import main as volgi_main
from volgi.closed_forms import slab_scene
from volgi.error_budget import (ERROR_FEATURES, TIME_COLUMNS, Plan, choose, error_features,
                                load_model, plans, predict_plan, time_columns)
from volgi.errors import MethodError
from volgi.pilot import planning_stats
from volgi.scene_stats import SceneStats, scene_stats

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results" / "planner"
SIZE = (64, 64, 64, 4)


def _stats(tau=2.0, albedo=0.9, g=0.3, coverage=1.0, **pilot) -> SceneStats:
    return SceneStats(tau_light=(tau, tau, tau), tau_view=(tau, tau, tau), albedo=albedo, g=g,
                      tau_similar=(1 - albedo * g) * tau, tau_scatter=albedo * (1 - g) * tau,
                      coverage=coverage, **pilot)


@pytest.mark.parametrize("tau,theta0,theta,albedo,g", [(1.0, 30.0, 20.0, 0.8, 0.5),
                                                       (5.0, 0.0, 45.0, 0.99, -0.3)])
def test_statistics_match_the_slab_closed_forms(tau, theta0, theta, albedo, g):
    """Closed forms of the homogeneous slab: the optical thickness along a
    direction at angle theta from the normal is tau / cos(theta); the
    statistics take the medians over the rays that meet the slab."""
    sc, medium, *_ = slab_scene(tau=tau, theta0_deg=theta0, theta_deg=theta, albedo=albedo, g=g,
                                pixels=16)
    st = scene_stats(sc, medium)
    tl = tau / math.cos(math.radians(theta0))
    assert st.tau_light[1] == pytest.approx(tl, rel=1e-6)
    assert st.tau_view[1] == pytest.approx(tau / math.cos(math.radians(theta)), rel=1e-6)
    assert st.albedo == pytest.approx(albedo, rel=1e-6)
    assert st.g == pytest.approx(g, abs=1e-12)
    assert st.tau_scatter == pytest.approx(albedo * (1 - g) * tl, rel=1e-6)
    assert st.tau_similar == pytest.approx((1 - albedo * g) * tl, rel=1e-6)
    assert st.coverage == pytest.approx(1.0)


def test_pilot_multiple_scattering_share_follows_albedo_and_thickness():
    """The limits of the multiply scattered share: in a thin, dark slab a second
    event costs another factor ~ albedo tau (lengthened by the slab's width for
    grazing paths), so the share is small; in a thick white slab most light
    that leaves has scattered more than once; between them it grows with the
    albedo."""
    shares = {}
    for tau, albedo in ((0.05, 0.2), (0.05, 0.9), (20.0, 0.999)):
        sc, med, *_ = slab_scene(tau=tau, albedo=albedo, pixels=16)
        st = planning_stats(sc, med)
        assert st.path_noise > 0
        shares[tau, albedo] = st.ms_fraction
    assert 0.0 <= shares[0.05, 0.2] < 0.1
    assert shares[0.05, 0.2] < shares[0.05, 0.9] < shares[20.0, 0.999]
    assert shares[20.0, 0.999] > 0.6


def test_error_fit_recovers_known_coefficients():
    """Rows made from known log-linear coefficients, without noise: the fit
    returns them (the ridge term is 1e-3, so to about 1e-3) and sigma ~ 0."""
    rng = np.random.default_rng(3)
    names = ERROR_FEATURES["slicer"]
    true = rng.normal(0, 0.2, len(names))
    rows = []
    for _ in range(300):
        st = _stats(tau=float(rng.uniform(0.1, 30)), albedo=float(rng.uniform(0.5, 0.999)),
                    g=float(rng.uniform(-0.5, 0.9)), coverage=float(rng.uniform(0.2, 1)),
                    cos_view_light=float(rng.uniform(-1, 1)),
                    ms_fraction=float(rng.uniform(0, 1)), path_noise=float(rng.uniform(0.5, 5)))
        s = {"slices": int(rng.choice([32, 64, 128, 256]))}
        x = error_features(st, "shadowed", tuple(s.items()))
        rows.append({"method": "shadowed", "settings": s, "rel_l2": float(np.exp(true @ x)),
                     "stats": {k: (list(v) if isinstance(v, tuple) else v)
                               for k, v in st.__dict__.items()}})
    rows = [r for r in rows if r["rel_l2"] > 1e-3]   # the fit floors errors at 1e-3
    fit = fit_error(rows)["shadowed"]
    # tau_light, tau_view are equal here, so only their sum is determined
    c = np.array(fit["coef"])
    i, j = names.index("log_tau_light"), names.index("log_tau_view")
    assert c[i] + c[j] == pytest.approx(true[i] + true[j], abs=1e-2)
    keep = [k for k in range(len(names)) if k not in (i, j)]
    assert np.allclose(c[keep], true[keep], atol=2e-2)
    assert fit["sigma"] < 1e-2


def test_time_fit_recovers_known_work_costs():
    """Times made exactly from non-negative costs per work count: NNLS in
    relative terms returns them."""
    st = _stats()
    true = np.array([2e-3, 0.05, 0.01, 0.002])
    rows = []
    for side, lb, taps in ((32, 32, 1), (64, 32, 4), (128, 64, 8), (64, 128, 1)):
        for n in (32, 64, 128, 256):
            s = {"slices": n}
            cols = time_columns(st, "multiple", tuple(s.items()), side, side, lb, taps)
            rows.append({"device": "cpu", "backend": "numpy", "method": "multiple", "settings": s,
                         "seconds": float(true @ cols), "width": side, "height": side,
                         "light_buffer": lb, "taps": taps,
                         "stats": {k: (list(v) if isinstance(v, tuple) else v)
                                   for k, v in st.__dict__.items()}})
    fit = fit_time(rows)["cpu"]["numpy"]["multiple"]
    assert len(fit["coef"]) == len(TIME_COLUMNS["slicer"])
    assert fit["median_rel_error"] < 1e-6
    assert np.allclose(fit["coef"], true, rtol=1e-4)


def test_a_budget_above_every_error_picks_the_cheapest_plan():
    model = load_model()
    st = _stats()
    preds = choose(model, st, SIZE, 1e9, "cpu")
    every = [predict_plan(model, st, p, SIZE, "cpu") for p in plans(model, "cpu")]
    assert preds[0].meets
    assert preds[0].ms == pytest.approx(min(p.ms for p in every))


def test_an_impossible_budget_names_the_closest_plan(capsys):
    model = load_model()
    preds = choose(model, _stats(), SIZE, 1e-9, "cpu")
    assert not any(p.meets for p in preds)
    assert preds[0].error_upper == min(p.error_upper for p in preds)
    assert volgi_main(["plan", "cloud", "--max-error", "1e-9", "--width", "32",
                       "--height", "32"]) == 1
    out = capsys.readouterr().out
    assert "no plan is predicted to meet --max-error 1e-09" in out and "the closest is" in out


def test_render_refuses_an_impossible_budget_in_one_line(tmp_path, capsys):
    rc = volgi_main(["render", "cloud", "--max-error", "1e-9", "-o", str(tmp_path / "a.png")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "no plan is predicted" in err[0]
    assert not (tmp_path / "a.png").exists()


@pytest.mark.parametrize("flag", [["--method", "shadowed"], ["--slices", "64"], ["--spp", "4"]])
def test_planned_flags_beside_a_budget_are_an_error(tmp_path, capsys, flag):
    rc = volgi_main(["render", "cloud", "--max-error", "0.1", *flag, "-o", str(tmp_path / "a.png")])
    err = capsys.readouterr().err
    assert rc == 2 and flag[0] in err and "--max-error" in err


def test_budget_flags_need_a_budget(tmp_path, capsys):
    rc = volgi_main(["render", "cloud", "--verify", "-o", str(tmp_path / "a.png")])
    assert rc == 2 and "--verify: needs --max-error" in capsys.readouterr().err


def test_a_backend_restricts_the_plan_and_a_time_limit_is_kept():
    model = load_model()
    preds = choose(model, _stats(), SIZE, 0.5, "cpu", backend="numpy")
    assert {p.plan.backend for p in preds} == {"numpy"}
    fast = choose(model, _stats(), SIZE, 10.0, "cpu", max_ms=1e-6)
    assert not any(p.meets for p in fast)
    with pytest.raises(MethodError, match="no frame times were measured for torch"):
        choose(model, _stats(), SIZE, 0.5, "cpu", backend="torch")


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_a_bad_budget_is_refused(bad):
    with pytest.raises(MethodError, match="--max-error"):
        choose(load_model(), _stats(), SIZE, bad, "cpu")


def test_predictions_are_finite_and_ordered_at_extreme_statistics():
    model = load_model()
    for st in (_stats(tau=1e-6, albedo=0.0, g=0.0, coverage=0.0),
               _stats(tau=1e4, albedo=1.0, g=0.99, coverage=1.0, cos_view_light=-1.0,
                      ms_fraction=1.0, path_noise=1e3)):
        for p in plans(model, "cpu"):
            pr = predict_plan(model, st, p, SIZE, "cpu")
            assert all(math.isfinite(v) and v >= 0 for v in (pr.error, pr.error_hi, pr.ms))
            assert pr.error_lo <= pr.error <= min(pr.error_hi, pr.error_upper)
            assert pr.error_hi < 50.0       # features are held to their training range


def test_shipped_model_reproduces_the_committed_held_out_table(tmp_path):
    """The committed table (bench/results/planner/eval.json) was made by the
    shipped model from the committed rows; evaluating again gives it back."""
    rows = json.loads((RESULTS / "rows.json").read_text())["rows"]
    doc = evaluate(rows, ROOT / "volgi" / "data" / "error_model.toml", tmp_path)
    committed = json.loads((RESULTS / "eval.json").read_text())
    for group, s in committed["summary"].items():
        for k in ("feasible", "met", "infeasible", "infeasible_declined"):
            assert doc["summary"][group]["all"][k] == s["all"][k], (group, k)


def test_plan_labels_name_method_settings_and_backend():
    p = Plan("multiple", "warp-cpu", (("slices", 128),))
    assert p.label == "multiple slices=128 on warp-cpu"
    assert replace(p, backend="numpy").scene_changes() == {"slices": 128}


def test_plan_and_render_to_a_loose_budget_and_verify(tmp_path, capsys):
    """A loose budget on a small built-in scene: plan exits 0 naming the chosen
    plan; render writes the image, prints the plan and, with --verify, an error
    measured against a path-traced reference."""
    assert volgi_main(["plan", "slab", "--max-error", "0.5", "--width", "24",
                       "--height", "24"]) == 0
    assert "chosen: " in capsys.readouterr().out
    out = tmp_path / "slab.npy"
    assert volgi_main(["render", "slab", "--max-error", "0.5", "--width", "24", "--height", "24",
                       "--verify", "-q", "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert text.startswith("plan: ") and "verified: relative L2 " in text
    img = np.load(out)
    assert img.shape == (24, 24, 3) and np.isfinite(img).all() and img.max() > 0
    measured = float(text.split("verified: relative L2 ")[1].split()[0])
    floor = float(text.split("its noise floor ")[1].split(")")[0])
    # the budget asked for, and no better than the reference's own noise allows
    # (against a reference of relative noise f an image scores about
    # sqrt(e^2 + f^2) >= f; 0.7 f leaves room for the noise of that estimate)
    assert 0.7 * floor <= measured <= 0.5, (measured, floor)
    assert floor <= 0.5 / 4 + 1e-9          # the verify's floor: a quarter of the budget


def test_a_bad_error_model_file_is_named_in_one_line(tmp_path, capsys):
    bad = tmp_path / "model.toml"
    bad.write_text("x = [")
    for path, words in ((bad, "expected error and time tables"),
                        (tmp_path / "none.toml", "no such error model")):
        assert volgi_main(["plan", "slab", "--max-error", "0.1", "--error-model", str(path)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and str(path) in err[0] and words in err[0]
