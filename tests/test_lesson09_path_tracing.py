"""Lesson 9's checker: the worked trackers and other correct forms pass (a
binary escape estimator of the transmittance among them); the plausible
wrong answers kept here fail by z-test, chi-square or brute force."""
from __future__ import annotations

import numpy as np
import pytest

from measure.metrics import pareto_front
from lessons import lesson09_path_tracing as L
from lessons.checking import CheckFailed
from lessons.course import load_functions
from tests.lesson_solutions import solutions_dir

S, _ = load_functions(9, solutions_dir(9))


def _ratio_by_escape(sigma_t, t_max, majorant, rng, n):
    """Correct too (more variance): 1 if delta tracking escapes, else 0."""
    return np.isfinite(S["delta_tracking"](sigma_t, t_max, majorant, rng, n)) == 0


def _choose_by_front(times, errors, budget):
    """Correct too: the chosen run is on the front; walk it."""
    front = pareto_front(times, errors)
    fits = [i for i in front if times[i] <= budget]
    return fits[-1] if fits else None


def test_worked_and_other_correct_forms_pass():
    L.check_delta_tracking(S["delta_tracking"])
    L.check_ratio_tracking(S["ratio_tracking"])
    L.check_ratio_tracking(lambda *a: _ratio_by_escape(*a).astype(float))
    L.check_nee(S["single_scatter_nee"], S["delta_tracking"], S["ratio_tracking"])
    L.check_white_furnace(S["furnace_walk"], S["delta_tracking"])
    L.check_budget(pareto_front, _choose_by_front)


def _every_tentative_is_real(sigma_t, t_max, majorant, rng, n):
    d = -np.log1p(-rng.random(n)) / majorant
    return np.where(d < np.broadcast_to(t_max, (n,)), d, np.inf)


def _sigma_at_the_start(sigma_t, t_max, majorant, rng, n):
    s0 = sigma_t(np.zeros(n))
    d = -np.log1p(-rng.random(n)) / s0
    return np.where(d < np.broadcast_to(t_max, (n,)), d, np.inf)


def _escape_as_t_max(sigma_t, t_max, majorant, rng, n):
    d = S["delta_tracking"](sigma_t, t_max, majorant, rng, n)
    return np.where(np.isfinite(d), d, np.broadcast_to(t_max, (n,)))


WRONG_DELTA = [
    ("every tentative collision real", _every_tentative_is_real, "as dense as its majorant"),
    ("homogeneous at the start's sigma_t", _sigma_at_the_start, "chi-square|escape"),
    ("escape reported as t_max", _escape_as_t_max, "must return inf"),
]


def _ratio_kept_fraction_inverted(sigma_t, t_max, majorant, rng, n):
    t_max = np.broadcast_to(np.asarray(t_max, float), (n,))
    t, T, active = np.zeros(n), np.ones(n), np.ones(n, bool)
    while active.any():
        t = np.where(active, t - np.log1p(-rng.random(n)) / majorant, t)
        active &= t < t_max
        T = np.where(active, T * sigma_t(t) / majorant, T)
    return T


def _ratio_one_step_too_many(sigma_t, t_max, majorant, rng, n):
    t_max = np.broadcast_to(np.asarray(t_max, float), (n,))
    t, T, active = np.zeros(n), np.ones(n), np.ones(n, bool)
    while active.any():
        t = np.where(active, t - np.log1p(-rng.random(n)) / majorant, t)
        T = np.where(active, T * (1.0 - sigma_t(t) / majorant), T)     # before the exit test
        active &= t < t_max
    return T


WRONG_RATIO = [
    ("keeps sigma_t / majorant", _ratio_kept_fraction_inverted, "null"),
    ("weights the step past t_max", _ratio_one_step_too_many, "not past it"),
    ("the majorant's transmittance", lambda s, t_max, m, rng, n: np.full(n, np.exp(-m * t_max)),
     "null"),
]


def _nee_without(what):
    def nee(tau, w, p, mu0, mu, rng, n, dt, rt):
        c = lambda t: np.full(np.shape(t), float(tau))       # noqa: E731
        t = dt(c, 1.0 / mu, float(tau), rng, n)
        hit = np.isfinite(t)
        L = np.zeros(n)
        path = t[hit] * mu if what == "slant" else t[hit] * mu / mu0
        T = rt(c, path, float(tau), rng, int(hit.sum())) if what != "shadow" else 1.0
        L[hit] = (1.0 if what == "albedo" else w) * p * T
        return L
    return nee


WRONG_NEE = [
    ("albedo forgotten", _nee_without("albedo")),
    ("shadow ray along the normal, not the light", _nee_without("slant")),
    ("no shadow ray (light unattenuated)", _nee_without("shadow")),
]


