"""Lesson 9 checker: delta and ratio tracking, next-event estimation, the white
furnace, and choosing a setting from the bench's Pareto front.

Monte Carlo answers are judged by tests with a stated false-alarm rate, at a
fixed seed: z-tests of means against closed forms (``exp(-tau)`` with the
profile's closed-form optical depth; the slab's reflected single scattering,
``volgi.closed_forms.slab_reflected``; ``exp(-2 sigma_t)`` through an absorbing
ball; the ambient radiance itself in the white furnace) and a chi-square test
of free-flight distances against ``1 - exp(-tau(t))``. A correct estimator
fails one of them with probability about ``1e-5`` for a random seed.

The Pareto front and the budget choice are checked against brute force over
every pair of points (an independent computation, quadratic but plain).
"""
from __future__ import annotations

import math

import numpy as np
from scipy import stats

from volgi import closed_forms

from .checking import Passed, CheckFailed, call, exact, require

__all__ = ["CHECKS", "check_delta_tracking", "check_ratio_tracking", "check_nee",
           "check_white_furnace", "check_budget", "ball_exit", "random_directions",
           "TRACKING_PROFILES", "Z_MAX", "brute_force_front"]

#: two-sided normal quantile at 1e-5: a correct estimator passes with probability 1 - 1e-5
Z_MAX = float(stats.norm.isf(0.5e-5))
P_MIN = 1e-5
N_PATHS = 100_000

#: name -> (sigma_t(t), optical depth tau(t), majorant, t_max)
TRACKING_PROFILES = {
    "constant sigma_t = 2, majorant 2": (lambda t: np.full_like(np.asarray(t, float), 2.0),
                                         lambda t: 2.0 * t, 2.0, 1.5),
    "constant sigma_t = 2, majorant 5 (null collisions)": (
        lambda t: np.full_like(np.asarray(t, float), 2.0), lambda t: 2.0 * t, 5.0, 1.5),
    "sinusoid sigma_t = 2 + 1.5 sin(5 t), majorant 3.5": (
        lambda t: 2.0 + 1.5 * np.sin(5.0 * np.asarray(t, float)),
        lambda t: 2.0 * t + 0.3 * (1.0 - np.cos(5.0 * np.asarray(t, float))), 3.5, 1.5),
}


def ball_exit(x, w):
    """Distance from points ``x`` (n, 3) inside the unit ball along unit ``w``
    (n, 3) to its surface (the lesson's helper)."""
    b = np.sum(x * w, axis=1)
    c = np.sum(x * x, axis=1) - 1.0
    return -b + np.sqrt(np.maximum(b * b - c, 0.0))


def random_directions(rng, n):
    """``n`` unit vectors uniform on the sphere, (n, 3) (the lesson's helper)."""
    mu = 1.0 - 2.0 * rng.random(n)
    phi = 2.0 * math.pi * rng.random(n)
    s = np.sqrt(np.maximum(0.0, 1.0 - mu * mu))
    return np.stack([s * np.cos(phi), s * np.sin(phi), mu], axis=1)


def _z(label, case, mean, se, want, inputs, hint):
    z = (mean - want) / se if se > 0 else (0.0 if mean == want else math.inf)
    if not abs(z) <= Z_MAX:
        raise CheckFailed(label, case, inputs=inputs, output="mean", got=f"{mean:.6g}",
                          expected=f"{want:.6g}", error=f"z = {z:+.2f} standard errors "
                          f"({se:.2g} each), allowed {Z_MAX:.2f}", hint=hint)
    return z


# --- tracking ------------------------------------------------------------------------------


def _distances_cdf_test(label, case, d, tau_of, t_max, inputs):
    """Chi-square of collision distances against ``(1 - exp(-tau(t))) / (1 - exp(-tau(t_max)))``."""
    hits = d[np.isfinite(d)]
    grid = np.linspace(0.0, t_max, 4001)
    cdf = -np.expm1(-tau_of(grid)) / -math.expm1(-float(tau_of(t_max)))
    edges = np.interp(np.linspace(0, 1, 31), cdf, grid)
    counts, _ = np.histogram(hits, bins=edges)
    expected = hits.size / 30
    stat = float(np.sum((counts - expected) ** 2 / expected))
    p = float(stats.chi2.sf(stat, 29))
    if p < P_MIN:
        raise CheckFailed(label, case, inputs=inputs, output="chi-square p-value of the "
                          "collision distances", got=f"{p:.3g}", expected=f">= {P_MIN:g}",
                          hint="a tentative collision is real in the proportion the real "
                          "extinction at that point bears to the majorant; otherwise keep flying "
                          "from there")
    return p


