"""Lesson 6 checker: Henyey-Greenstein in float32, Mie hazy and murky,
mixtures, and sampling.

Expected values: the reference evaluations of :mod:`cpu_reference.phase` (in
float64 as the truth for float32 answers), the closed forms every phase
function here obeys (integral 1 over the sphere; mean cosine ``g`` for HG,
``2/5`` for hazy and ``8/17`` for murky Mie, ``w g_a + (1 - w) g_b`` for a
mixture of HG lobes), and for samplers a chi-square test of the sample
histogram against bin probabilities integrated from the *evaluation*.

No float64 fallback: HG runs on a float32 array that refuses float64
arithmetic, and an answer correctly rounded at nearly every point (what a
float64 computation cast back gives, and float32 arithmetic does not) fails.
"""
from __future__ import annotations

import math

import numpy as np
from scipy import stats

import cpu_reference.phase as _phase
from volgi.render import render

from .checking import EPS32, EPS64, CheckFailed, Passed, Tolerance, call, compare, exact, matches, \
    require
from .views import compare_images
from .plumbing import student_stages
from .scenes import builtin

__all__ = ["CHECKS", "check_hg", "check_mie", "check_mix", "check_sample_hg", "check_sample_mix",
           "check_render", "G_EXTREME", "Float32Only", "phase_with"]

#: g at which the naive float32 denominator cancels to 0 at mu = 1
G_EXTREME = 0.9999
F32 = np.float32


# --- float32 only ---------------------------------------------------------------------


class Float64Used(Exception):
    """Raised by :class:`Float32Only` when float64 arithmetic is attempted."""


class Float32Only(np.ndarray):
    """A float32 array whose ufuncs refuse float64 operands and results, and
    whose ``astype`` refuses float64: a stand-in for a GPU without float64.
    Python floats are welcome (NumPy treats them as weak, float32 here)."""

    def __array_ufunc__(self, ufunc, method, *inputs, **kwargs):
        def bad(x):
            return isinstance(x, (np.ndarray, np.generic)) and x.dtype == np.float64
        if any(bad(x) for x in inputs) or np.dtype(kwargs.get("dtype") or F32) == np.float64:
            raise Float64Used(f"np.{ufunc.__name__} in float64")
        args = [x.view(np.ndarray) if isinstance(x, Float32Only) else x for x in inputs]
        out = getattr(ufunc, method)(*args, **kwargs)
        if isinstance(out, tuple):
            return tuple(_wrap(o) for o in out)
        return _wrap(out)

    def astype(self, dtype, *args, **kwargs):
        if np.dtype(dtype) == np.float64:
            raise Float64Used("astype(float64)")
        return super().astype(dtype, *args, **kwargs)


def _wrap(x):
    if isinstance(x, np.ndarray) and x.dtype == F32:
        return x.view(Float32Only)
    return x


def _plain(x):
    return np.asarray(x).view(np.ndarray) if isinstance(x, np.ndarray) else np.asarray(x)


# --- Henyey-Greenstein -------------------------------------------------------------------


def _hg64(mu, g):
    return _phase.hg_eval(np.asarray(mu, np.float64), float(g))


def _hg_tolerance(g: float, dtype) -> Tolerance:
    """float32: a dozen roundings of ``EPS32 / 2`` (the ``d^(3/2)`` multiplies
    ``d``'s by 1.5) plus what rounding ``g`` to float32, as a GPU parameter is,
    moves the peak: ``p`` near ``mu = 1`` goes as ``(1 - g)^-2``, so ``3 (EPS32 /
    2) / (1 - |g|)``. float64: the naive form's cancellation, ``16 EPS64 / d_min``
    with ``d_min = (1 - |g|)^2``."""
    if dtype == F32:
        return Tolerance(rtol=16 * EPS32 + 1.5 * EPS32 / (1 - abs(g)),
                         why="float32 roundings and g as a float32 parameter")
    return Tolerance(rtol=16 * EPS64 / (1 - abs(g)) ** 2 + 16 * EPS64,
                     why="float64 roundings, the naive form's cancellation included")


