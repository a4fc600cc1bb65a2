"""Lesson 11's checker: the worked answer and other correct forms pass; the
plausible wrong answers kept here fail (the midpoint source, the front-face
source, no albedo, not per unit volume, no shadow, NaN where there is no
medium)."""
from __future__ import annotations

import numpy as np
import pytest

from lessons import lesson11_multiple_scattering as L
from lessons.checking import CheckFailed


def _difference_of_transmittances(sigma_t, albedo, tau_front, chord):
    """Correct too: what reaches the front face minus what leaves the back."""
    return albedo * (np.exp(-tau_front) - np.exp(-(tau_front + sigma_t * chord))) / chord


def _one_minus_exp_looped(sigma_t, albedo, tau_front, chord):
    """Correct too: element by element with math, 1 - exp (accurate enough for
    the clearest stratum checked, sigma_t c = 1e-6)."""
    import math
    out = np.empty_like(np.asarray(sigma_t, np.float64))
    for idx in np.ndindex(out.shape):
        lost = 1.0 - math.exp(-sigma_t[idx] * chord)
        out[idx] = albedo[idx] * math.exp(-tau_front[idx]) * lost / chord
    return out


def test_correct_forms_pass():
    for fn in (_difference_of_transmittances, _one_minus_exp_looped):
        L.check_slab(fn)
        L.check_energy(fn)
        L.check_monte_carlo(fn)
    L.check_render(_difference_of_transmittances)


def _midpoint(sigma_t, albedo, tau_front, chord):
    return albedo * sigma_t * np.exp(-tau_front - 0.5 * sigma_t * chord)


def _front_face(sigma_t, albedo, tau_front, chord):
    return albedo * sigma_t * np.exp(-tau_front)


def _no_albedo(sigma_t, albedo, tau_front, chord):
    return np.exp(-tau_front) * -np.expm1(-sigma_t * chord) / chord


def _not_per_volume(sigma_t, albedo, tau_front, chord):
    return albedo * np.exp(-tau_front) * -np.expm1(-sigma_t * chord)


def _no_shadow(sigma_t, albedo, tau_front, chord):
    return albedo * -np.expm1(-sigma_t * chord) / chord


def _divides_by_sigma(sigma_t, albedo, tau_front, chord):
    """Right where there is medium, NaN where there is none."""
    return albedo * np.exp(-tau_front) * -np.expm1(-sigma_t * chord) / chord \
        * sigma_t / sigma_t


WRONG = [
    ("midpoint source", _midpoint, "first order"),
    ("front-face source", _front_face, "front face only"),
    ("no albedo", _no_albedo, "albedo is missing"),
    ("not per unit volume", _not_per_volume, "divide the stratum's scattered light"),
    ("no shadow", _no_shadow, "sun's transmittance"),
    ("NaN without medium", _divides_by_sigma, "no medium scatters nothing"),
]


@pytest.mark.parametrize("label, wrong, hint", WRONG, ids=[w[0] for w in WRONG])
def test_wrong_source_fails(label, wrong, hint):
    with pytest.raises(CheckFailed, match=hint):
        L.check_slab(wrong)


@pytest.mark.parametrize("label", ["midpoint source", "no shadow"])
def test_wrong_sources_break_the_energy_balance(label):
    with pytest.raises(CheckFailed, match="telescope"):
        L.check_energy({w[0]: w[1] for w in WRONG}[label])


@pytest.mark.parametrize("label", ["midpoint source", "no shadow", "not per unit volume"])
def test_wrong_sources_fail_against_delta_tracking(label):
    """Delta tracking's first collisions, independent of the closed form."""
    with pytest.raises(CheckFailed, match="first collision falls in the stratum"):
        L.check_monte_carlo({w[0]: w[1] for w in WRONG}[label])


def test_delta_tracking_counts_follow_the_closed_form():
    """The Monte Carlo reference itself: a homogeneous row's first collisions
    against exp(-sigma z0) - exp(-sigma z1) (binomial, |z| < 5)."""
    sigma, chord, photons = np.full(6, 1.5), 0.4, 100_000
    counts = L.first_collisions(sigma, chord, photons)
    z0 = chord * np.arange(6)
    p = np.exp(-1.5 * z0) - np.exp(-1.5 * (z0 + chord))
    assert np.all(np.abs(counts - photons * p) < 5 * np.sqrt(photons * p * (1 - p)))


def test_midpoint_source_fails_the_render_too():
    with pytest.raises(CheckFailed, match="render"):
        L.check_render(_midpoint)


@pytest.mark.parametrize("source", [
    "from cpu_reference.diffusion import stratum_source\n",
    "import cpu_reference.diffusion as D\n\ndef stratum_source(s, a, t, c):\n"
    "    return D.stratum_source(s, a, t, c)\n",
    "from tests.lesson_solutions.lesson11.source import stratum_source\n",
], ids=["reference re-exported", "reference wrapped", "worked answer"])
def test_a_source_that_is_not_the_students_is_refused(tmp_path, source):
    from lessons.course import run_checks, start
    start(11, tmp_path / "l11")
    (tmp_path / "l11" / "source.py").write_text(source)
    outcomes = run_checks(11, tmp_path / "l11")
    assert all(isinstance(o, CheckFailed) and o.case == "not your own code" for o in outcomes), \
        [str(o) for o in outcomes]
