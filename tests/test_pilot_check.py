"""The pilots' check at full size (:mod:`volgi.pilot_check`, issue 29).

Expected values come from the renderer itself (a checked plan's error is the
error of :func:`volgi.render.render` at full size, at the plan's seed, against
the check truth), and from the selection rule written out by hand on made-up
estimates.
"""
from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import pytest

import measure  # noqa: F401  (registers the backends)
import volgi.pilot_check as vc
from bench.planner_pilots_eval import blob_scene
from volgi.pilot_error import pilot_error
from volgi.pilots import plan_with_pilots
from volgi.render import render
from volgi_cli.plan import render_budget

METHODS = ("shadowed", "multiple", "pathtrace", "pathtrace_oidn")


def _est(method, settings, p, ms):
    plan = SimpleNamespace(method=method, settings=tuple(settings.items()))
    return SimpleNamespace(plan=plan, p=p, ms=ms, levels=1)


def test_the_candidates_are_the_cheaper_plausible_plans_then_the_unsure_chosen():
    """Cheaper than the chosen plan, at least P_MIN likely, the truth's own
    estimator left out, cheapest first, unless the chosen is within RATIO of
    the cheapest of them; then the chosen and the next at the confidence
    while they are under P_SURE (and not the truth's estimator)."""
    a = _est("pathtrace_oidn", {"spp": 2}, 0.5, 3.0)
    b = _est("shadowed", {"slices": 32}, 0.01, 2.0)          # under P_MIN
    c = _est("pathtrace", {"spp": 16}, 0.4, 1.0)             # the truth's estimator
    d = _est("multiple", {"slices": 64}, 0.3, 9.0)
    chosen = _est("pathtrace_oidn", {"spp": 64}, 0.95, 40.0)
    sure = _est("diffusion", {"slices": 64}, 0.995, 300.0)
    dearer = _est("pathtrace", {"spp": 4096}, 0.99, 900.0)
    everything = [dearer, sure, chosen, d, c, b, a]
    assert vc.candidates(everything, 0.9, None) == [a, d, chosen]
    assert vc.candidates(everything, 0.9, 30.0) == [a, d]                     # --max-ms
    near = _est("pathtrace_oidn", {"spp": 32}, 0.6, 25.0)
    assert vc.candidates([chosen, near], 0.9, None) == [chosen]               # within 2x
    assert vc.candidates([sure, chosen, b], 0.9, None) == [chosen]            # none plausible
    unsure = _est("octaves", {"slices": 64}, 0.93, 120.0)
    assert vc.candidates([sure, unsure, chosen], 0.9, None) == [chosen, unsure]
    assert vc.candidates([dearer, unsure, chosen], 0.9, None) == [chosen, unsure]
    assert vc.candidates([dearer, chosen], 0.9, None) == [chosen]
    assert vc.candidates([sure, near], 0.9, None) == [near]        # the chosen is sure
    assert vc.candidates([a, d], 0.9, None) == [a, d]                          # nothing chosen


def test_after_a_check_the_next_is_an_unchecked_plan_cheaper_than_a_checked_one_that_meets():
    """A check measures the full-size time, which the pilots' scaled times
    under-predict: a plan predicted cheaper than a checked one that meets is
    checked next; none dearer than it, and none checked twice."""
    met = _est("pathtrace_oidn", {"spp": 4}, 0.9997, 11.7)        # checked: measured time
    two = _est("pathtrace_oidn", {"spp": 2}, 0.93, 5.9)
    eight = _est("pathtrace_oidn", {"spp": 8}, 0.96, 7.6)
    dear = _est("pathtrace_oidn", {"spp": 16}, 0.97, 12.0)
    one = _est("pathtrace_oidn", {"spp": 1}, 0.78, 4.0)
    ests = [met, two, eight, dear, one]
    done = {id(met.plan)}
    assert vc.next_check(ests, 0.9, None, done) is two
    failed = SimpleNamespace(plan=two.plan, p=0.4, ms=6.1, levels=2)  # its check missed
    ests = [met, failed, eight, dear, one]
    done.add(id(two.plan))
    assert vc.next_check(ests, 0.9, None, done) is eight
    assert vc.next_check([met, two, eight, dear, one], 0.9, None, done) is None  # 2 met at 5.9
    done.add(id(eight.plan))
    assert vc.next_check(ests, 0.9, None, done) is None        # 16 spp costs more than 4


def test_the_check_truth_takes_the_pilot_truths_floor_scaled_to_the_budget():
    """spp = truth spp (floor / (TRUTH_FRACTION budget))^2: the closed form of
    an unbiased estimate's noise, 1 / sqrt(spp)."""
    t = SimpleNamespace(spp=400, floor=0.05)
    assert vc.check_truth_spp(t, 0.1 / vc.TRUTH_FRACTION) == 100
    assert vc.check_truth_spp(t, 0.025 / vc.TRUTH_FRACTION) == 1600