def _hg_hint(mu, g, dtype):
    def hint(idx, got, want):
        m = float(mu[idx])
        if matches(got, 4 * math.pi * want, 1e-4):
            return "normalised to 4 pi, not 1: the phase function integrates to 1 over the sphere"
        if matches(got, float(_hg64([-m], g)[0]), 1e-4) and g != 0:
            return ("the lobe is mirrored: with mu = dot(w_l, -d_v), g > 0 scatters forward, "
                    "so it peaks at mu = 1 (its mean cosine must be g)")
        if not math.isfinite(got):
            return ("the denominator cancels where g and mu are both near +1 (or both near -1); "
                    "rewrite it so no two nearly equal numbers are subtracted")
        if dtype == F32 and abs(g * m) > 0.5:
            return ("float32 cancellation in the denominator: 1 + g^2 and 2 g mu are nearly "
                    "equal; rewrite it from differences that float32 holds exactly")
        return None
    return hint


def _call_float32_only(student_hg, case, mu32, g):
    try:
        return call("hg", case, student_hg, mu32.view(Float32Only), g,
                    inputs={"g": exact(g), "dtype": "float32"})
    except CheckFailed as e:
        if "Float64Used" in (e.detail or ""):
            raise CheckFailed("hg", case, inputs={"g": exact(g), "dtype": "float32"},
                              detail=f"computed in float64 ({e.detail.split(': ', 1)[1]})",
                              hint="a GPU has no float64 to fall back on: make the float32 "
                              "arithmetic itself stable") from None
        raise


def _check_random_hg(student_hg, rng, dtype, total) -> None:
    exact_hits = n_values = 0
    for g in [0.0, *rng.uniform(-0.95, 0.95, 12)]:
        g = float(g)
        mu = np.concatenate([rng.uniform(-1, 1, 256), [-1.0, 0.0, 1.0]]).astype(dtype)
        case = f"random mu, g = {exact(g)}, {np.dtype(dtype).name}"
        if dtype == F32:
            got = _plain(_call_float32_only(student_hg, case, mu.copy(), g))
        else:
            got = np.asarray(call("hg", case, student_hg, mu.copy(), g))
        require("hg", case, got.dtype == dtype, f"returned {got.dtype}, expected "
                f"{np.dtype(dtype).name}", hint="return the dtype you were given")
        want = _hg64(mu, g)
        comp = compare("hg", case, "p", got, want, _hg_tolerance(g, dtype), axes=("sample",),
                       inputs_at=lambda idx, mu=mu, g=g: {"mu": exact(mu[idx]), "g": exact(g)},
                       hint=_hg_hint(mu, g, dtype))
        total.append(comp.largest)
        if dtype == F32:
            exact_hits += int(np.sum(got == want.astype(F32)))
            n_values += got.size
    if dtype == F32 and exact_hits > 0.9 * n_values:
        raise CheckFailed("hg", "random mu and g in float32",
                          detail=f"{exact_hits} of {n_values} values are the correctly rounded "
                          "float64 result: float32 arithmetic rounds off about 60% of them",
                          hint="a GPU has no float64 to fall back on: compute in float32")


def _quadrature_grid(n: int = 4000) -> np.ndarray:
    """float64 ``mu`` in [-1, 1], refined geometrically towards both ends (spacing
    1e-12 there), where the peaks of ``|g| -> 1`` lie."""
    s = np.geomspace(1e-12, 1.0, n)
    return np.unique(np.concatenate([[-1.0, 1.0], -1.0 + s, 1.0 - s]))


def sphere_integral(mu: np.ndarray, f: np.ndarray) -> float:
    """``2 pi int f dmu`` by the trapezoidal rule."""
    return float(2.0 * math.pi * np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(mu)))


