"""Lesson 6's checker: the reference and other correct forms pass; the
plausible wrong answers kept here fail, the issue's two among them (a float64
fallback passed; a flipped g never reached the mean-cosine hint)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from cpu_reference.phase import hg_eval, hg_sample_mu, mie_hazy_eval, mie_murky_eval
from lessons import lesson06_phase_functions as L
from lessons.checking import CheckFailed


def _hg_mirror_forms(mu, g):
    """Correct too: stable d for both signs through |g| and the mirrored mu."""
    s = 1.0 if g >= 0 else -1.0
    a, m = abs(g), s * mu
    d = (1.0 - a) ** 2 + (2.0 * a) * (1.0 - m)
    return ((1.0 - a) * (1.0 + a) / (4 * math.pi)) * d ** -1.5


def _mie_by_power(k, floor, peak):
    def p(mu):
        return (floor + peak * ((1 + mu) / 2) ** k) / (4 * np.pi)
    return p


def _sample_hg_textbook_guarded(g, u):
    """Correct too: the textbook inverse with g = 0 taken apart."""
    u = np.asarray(u, np.float64)
    if abs(g) < 1e-3:
        return 2 * u - 1
    s = (1 - g * g) / (1 - g + 2 * g * u)
    return np.clip((1 + g * g - s * s) / (2 * g), -1, 1)


def _sample_mix_by_index(weight, sample_a, sample_b, rng, n):
    """Correct too: draw both lobes' counts first, then shuffle."""
    k = rng.binomial(n, weight)
    out = np.concatenate([sample_a(k), sample_b(n - k)])
    rng.shuffle(out)
    return out


def test_reference_and_other_correct_forms_pass():
    L.check_hg(hg_eval)
    L.check_hg(_hg_mirror_forms)
    L.check_mie(mie_hazy_eval, mie_murky_eval)
    L.check_mie(_mie_by_power(8, 0.5, 4.5), _mie_by_power(32, 0.5, 16.5))
    L.check_mix(lambda mu, w, pa, pb: w * pa(mu) + (1 - w) * pb(mu))
    L.check_mix(lambda mu, w, pa, pb: pb(mu) + w * (pa(mu) - pb(mu)))
    L.check_sample_hg(hg_sample_mu)
    L.check_sample_hg(_sample_hg_textbook_guarded)
    L.check_sample_mix(_sample_mix_by_index)
    L.check_render(_hg_mirror_forms)


def _naive(mu, g):
    return (1 - g * g) / (4 * np.pi * (1 + g * g - 2 * g * mu) ** 1.5)


def _forward_only(mu, g):
    d = (1 - g) ** 2 + 2 * g * (1 - mu)
    return (1 - g) * (1 + g) / (4 * np.pi) / (d * np.sqrt(d))


def _fallback_astype(mu, g):
    return hg_eval(mu.astype(np.float64), g).astype(mu.dtype)


def _fallback_asarray(mu, g):
    """Escapes the float32-only array; caught by its correctly rounded values."""
    return hg_eval(np.asarray(mu, dtype=np.float64), g).astype(np.asarray(mu).dtype)


def _fallback_scalar(mu, g):
    g64 = np.float64(g)
    return ((1 - g64) * (1 + g64) / (4 * np.pi) / (
        (1 - g64) ** 2 + 2 * g64 * (1 - mu)) ** 1.5).astype(mu.dtype)


WRONG_HG = [
    ("naive denominator", _naive, "cancels"),
    ("stable for g >= 0 only", _forward_only, "cancels"),
    ("float64 fallback by astype", _fallback_astype, "float64"),
    ("float64 fallback by asarray", _fallback_asarray, "correctly rounded float64"),
    ("float64 scalar in the arithmetic", _fallback_scalar, "float64"),
    ("normalised to 4 pi", lambda mu, g: 4 * np.pi * hg_eval(mu, g), "4 pi"),
    ("mu flipped", lambda mu, g: hg_eval(-mu, g), "mirrored.*mean cosine"),
    ("g flipped", lambda mu, g: hg_eval(mu, -g), "mirrored.*mean cosine"),
]
WRONG_MIE = [
    ("hazy normalised to 4 pi", (lambda mu: 4 * np.pi * mie_hazy_eval(mu), mie_murky_eval), "4 pi"),
    ("hazy mirrored", (lambda mu: mie_hazy_eval(-mu), mie_murky_eval), "mirrored"),
    ("murky without its isotropic floor", (mie_hazy_eval, _mie_by_power(32, 0.0, 16.5)), "mie_murky"),
    ("powers swapped", (_mie_by_power(32, 0.5, 4.5), _mie_by_power(8, 0.5, 16.5)), "mie_hazy"),
]
WRONG_MIX = [
    ("weights swapped", lambda mu, w, pa, pb: (1 - w) * pa(mu) + w * pb(mu), "swapped"),
    ("weights not summing to 1", lambda mu, w, pa, pb: w * pa(mu) + pb(mu), "sum to 1"),
    ("product of lobes", lambda mu, w, pa, pb: pa(mu) * pb(mu), "mix"),
]