def check_delta_tracking(delta_tracking, seed: int = 0) -> Passed:
    """``delta_tracking(sigma_t, t_max, majorant, rng, n) -> (n,)`` distances to
    the first real collision (``inf``: escaped): the escape fraction against
    ``exp(-tau(t_max))`` (z-test) and the distances against their CDF
    (chi-square), for three profiles and a ``t_max`` per path."""
    rng = np.random.default_rng(seed)
    worst = 0.0
    for name, (sigma, tau_of, majorant, t_max) in TRACKING_PROFILES.items():
        inputs = {"t_max": exact(t_max), "majorant": exact(majorant), "n": str(N_PATHS)}
        d = np.asarray(call("delta_tracking", name, delta_tracking, sigma, t_max, majorant, rng,
                            N_PATHS, inputs=inputs), np.float64).reshape(-1)
        require("delta_tracking", name, d.size == N_PATHS, f"{d.size} distances for {N_PATHS} paths")
        fin = d[np.isfinite(d)]
        require("delta_tracking", name, bool(np.all((fin >= 0) & (fin < t_max))),
                "a collision outside [0, t_max): an escaped path must return inf", inputs=inputs)
        T = math.exp(-float(tau_of(t_max)))
        esc = float(np.mean(~np.isfinite(d)))
        z = _z("delta_tracking", f"{name}: escape fraction", esc, math.sqrt(T * (1 - T) / N_PATHS),
               T, inputs, "every tentative collision being real makes the medium as dense as its "
               "majorant" if esc < T else "a path that escapes must have flown past t_max")
        _distances_cdf_test("delta_tracking", name, d, tau_of, t_max, inputs)
        worst = max(worst, abs(z))
    sigma, tau_of, majorant, _ = TRACKING_PROFILES["sinusoid sigma_t = 2 + 1.5 sin(5 t), majorant 3.5"]
    t_max = np.where(np.arange(N_PATHS) % 2 == 0, 0.5, 1.5)
    d = np.asarray(call("delta_tracking", "a t_max per path", delta_tracking, sigma, t_max,
                        majorant, rng, N_PATHS), np.float64)
    for tm in (0.5, 1.5):
        sel = t_max == tm
        T = math.exp(-float(tau_of(tm)))
        z = _z("delta_tracking", f"a t_max per path: paths with t_max = {tm}",
               float(np.mean(~np.isfinite(d[sel]))), math.sqrt(T * (1 - T) / sel.sum()), T,
               {"t_max": "0.5 and 1.5 alternating"}, "t_max may be an array, one per path")
        worst = max(worst, abs(z))
    return Passed("delta_tracking", f"escape fractions within {worst:.2f} standard errors of "
                  f"exp(-tau) (allowed {Z_MAX:.2f}); distances follow 1 - exp(-tau(t))", worst)


def check_ratio_tracking(ratio_tracking, seed: int = 0) -> Passed:
    """``ratio_tracking(sigma_t, t_max, majorant, rng, n) -> (n,)`` transmittance
    estimates in [0, 1], whose mean must be ``exp(-tau(t_max))`` (z-test with
    the estimates' own standard error)."""
    rng = np.random.default_rng(seed)
    worst = 0.0
    for name, (sigma, tau_of, majorant, t_max) in TRACKING_PROFILES.items():
        inputs = {"t_max": exact(t_max), "majorant": exact(majorant), "n": str(N_PATHS)}
        T_est = np.asarray(call("ratio_tracking", name, ratio_tracking, sigma, t_max, majorant, rng,
                                N_PATHS, inputs=inputs), np.float64).reshape(-1)
        require("ratio_tracking", name, T_est.size == N_PATHS,
                f"{T_est.size} estimates for {N_PATHS} paths")
        require("ratio_tracking", name, bool(np.all((T_est >= 0) & (T_est <= 1))),
                f"estimates from {exact(T_est.min())} to {exact(T_est.max())}, outside [0, 1]",
                inputs=inputs, hint="each tentative collision keeps a fraction of the light, "
                "never more than all of it")
        T = math.exp(-float(tau_of(t_max)))
        se = float(np.std(T_est) / math.sqrt(N_PATHS))
        z = _z("ratio_tracking", name, float(np.mean(T_est)), se, T, inputs,
               "at each tentative collision keep the share of the light the null (fictitious) "
               "part of the majorant would let through, up to t_max and not past it")
        worst = max(worst, abs(z))
    return Passed("ratio_tracking", f"means within {worst:.2f} standard errors of exp(-tau) "
                  f"(allowed {Z_MAX:.2f})", worst)