def _check_moments(label, fn, cases, mu=None) -> float:
    """Integral 1 and mean cosine against closed forms: ``cases`` is ``(name,
    args, mean, reference_fn)``; the tolerance is ten times the reference's
    own quadrature error on the same grid (at least 1e-9)."""
    mu = _quadrature_grid() if mu is None else mu
    worst = 0.0
    for name, args, mean, ref in cases:
        p = np.asarray(call(label, name, fn, mu.copy(), *args), np.float64)
        r = ref(mu)
        for what, f, want, hint in (
                ("integral over the sphere", p, 1.0, "normalised to 1/sr over the sphere, not 4 pi"),
                ("mean cosine", mu * p, mean, "forward is mu = dot(w_l, -d_v) = 1: a forward lobe "
                 "has a positive mean cosine")):
            got = sphere_integral(mu, f)
            err_ref = abs(sphere_integral(mu, mu * r if what == "mean cosine" else r) - want)
            tol = max(10.0 * err_ref, 1e-9)
            if not abs(got - want) <= tol:
                raise CheckFailed(label, f"{name}: {what}", output=what, got=exact(got),
                                  expected=exact(want), error=f"allowed {tol:.2g}, quadrature",
                                  hint=hint if what == "mean cosine" or abs(got - 4 * math.pi) > 1e-3
                                  else "normalised to 4 pi, not 1")
            worst = max(worst, abs(got - want))
    return worst


def _check_hg_extremes(student_hg) -> float:
    extremes = [(1.0, G_EXTREME, "forward peak"), (-1.0, G_EXTREME, "backward tail"),
                (-1.0, -G_EXTREME, "backward peak (g < 0)"), (1.0, -G_EXTREME, "forward tail (g < 0)"),
                (0.9999, G_EXTREME, "next to the forward peak"), (0.5, 0.0, "isotropic")]
    worst = 0.0
    for mu0, g, name in extremes:
        mu = np.array([mu0], F32)
        case = f"{name}, float32"
        got = _plain(_call_float32_only(student_hg, case, mu.copy(), g))
        want = _hg64(mu, g)
        comp = compare("hg", case, "p", got, want, _hg_tolerance(g, F32),
                       inputs_at=lambda idx, mu=mu, g=g: {"mu": exact(mu[0]), "g": exact(g),
                                                          "dtype": "float32"},
                       hint=_hg_hint(mu, g, F32))
        worst = max(worst, comp.largest)
    return worst


def check_hg(hg, seed: int = 0) -> Passed:
    """``hg(mu, g)``: random ``mu`` and ``g`` in float64 and float32 (float32 on an
    array that refuses float64), integral and mean cosine by quadrature, and
    the float32 extremes ``g = +-0.9999`` at ``mu = +-1``."""
    rng = np.random.default_rng(seed)
    errs: list = []
    _check_random_hg(hg, rng, np.float64, errs)
    cases = [(f"g = {g}", (g,), g, lambda m, g=g: _hg64(m, g)) for g in (0.0, 0.3, -0.5, 0.9, -0.9,
                                                                         0.99)]
    moment = _check_moments("hg", hg, cases)
    worst_extreme = _check_hg_extremes(hg)
    _check_random_hg(hg, rng, F32, errs)
    return Passed("hg", f"largest relative error {max(errs):.2g} at random mu and g, "
                  f"{worst_extreme:.2g} at g = +-0.9999 in float32 (allowed from 2e-6 to 1.2e-3 "
                  f"by g); moments within {moment:.1g}", max(max(errs), worst_extreme))


# --- Mie and mixtures -----------------------------------------------------------------------