@pytest.fixture(scope="module")
def checked_plan():
    sc, med = blob_scene("front", size=32, n=16)
    pp = plan_with_pilots(sc, med, 0.2, methods=METHODS, cache=False)
    return sc, med, pp


def test_a_checked_plans_error_is_the_renderers_error_at_full_size(checked_plan):
    """Each checked plan, rendered again by render() at full size and at the
    seed it carries, on a fresh medium, scores against the check truth what
    the check stated: the check is a render, not a model. Its stated spread
    is the measurement's own (no transfer)."""
    sc, med, pp = checked_plan
    full = (sc.camera.width, sc.camera.height)
    checks = [e for e in pp.estimates if e.note.startswith("checked")]
    assert checks and pp.parts["checks"] == len(checks) and full in pp.truths
    for e in checks:
        assert e.side == full
        stochastic = "spp" in dict(e.plan.settings)
        assert (e.seed == vc.SEED) if stochastic else e.seed is None
        one = dataclasses.replace(med, sigma_t=med.sigma_t.copy())
        img = render(sc.with_render(**dict(e.plan.settings)), e.plan.method, "warp-cpu",
                     medium=one, **({"seed": e.seed} if stochastic else {})).image
        _, e_hat, sd = pilot_error(pp.truths[full], img)
        assert e.pilot_error == pytest.approx(e_hat, rel=1e-6)
        lo = math.exp(math.log(e_hat) - 1.2816 * math.hypot(sd, vc.MODEL_SD))
        assert e.error_lo == pytest.approx(lo, rel=1e-6)


def test_volgi_render_max_error_delivers_the_checked_image(checked_plan, monkeypatch):
    """``volgi render --max-error`` renders the chosen plan at the seed its
    check rendered it at: the image delivered is the image measured."""
    sc, med, pp = checked_plan
    import volgi_cli.plan as cp
    monkeypatch.setattr(cp, "plan_scene", lambda scene, args: (pp, med))
    args = SimpleNamespace(max_error=0.2, quiet=True, verify=False, prior_only=False)
    for k in ("method", "slices", "spp"):
        setattr(args, k, None)
    result, _, _ = render_budget(sc, args)
    best = pp.chosen
    assert best is not None and best.note.startswith("checked")
    full = (sc.camera.width, sc.camera.height)
    assert pilot_error(pp.truths[full], result.image)[1] == pytest.approx(best.pilot_error,
                                                                          rel=1e-6)


def test_no_check_where_its_truth_would_take_too_long(monkeypatch):
    """With no time for it the check truth is not traced, and the answer says so."""
    monkeypatch.setattr(vc, "SECONDS", {"cpu": 0.0, "cuda": 0.0})
    sc, med = blob_scene("front", size=32, n=16)
    pp = plan_with_pilots(sc, med, 0.2, methods=METHODS, cache=False)
    assert pp.parts["checks"] == 0 and pp.parts["check"].startswith("not checked")
    assert (32, 32) not in pp.truths
    assert not [e for e in pp.estimates if e.note.startswith("checked")]


def test_a_check_that_overturns_the_bound_pilots_the_plans_it_skipped(monkeypatch):
    """The bound skips plans dearer than twice one that met at its pilot; where
    every check then fails (here made to), those predicted under the plan that
    now meets the budget are piloted after all: no plan is passed over for
    want of a pilot."""
    from volgi.pilots import SKIPPED
    sc, med = blob_scene("side", size=32, n=16)
    quick = ("shadowed", "multiple", "photon_grid", "pathtrace", "pathtrace_oidn")
    first = plan_with_pilots(sc, med, 0.3, methods=quick, cache=False, check=False)
    assert [e for e in first.estimates if e.note.startswith(SKIPPED)]
    real = vc.checked
    monkeypatch.setattr(vc, "checked", lambda *a: dataclasses.replace(real(*a), p=0.0))
    one = dataclasses.replace(med, sigma_t=med.sigma_t.copy())
    pp = plan_with_pilots(sc, one, 0.3, methods=quick, cache=False)
    assert pp.parts["checks"] > 0
    was_skipped = {e.plan for e in first.estimates if e.note.startswith(SKIPPED)}
    now = [e for e in pp.estimates if e.plan in was_skipped and e.levels]
    assert now and not [e for e in now if e.note.startswith(SKIPPED)]
    assert pp.chosen is not None and not pp.chosen.note.startswith(vc.CHECKED)  # all failed