def _textbook(g, u):
    return (1 + g * g - ((1 - g * g) / (1 - g + 2 * g * u)) ** 2) / (2 * g)


WRONG_SAMPLE_HG = [
    ("textbook inverse, divides by g", _textbook, "divide by g"),
    ("g flipped", lambda g, u: hg_sample_mu(-g, u), "mirrored"),
    ("uniform mu", lambda g, u: 2 * u - 1, "evaluation"),
    ("u squared", lambda g, u: hg_sample_mu(g, u * u), "evaluation"),
]
WRONG_SAMPLE_MIX = [
    ("weights swapped", lambda w, a, b, rng, n: _sample_mix_by_index(1 - w, a, b, rng, n), "one lobe"),
    ("blend of two samples", lambda w, a, b, rng, n: w * a(n) + (1 - w) * b(n), "one lobe"),
    ("lobe a only", lambda w, a, b, rng, n: a(n), "one lobe"),
]


@pytest.mark.parametrize("label, wrong, hint", WRONG_HG, ids=[w[0] for w in WRONG_HG])
def test_wrong_hg_fails(label, wrong, hint):
    with pytest.raises(CheckFailed, match=f"(?s){hint}"):
        with np.errstate(all="ignore"):
            L.check_hg(wrong)


@pytest.mark.parametrize("label, pair, hint", WRONG_MIE, ids=[w[0] for w in WRONG_MIE])
def test_wrong_mie_fails(label, pair, hint):
    with pytest.raises(CheckFailed, match=hint):
        L.check_mie(*pair)


@pytest.mark.parametrize("label, wrong, hint", WRONG_MIX, ids=[w[0] for w in WRONG_MIX])
def test_wrong_mixture_fails(label, wrong, hint):
    with pytest.raises(CheckFailed, match=hint):
        L.check_mix(wrong)


@pytest.mark.parametrize("label, wrong, hint", WRONG_SAMPLE_HG, ids=[w[0] for w in WRONG_SAMPLE_HG])
def test_wrong_hg_sampler_fails(label, wrong, hint):
    with pytest.raises(CheckFailed, match=hint):
        with np.errstate(all="ignore"):
            L.check_sample_hg(wrong)


@pytest.mark.parametrize("label, wrong, hint", WRONG_SAMPLE_MIX, ids=[w[0] for w in WRONG_SAMPLE_MIX])
def test_wrong_mixture_sampler_fails(label, wrong, hint):
    with pytest.raises(CheckFailed, match=hint):
        L.check_sample_mix(wrong)


def test_float32_only_array_refuses_float64_and_keeps_float32():
    a = np.linspace(-1, 1, 5).astype(np.float32).view(L.Float32Only)
    assert (2.0 * a + 1.0).dtype == np.float32                       # Python floats are fine
    with pytest.raises(L.Float64Used):
        a.astype(np.float64)
    with pytest.raises(L.Float64Used):
        np.sqrt(np.abs(a)) * np.float64(2.0)


def test_naive_form_really_is_infinite_at_the_extreme():
    with np.errstate(divide="ignore"):
        assert not np.isfinite(_naive(np.array([1.0], np.float32), L.G_EXTREME)[0])


def test_chi_square_bins_hold_equal_probability_of_the_evaluation():
    """The bins come from the evaluation's CDF: HG's closed-form CDF gives each 1/40."""
    g = 0.7
    edges = L.equal_probability_bins(lambda m: hg_eval(m, g), 40)
    cdf = (1 - g * g) / (2 * g) * (1 / np.sqrt(1 + g * g - 2 * g * edges) - 1 / (1 + g))
    np.testing.assert_allclose(np.diff(cdf), 1 / 40, rtol=1e-4)


FORMULAS = ("(1 - g)^2 + 2 g (1 - mu)", "(1 + g)^2 - 2 g (1 + mu)", "d = 1 + g^2", "4.5 (")


def test_messages_never_print_the_formula():
    for _, wrong, _ in WRONG_HG:
        with pytest.raises(CheckFailed) as e:
            with np.errstate(all="ignore"):
                L.check_hg(wrong)
        assert not any(f in str(e.value) for f in FORMULAS), str(e.value)


def test_a_float32_answer_where_float64_is_asked_says_so():
    """Lesson 6's mixture asks for float64 (its starter says so): a float32
    answer, right to float32, is refused with the reason, not a bare number."""
    from lessons.checking import PRECISION_HINT

    def mix32(mu, w, pa, pb):
        return (np.float32(w) * pa(mu).astype(np.float32)
                + np.float32(1 - w) * pb(mu).astype(np.float32))
    with pytest.raises(CheckFailed) as e:
        L.check_mix(mix32)
    assert PRECISION_HINT in str(e.value)
    L.check_mix(lambda mu, w, pa, pb: w * pa(mu) + (1 - w) * pb(mu))