def check_mie(mie_hazy, mie_murky, seed: int = 0) -> Passed:
    """Nishita's hazy and murky Mie approximations: values against the reference
    in float32 and float64, integral 1, mean cosines 2/5 and 8/17 (closed forms).

    Tolerance: ``x = (1 + mu) / 2`` rounds once, its power ``k`` multiplies that
    relative error by ``k``, and a few more roundings: ``(k + 8) eps``."""
    rng = np.random.default_rng(seed)
    worst = 0.0
    for label, fn, ref, k, mean in (("mie_hazy", mie_hazy, _phase.mie_hazy_eval, 8, 2 / 5),
                                    ("mie_murky", mie_murky, _phase.mie_murky_eval, 32, 8 / 17)):
        for dtype, eps in ((np.float64, EPS64), (F32, EPS32)):
            mu = np.concatenate([rng.uniform(-1, 1, 512), [-1.0, 0.0, 1.0]]).astype(dtype)
            case = f"random mu, {np.dtype(dtype).name}"
            got = np.asarray(call(label, case, fn, mu.copy()))
            require(label, case, got.dtype == dtype, f"returned {got.dtype}, expected "
                    f"{np.dtype(dtype).name}", hint="return the dtype you were given")
            want = ref(mu.astype(np.float64))

            def hint(idx, g, w, mu=mu, ref=ref):
                m = float(mu[idx])
                if matches(g, 4 * math.pi * w, 1e-4):
                    return "normalised to 4 pi, not 1"
                if matches(g, float(ref(np.array([-m]))[0]), 1e-4):
                    return "the lobe is mirrored: forward is mu = 1"
                return None
            comp = compare(label, case, "p", got, want,
                           Tolerance(rtol=(k + 8) * eps, why=f"x^{k} amplifies x's rounding"),
                           axes=("sample",), inputs_at=lambda idx, mu=mu: {"mu": exact(mu[idx])},
                           hint=hint)
            worst = max(worst, comp.largest)
        _check_moments(label, fn, [(label, (), mean, lambda m, ref=ref: ref(m))],
                       mu=np.linspace(-1.0, 1.0, 20001))
    return Passed("mie", f"largest relative error {worst:.2g}; integral 1 and mean cosines "
                  "2/5 (hazy) and 8/17 (murky) by quadrature", worst)


def _lobes():
    return [("HG 0.8 with HG -0.3, weight 0.7", 0.7, 0.8, -0.3),
            ("HG 0.2 with HG 0.9, weight 0.25", 0.25, 0.2, 0.9),
            ("weight 1 (lobe a only)", 1.0, 0.5, -0.5), ("weight 0 (lobe b only)", 0.0, 0.5, -0.5)]


def check_mix(mix, seed: int = 0) -> Passed:
    """``mix(mu, weight, p_a, p_b)`` with HG lobes: values, integral 1 and mean
    cosine ``w g_a + (1 - w) g_b`` (closed form).

    Tolerance: two products and a sum in float64 round on the scale of the
    larger lobe (a form like ``p_b + w (p_a - p_b)`` is as right): ``4 EPS64``
    of ``max(p_a, p_b)``."""
    rng = np.random.default_rng(seed)
    tol = Tolerance(rtol=4 * EPS64, why="two products and a sum, on the larger lobe's scale")
    worst = 0.0
    for name, w, ga, gb in _lobes():
        pa = lambda m, ga=ga: _hg64(m, ga)            # noqa: E731
        pb = lambda m, gb=gb: _hg64(m, gb)            # noqa: E731
        mu = rng.uniform(-1, 1, 256)
        got = call("mix", name, mix, mu.copy(), w, pa, pb)

        def hint(idx, g, want, w=w, pa=pa, pb=pb, mu=mu):
            m = np.array([mu[idx]])
            if matches(g, float((1 - w) * pa(m)[0] + w * pb(m)[0]), 1e-6):
                return "the weights are swapped: weight belongs to the first lobe"
            if matches(g, float(w * pa(m)[0] + pb(m)[0]), 1e-6):
                return "the weights must sum to 1, or the mixture is not normalised"
            return None
        comp = compare("mix", name, "p", got, w * pa(mu) + (1 - w) * pb(mu), tol, axes=("sample",),
                       scale=np.maximum(pa(mu), pb(mu)),
                       inputs_at=lambda idx, mu=mu, w=w, ga=ga, gb=gb: {
                           "mu": exact(mu[idx]), "weight": exact(w), "lobes": f"HG({ga}), HG({gb})"},
                       hint=hint)
        worst = max(worst, comp.largest)
        _check_moments("mix", lambda m, w=w, pa=pa, pb=pb: mix(m, w, pa, pb),
                       [(name, (), w * ga + (1 - w) * gb,
                         lambda m, w=w, pa=pa, pb=pb: w * pa(m) + (1 - w) * pb(m))])
    return Passed("mix", f"largest relative error {worst:.2g}; integral 1 and mean cosine "
                  "w g_a + (1 - w) g_b", worst)


# --- sampling ------------------------------------------------------------------------------


