"""Phase functions: normalisation, mean cosine, orientation, stability, backends
agree, sampling matches evaluation.

Expected values come from physics (integral 1 over the sphere, HG mean cosine
g, HG closed form at mu = +-1) and from independent quadrature (scipy); the
samplers are checked against the evaluation by a chi-square test.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy import integrate, stats

from cpu_reference.phase import (PHASE_FUNCTIONS, hg_sample_mu, phase_eval,
                                 phase_mean_cosine, phase_sample)
from tests.devices import DEVICES
from volgi.scene import PhaseSpec


HG = lambda g: PhaseSpec("hg", g=g)  # noqa: E731


def _specs_at(g):
    return [PhaseSpec("hg", g=g), PhaseSpec("schlick", g=g), PhaseSpec("cornette_shanks", g=g)]


EVAL_SPECS = ([PhaseSpec("isotropic"), PhaseSpec("mie_hazy"), PhaseSpec("mie_murky")]
              + [s for g in (-0.9999, -0.99, -0.9, -0.5, 0.0, 0.3, 0.9, 0.99, 0.9999)
                 for s in _specs_at(g)]
              + [PhaseSpec("mix", weight=0.7, a=HG(0.9), b=HG(-0.5)),
                 PhaseSpec("mix", weight=0.4, a=HG(-0.99), b=PhaseSpec("mie_murky"))])

SAMPLE_SPECS = ([PhaseSpec("isotropic"), PhaseSpec("mie_hazy"), PhaseSpec("mie_murky")]
                + [s for g in (-0.99, -0.9, 0.9, 0.99) for s in _specs_at(g)]
                + [PhaseSpec("mix", weight=0.7, a=HG(0.9), b=HG(-0.5)),
                   PhaseSpec("mix", weight=0.4, a=HG(-0.99), b=PhaseSpec("mie_murky"))])


def _name(spec):
    if spec.type == "mix":
        return f"mix({spec.weight}:{_name(spec.a)},{_name(spec.b)})"
    return f"{spec.type}({spec.g})" if "g" in PHASE_FUNCTIONS[spec.type][1] else spec.type


def _sphere_integral(spec, lo=-1.0, hi=1.0, f=lambda mu: 1.0):
    """``2 pi int_lo^hi f(mu) p(mu) dmu`` by adaptive quadrature, split where the
    peaks are (mu = +-1)."""
    pts = [p for p in (-1 + 1e-6, -1 + 1e-4, -1 + 1e-2, 1 - 1e-2, 1 - 1e-4, 1 - 1e-6)
           if lo < p < hi]
    edges = [lo] + pts + [hi]
    total = 0.0
    for a, b in zip(edges[:-1], edges[1:]):
        total += integrate.quad(lambda m: f(m) * float(phase_eval(spec, np.float64(m))),
                                a, b, limit=200, epsabs=1e-13, epsrel=1e-11)[0]
    return 2.0 * math.pi * total


class TestEvaluation:
    def test_registry_names(self):
        from volgi.registry import PHASE_TYPES
        assert set(PHASE_FUNCTIONS) == set(PHASE_TYPES)

    @pytest.mark.parametrize("spec", EVAL_SPECS, ids=_name)
    def test_integral_is_one(self, spec):
        assert _sphere_integral(spec) == pytest.approx(1.0, abs=2e-6)

    @pytest.mark.parametrize("g", [-0.95, -0.5, 0.0, 0.2, 0.7, 0.95, 0.99])
    def test_hg_mean_cosine_is_g(self, g):
        assert _sphere_integral(HG(g), f=lambda m: m) == pytest.approx(g, abs=1e-6)
        assert phase_mean_cosine(HG(g)) == pytest.approx(g, abs=1e-4)

    @pytest.mark.parametrize("g", [0.95, -0.95])
    def test_orientation(self, g):
        """g > 0 peaks forward (mu = 1), g < 0 backward (mu = -1)."""
        mu = np.linspace(-1.0, 1.0, 2001)
        for spec in _specs_at(g):
            p = phase_eval(spec, mu)
            assert mu[np.argmax(p)] == (1.0 if g > 0 else -1.0), spec
            if spec.type != "cornette_shanks":   # (1 + mu^2) makes CS rise again at mu = -+1
                assert np.all(np.diff(p) > 0) if g > 0 else np.all(np.diff(p) < 0)

    @pytest.mark.parametrize("dtype", [np.float32, np.float64])
    @pytest.mark.parametrize("g", [0.9999, -0.9999])
    def test_stable_near_g_one(self, dtype, g):
        """Closed form at the peak: ``(1 + |g|) / (4 pi (1 - |g|)^2)``; naive float32 is inf."""
        mu = np.array([1.0, -1.0, 0.0, 0.9999, -0.9999], dtype=dtype)
        p = phase_eval(HG(g), mu)
        assert p.dtype == dtype and np.all(np.isfinite(p)) and np.all(p > 0)
        ag = abs(g)   # g is a Python float: only mu is rounded to dtype
        peak = (1 + ag) / (4 * math.pi * (1 - ag) ** 2)
        i_peak = 0 if g > 0 else 1
        assert p[i_peak] == pytest.approx(peak, rel=1e-5)
        ref = phase_eval(HG(g), mu.astype(np.float64))
        np.testing.assert_allclose(p, ref, rtol=1e-5 if dtype == np.float32 else 1e-12)
        for spec in _specs_at(g):
            assert np.all(np.isfinite(phase_eval(spec, mu)))

    @pytest.mark.parametrize("spec", EVAL_SPECS, ids=_name)
    def test_torch_matches_numpy(self, spec):
        mu = np.linspace(-1.0, 1.0, 257)
        for np_dt, t_dt, rtol in ((np.float64, torch.float64, 1e-12),
                                  (np.float32, torch.float32, 1e-5)):
            ref = phase_eval(spec, mu.astype(np_dt))
            got = phase_eval(spec, torch.tensor(mu.astype(np_dt)))
            assert got.dtype == t_dt
            np.testing.assert_allclose(got.numpy(), ref, rtol=rtol)

    @pytest.mark.parametrize("device", DEVICES)
    def test_warp_matches_numpy(self, device):
        from gpu_warp.phase import eval_phase_warp
        mu = np.concatenate([np.linspace(-1.0, 1.0, 513), [1 - 1e-4, -1 + 1e-4]])
        mu = mu.astype(np.float32)
        for spec in EVAL_SPECS:
            # Warp forms g, 1 - g and 1 + g in float64 on the host: the
            # reference is the exact g at the same float32 mu
            ref = phase_eval(spec, mu.astype(np.float64))
            got = eval_phase_warp(spec, mu, device)
            assert np.all(np.isfinite(got)), _name(spec)
            np.testing.assert_allclose(got, ref, rtol=2e-5, err_msg=_name(spec))


def _chi_square_pvalue(spec, mu_samples, n_bins=20):
    """Bins of equal probability (quantiles of a dense numerical CDF); expected
    counts from adaptive quadrature of the evaluation over each bin."""
    grid = np.unique(np.concatenate([np.linspace(-1, 1, 200001),
                                     1 - np.geomspace(1e-9, 1e-2, 4000),
                                     -1 + np.geomspace(1e-9, 1e-2, 4000)]))
    pdf = 2 * math.pi * phase_eval(spec, grid)
    cdf = np.concatenate([[0.0], np.cumsum(0.5 * (pdf[1:] + pdf[:-1]) * np.diff(grid))])
    cdf /= cdf[-1]
    edges = np.interp(np.linspace(0, 1, n_bins + 1), cdf, grid)
    edges[0], edges[-1] = -1.0, 1.0
    edges = np.unique(edges)
    probs = np.array([_sphere_integral(spec, a, b) for a, b in zip(edges[:-1], edges[1:])])
    probs /= probs.sum()
    observed, _ = np.histogram(np.clip(mu_samples, -1, 1), bins=edges)
    return stats.chisquare(observed, probs * observed.sum()).pvalue


class TestSampling:
    N = 100_000

    def test_hg_inverse_cdf_ends(self):
        for g in (-0.9999, -0.5, 0.0, 0.5, 0.9999):
            assert hg_sample_mu(g, 0.0) == pytest.approx(-1.0)
            assert hg_sample_mu(g, 1.0) == pytest.approx(1.0)

    @pytest.mark.parametrize("spec", SAMPLE_SPECS, ids=_name)
    def test_numpy_sampler_matches_eval(self, spec):
        mu = phase_sample(spec, np.random.default_rng(1234), self.N)
        assert mu.shape == (self.N,) and np.all(np.abs(mu) <= 1)
        assert _chi_square_pvalue(spec, mu) > 1e-3

    @pytest.mark.parametrize("device", DEVICES)
    def test_warp_sampler_matches_eval(self, device):
        from gpu_warp.phase import sample_phase_warp
        for i, spec in enumerate(SAMPLE_SPECS):
            mu = sample_phase_warp(spec, self.N, seed=17 + i, device=device,
                                   w_in=(0.3, -0.8, 0.52))
            assert np.all(np.isfinite(mu)), _name(spec)
            p_value = _chi_square_pvalue(spec, mu.astype(np.float64))
            assert p_value > 1e-3, _name(spec)