# --- next-event estimation and the furnace ---------------------------------------------------


def check_nee(single_scatter_nee, delta_tracking, ratio_tracking, seed: int = 0) -> Passed:
    """``single_scatter_nee(tau, albedo, p, mu0, mu, rng, n, delta_tracking,
    ratio_tracking) -> (n,)`` estimates of the slab's reflected single
    scattering (E = 1), with your trackers: the mean against the closed form
    (z-test)."""
    rng = np.random.default_rng(seed)
    worst = 0.0
    for tau, w, p, mu0, mu in ((1.0, 0.8, 0.1, 0.866, 0.94), (0.2, 0.5, 0.3, 0.5, 0.7),
                               (4.0, 0.95, 0.05, 0.6, 0.3)):
        case = f"slab tau = {tau}, albedo {w}, mu0 = {mu0}, mu = {mu}"
        inputs = {"tau": exact(tau), "albedo": exact(w), "p": exact(p), "mu0": exact(mu0),
                  "mu": exact(mu), "n": str(N_PATHS)}
        est = np.asarray(call("nee", case, single_scatter_nee, tau, w, p, mu0, mu, rng, N_PATHS,
                              delta_tracking, ratio_tracking, inputs=inputs), np.float64)
        require("nee", case, est.size == N_PATHS, f"{est.size} estimates for {N_PATHS} paths")
        want = closed_forms.slab_reflected(w, 1.0, p, mu0, mu, tau)
        z = _z("nee", case, float(est.mean()), float(est.std() / math.sqrt(N_PATHS)), want, inputs,
               "at a collision the light arrives through the slab above it, along the light's "
               "slant (depth / mu0), times albedo and phase (check the trackers first)")
        worst = max(worst, abs(z))
    return Passed("nee", f"means within {worst:.2f} standard errors of the slab's closed form "
                  f"(allowed {Z_MAX:.2f})", worst)


def _ball_sigma(kind: str):
    if kind == "homogeneous":
        return (lambda x: np.full(x.shape[0], 3.0)), 3.0
    return (lambda x: 3.0 + 2.0 * np.sin(4.0 * x[:, 0]) * np.cos(3.0 * x[:, 1])), 5.0


def check_white_furnace(furnace_walk, delta_tracking, seed: int = 0) -> Passed:
    """``furnace_walk(sigma_t, majorant, albedo, ambient, rng, n, delta_tracking)
    -> (n,)``: paths entering the unit ball at its top, under uniform ambient
    radiance. Albedo 1 (the white furnace): the mean must be the ambient
    radiance, homogeneous and heterogeneous ball; albedo 0: ``ambient
    exp(-2 sigma_t)`` through the homogeneous ball's diameter (z-tests)."""
    rng = np.random.default_rng(seed)
    ambient = 0.7
    worst = 0.0
    n = N_PATHS // 5
    for kind, albedo in (("homogeneous", 1.0), ("heterogeneous", 1.0), ("homogeneous", 0.0)):
        sigma, majorant = _ball_sigma(kind)
        case = f"{kind} ball (sigma_t about 3, optical diameter about 6), albedo {albedo}"
        inputs = {"ambient": exact(ambient), "albedo": exact(albedo), "n": str(n)}
        L = np.asarray(call("white_furnace", case, furnace_walk, sigma, majorant, albedo, ambient,
                            rng, n, delta_tracking, inputs=inputs), np.float64)
        require("white_furnace", case, L.size == n, f"{L.size} estimates for {n} paths")
        want = ambient if albedo == 1.0 else ambient * math.exp(-2.0 * 3.0)
        se = float(L.std() / math.sqrt(n))
        if albedo == 1.0 and se == 0.0 and abs(L.mean() - want) < 1e-12:
            continue                                   # every path returned the ambient light
        z = _z("white_furnace", case, float(L.mean()), max(se, 1e-15), want, inputs,
               "a white medium loses no light: every path must end where it escapes, weighted "
               "by its throughput (no depth cap that drops it, no albedo applied twice)"
               if albedo == 1.0 else "a path that collides in a black medium is absorbed")
        worst = max(worst, abs(z))
    return Passed("white_furnace", f"albedo 1 returns the ambient light, albedo 0 its "
                  f"transmittance (within {worst:.2f} standard errors)", worst)