def equal_probability_bins(pdf_mu, n_bins: int, grid=None) -> np.ndarray:
    """Bin edges in ``mu`` holding equal probability under ``2 pi p(mu)``, from the
    cumulative trapezoid of the evaluation on a fine grid (not from any sampler)."""
    mu = _quadrature_grid(20000) if grid is None else grid
    p = 2 * math.pi * pdf_mu(mu)
    cdf = np.concatenate([[0.0], np.cumsum(0.5 * (p[1:] + p[:-1]) * np.diff(mu))])
    cdf /= cdf[-1]
    edges = np.interp(np.linspace(0, 1, n_bins + 1), cdf, mu)
    edges[0], edges[-1] = -1.0, 1.0
    return edges


def chi_square(samples: np.ndarray, edges: np.ndarray) -> tuple[float, float]:
    """Pearson's statistic of a histogram over equal-probability bins, and its
    p-value (``bins - 1`` degrees of freedom)."""
    counts, _ = np.histogram(samples, bins=edges)
    expected = samples.size / (edges.size - 1)
    stat = float(np.sum((counts - expected) ** 2 / expected))
    return stat, float(stats.chi2.sf(stat, edges.size - 2))


#: a correct sampler fails a fixed seed's test with this probability (per test)
P_MIN = 1e-4


def _judge_samples(label, case, mu, pdf, mean, inputs, hint_extra=None) -> float:
    mu = np.asarray(mu, np.float64).reshape(-1)
    require(label, case, bool(np.all(np.isfinite(mu))), "non-finite samples", inputs=inputs,
            hint=hint_extra or "every u in [0, 1) must give a direction")
    require(label, case, bool(np.all(np.abs(mu) <= 1.0)), f"samples outside [-1, 1] "
            f"(from {exact(mu.min())} to {exact(mu.max())})", inputs=inputs)
    stat, p = chi_square(mu, equal_probability_bins(pdf, 40))
    if p < P_MIN:
        se = float(np.std(mu) / math.sqrt(mu.size))
        m = float(np.mean(mu))
        if mean != 0 and abs(m + mean) < 5 * se:
            hint = "the samples are mirrored: g > 0 must scatter forward (mu near 1)"
        elif label == "sample_mix":
            hint = ("each sample comes from one lobe, chosen with that lobe's weight (a blend "
                    "of two samples is a sample of neither)")
        else:
            hint = "the histogram does not follow the evaluation: invert its cumulative " \
                   "distribution exactly"
        raise CheckFailed(label, case, inputs=inputs, output="chi-square p-value", got=f"{p:.3g}",
                          expected=f">= {P_MIN:g}", error=f"statistic {stat:.4g} on 39 degrees of "
                          f"freedom; sample mean of mu {m:+.4f}, the evaluation's {mean:+.4f}",
                          hint=hint)
    return p


def check_sample_hg(sample_hg, seed: int = 0, n: int = 200_000) -> Passed:
    """``sample_hg(g, u) -> mu`` for uniform ``u`` in [0, 1): a chi-square test of
    200 000 samples against HG's evaluation, for ``g`` from -0.6 to 0.99 and 0;
    the extremes ``u = 0`` and ``u -> 1`` must give ``mu`` in [-1, 1]."""
    rng = np.random.default_rng(seed)
    worst = 1.0
    for g in (0.0, 0.3, -0.6, 0.9, 0.99):
        u = rng.random(n)
        u[:2] = (0.0, np.nextafter(1.0, 0.0))
        case = f"g = {g}, {n} samples"
        mu = call("sample_hg", case, sample_hg, g, u.copy(), inputs={"g": exact(g)})
        p = _judge_samples("sample_hg", case, mu, lambda m, g=g: _hg64(m, g), g, {"g": exact(g)},
                           hint_extra="g = 0 is isotropic: does your inverse divide by g?"
                           if g == 0 else None)
        worst = min(worst, p)
    return Passed("sample_hg", f"chi-square p-values >= {worst:.2g} (fails below {P_MIN:g}) "
                  "for g = 0, 0.3, -0.6, 0.9, 0.99", worst)