def _furnace_capped(sigma, majorant, albedo, ambient, rng, n, dt, cap=4):
    x, w = np.tile([0.0, 0.0, 1 - 1e-12], (n, 1)), np.tile([0.0, 0.0, -1.0], (n, 1))
    thr, radiance, alive = np.ones(n), np.zeros(n), np.arange(n)
    for _ in range(cap):                                      # paths past the cap score nothing
        if not alive.size:
            break
        xa, wa = x[alive], w[alive]
        d = dt(lambda t: sigma(xa + t[:, None] * wa), L.ball_exit(xa, wa), majorant, rng, alive.size)
        esc = ~np.isfinite(d)
        radiance[alive[esc]] += thr[alive[esc]] * ambient
        stay = alive[~esc]
        x[stay] = xa[~esc] + d[~esc, None] * wa[~esc]
        thr[stay] *= albedo
        w[stay] = L.random_directions(rng, stay.size)
        alive = stay
    return radiance


def _furnace_no_throughput(sigma, majorant, albedo, ambient, rng, n, dt):
    return S["furnace_walk"](sigma, majorant, 1.0, ambient, rng, n, dt)   # ignores the albedo


WRONG_FURNACE = [
    ("depth capped at 4 bounces", _furnace_capped, "no depth cap"),
    ("albedo ignored", _furnace_no_throughput, "absorbed"),
]


def _front_by_error(times, errors):
    e = np.asarray(errors, float)
    ok = np.flatnonzero(np.isfinite(e) & np.isfinite(times))
    return list(ok[np.argsort(e[ok])][:3])


def _front_with_failures(times, errors):
    t, e = np.nan_to_num(np.asarray(times, float), nan=0.0), np.nan_to_num(np.asarray(errors, float))
    return pareto_front(t, e)


def _choose_fastest(times, errors, budget):
    fits = [i for i in range(len(times)) if np.isfinite(times[i]) and np.isfinite(errors[i])
            and times[i] <= budget]
    return min(fits, key=lambda i: times[i]) if fits else None


def _choose_strictly_under(times, errors, budget):
    fits = [i for i in range(len(times)) if np.isfinite(times[i]) and np.isfinite(errors[i])
            and times[i] < budget]
    return min(fits, key=lambda i: (errors[i], times[i])) if fits else None


WRONG_BUDGET = [
    ("front = the three most accurate", (_front_by_error, S["choose_setting"]), "front"),
    ("failed runs kept", (_front_with_failures, S["choose_setting"]), "failed runs"),
    ("chooses the fastest", (pareto_front, _choose_fastest), "most accurate"),
    ("budget exclusive", (pareto_front, _choose_strictly_under), "most accurate"),
]


@pytest.mark.parametrize("label, wrong, hint", WRONG_DELTA, ids=[w[0] for w in WRONG_DELTA])
def test_wrong_delta_tracking_fails(label, wrong, hint):
    with pytest.raises(CheckFailed, match=hint):
        L.check_delta_tracking(wrong)


@pytest.mark.parametrize("label, wrong, hint", WRONG_RATIO, ids=[w[0] for w in WRONG_RATIO])
def test_wrong_ratio_tracking_fails(label, wrong, hint):
    with pytest.raises(CheckFailed, match=hint):
        L.check_ratio_tracking(wrong)


@pytest.mark.parametrize("label, wrong", WRONG_NEE, ids=[w[0] for w in WRONG_NEE])
def test_wrong_nee_fails(label, wrong):
    with pytest.raises(CheckFailed, match="standard errors"):
        L.check_nee(wrong, S["delta_tracking"], S["ratio_tracking"])


@pytest.mark.parametrize("label, wrong, hint", WRONG_FURNACE, ids=[w[0] for w in WRONG_FURNACE])
def test_wrong_furnace_fails(label, wrong, hint):
    with pytest.raises(CheckFailed, match=hint):
        L.check_white_furnace(wrong, S["delta_tracking"])


@pytest.mark.parametrize("label, pair, hint", WRONG_BUDGET, ids=[w[0] for w in WRONG_BUDGET])
def test_wrong_budget_fails(label, pair, hint):
    with pytest.raises(CheckFailed, match=hint):
        L.check_budget(*pair)


FORMULAS = ("sigma_t / majorant", "1 - sigma", "exp(-")


def test_messages_never_print_the_formula():
    for check, wrongs in ((L.check_delta_tracking, WRONG_DELTA), (L.check_ratio_tracking, WRONG_RATIO)):
        for _, wrong, _ in wrongs:
            with pytest.raises(CheckFailed) as e:
                check(wrong)
            hint = str(e.value).split("hint:")[-1]
            assert not any(f in hint for f in FORMULAS), hint


def test_brute_force_front_agrees_with_the_bench():
    rng = np.random.default_rng(3)
    for _ in range(20):
        t, e = np.round(rng.uniform(0, 3, 25), 1), np.round(rng.uniform(0, 1, 25), 2)
        assert L.brute_force_front(t, e) == set(pareto_front(t, e))