# --- the bench's trade ------------------------------------------------------------------------


def brute_force_front(times, errors) -> set:
    """Indices no other point beats: at most as slow and at most as wrong, and
    strictly better in one (finite points only). Quadratic, independent of any
    sort."""
    t, e = np.asarray(times, float), np.asarray(errors, float)
    ok = np.isfinite(t) & np.isfinite(e)
    front = set()
    for i in np.flatnonzero(ok):
        beaten = ok & (t <= t[i]) & (e <= e[i]) & ((t < t[i]) | (e < e[i]))
        if not beaten.any():
            front.add(int(i))
    return front


def _point_sets(rng):
    sets = []
    for k in range(30):
        n = int(rng.integers(1, 40))
        t = np.round(rng.uniform(0.01, 5, n), 1)                  # rounding makes ties
        e = np.round(10 ** rng.uniform(-3, 0, n), 3)
        if k % 5 == 0:
            t[0], e[-1] = np.nan, np.inf                           # failed runs
        sets.append((f"random set {k} ({n} runs)", t, e))
    return sets


def check_budget(pareto_front, choose_setting, seed: int = 0) -> Passed:
    """``pareto_front(times, errors) -> indices`` and ``choose_setting(times,
    errors, budget) -> index or None`` (the most accurate run within the
    budget; ties to the faster) against brute force."""
    rng = np.random.default_rng(seed)
    for name, t, e in _point_sets(rng):
        inputs = {"times": exact(t) if t.size <= 8 else f"{t.size} values",
                  "errors": exact(e) if e.size <= 8 else f"{e.size} values"}
        got = set(int(i) for i in call("pareto_front", name, pareto_front, t.copy(), e.copy(),
                                       inputs=inputs))
        want = brute_force_front(t, e)
        if got != want:
            extra, missing = sorted(got - want), sorted(want - got)
            raise CheckFailed("pareto_front", name, inputs=inputs,
                              detail=f"front {sorted(got)}, expected {sorted(want)}"
                              + (f"; {extra} are beaten by another run" if extra else "")
                              + (f"; {missing} are beaten by none" if missing else ""),
                              hint="a run is on the front when no other is at least as fast and "
                              "at least as accurate, and better in one; skip failed runs (NaN, inf)")
        for budget in (0.005, 0.5, 2.0, 10.0):
            ok = np.isfinite(t) & np.isfinite(e) & (t <= budget)
            want_i = None
            if ok.any():
                idx = np.flatnonzero(ok)
                want_i = int(min(idx, key=lambda i: (e[i], t[i])))
            got_i = call("choose_setting", f"{name}, budget {budget} s", choose_setting, t.copy(),
                         e.copy(), budget)
            if not (got_i == want_i or (got_i is not None and want_i is not None
                                        and e[got_i] == e[want_i] and t[got_i] == t[want_i])):
                raise CheckFailed("choose_setting", f"{name}, budget {budget} s", inputs=inputs,
                                  detail=f"chose {got_i}, expected {want_i}",
                                  hint="the most accurate run that fits the budget (none fits: "
                                  "None); at equal error, the faster")
    return Passed("budget", "Pareto fronts and budget choices as brute force over 30 sets "
                  "(ties and failed runs included)")


CHECKS = (
    (check_delta_tracking, ("delta_tracking",)),
    (check_ratio_tracking, ("ratio_tracking",)),
    (check_nee, ("single_scatter_nee", "delta_tracking", "ratio_tracking")),
    (check_white_furnace, ("furnace_walk", "delta_tracking")),
    (check_budget, ("pareto_front", "choose_setting")),
)