def check_sample_mix(sample_mix, seed: int = 0, n: int = 200_000) -> Passed:
    """``sample_mix(weight, sample_a, sample_b, rng, n) -> mu``: lobe selection
    against the mixture's evaluation (chi-square), lobes sampled by the
    reference's HG inverse."""
    rng = np.random.default_rng(seed)
    worst = 1.0
    for name, w, ga, gb in _lobes()[:2]:
        lobe_rng = np.random.default_rng(seed + 1)
        sa = lambda k, ga=ga: _phase.hg_sample_mu(ga, lobe_rng.random(k))     # noqa: E731
        sb = lambda k, gb=gb: _phase.hg_sample_mu(gb, lobe_rng.random(k))     # noqa: E731
        case = f"{name}, {n} samples"
        inputs = {"weight": exact(w), "lobes": f"HG({ga}), HG({gb})"}
        mu = call("sample_mix", case, sample_mix, w, sa, sb, rng, n, inputs=inputs)
        require("sample_mix", case, np.size(mu) == n, f"{np.size(mu)} samples, expected {n}",
                inputs=inputs)
        p = _judge_samples("sample_mix", case, mu,
                           lambda m, w=w, ga=ga, gb=gb: w * _hg64(m, ga) + (1 - w) * _hg64(m, gb),
                           w * ga + (1 - w) * gb, inputs)
        worst = min(worst, p)
    return Passed("sample_mix", f"chi-square p-values >= {worst:.2g} (fails below {P_MIN:g})", worst)


# --- in the renderer ------------------------------------------------------------------------


def phase_with(hg, mie_hazy=None, mie_murky=None, mix=None):
    """The renderer's per-pixel phase stage, ``phase_eval_directions(spec, w_l,
    d)``, with the student's functions for the lobes they wrote (the
    reference's for the others), evaluated at ``mu = dot(w_l, -d)``."""
    own = {"hg": lambda spec, mu: hg(mu, float(spec.g))}
    if mie_hazy is not None:
        own["mie_hazy"] = lambda spec, mu: mie_hazy(mu)
    if mie_murky is not None:
        own["mie_murky"] = lambda spec, mu: mie_murky(mu)
    reference = _phase.phase_eval

    def phase_eval(spec, mu):
        if spec.type == "mix":
            w = float(spec.weight)
            pa, pb = (lambda m: phase_eval(spec.a, m)), (lambda m: phase_eval(spec.b, m))
            return mix(mu, w, pa, pb) if mix is not None else w * pa(mu) + (1 - w) * pb(mu)
        if spec.type in own:
            return own[spec.type](spec, mu)
        return reference(spec, mu)

    def phase_eval_directions(spec, w_l, d):
        mu, _, _ = _phase.cosine_terms(w_l, d)
        return phase_eval(spec, np.asarray(mu))
    return phase_eval_directions


def check_render(hg) -> Passed:
    """The wax block lit from behind (``wax_back``, HG g = 0.4, ``multiple``) with
    your ``hg`` in the renderer, against the reference's render.

    Tolerance: ``1e-5`` of the brightest pixel, the float32 phase values'
    own error (``_hg_tolerance`` at g = 0.4, about 5e-6) doubled."""
    scene, medium = builtin("wax_back", pixels=20, slices=20, volume=20, light_buffer=20)
    want = render(scene, "multiple", "numpy", medium=medium).image
    with student_stages(phase_eval_directions=phase_with(hg)):
        got = render(scene, "multiple", "numpy", medium=medium).image
    tol = Tolerance(rtol=2 * _hg_tolerance(0.4, F32).rtol, why="the phase values' float32 error")
    comp = compare_images("render", "wax lit from behind, multiple", got, want, tol,
                          hint=lambda *_: "run the hg check first")
    return Passed("render", f"your HG renders the wax to within {comp.largest:.2g} of the "
                  "reference", comp.largest)


CHECKS = (
    (check_hg, ("hg",)),
    (check_mie, ("mie_hazy", "mie_murky")),
    (check_mix, ("mix",)),
    (check_sample_hg, ("sample_hg",)),
    (check_sample_mix, ("sample_mix",)),
    (check_render, ("hg",)),
)
