"""Lesson 2's checker: the reference and other correct forms pass; the
plausible wrong answers kept here fail (half-voxel offsets, axis order,
density outside the box, nearest voxel; first-order and linearised
transmittance; closed forms without their limit or a factor)."""
from __future__ import annotations

import math

import array_api_compat.numpy as xp
import numpy as np
import pytest

from cpu_reference import sampling
from lessons import lesson02_ground_truth as L
from lessons.checking import CheckFailed
from volgi import closed_forms


def _reference_trilinear(grid, box_min, box_max, points):
    lo = np.asarray(box_min, float)
    vox = (np.asarray(box_max, float) - lo) / np.array(grid.shape[::-1])
    g = sampling.world_to_grid(points[:, 0], points[:, 1], points[:, 2], lo, vox)
    return sampling.trilinear(xp, grid.reshape(-1), grid.shape, *g)


def _trapezoid(sigma_t, t0, t1, n):
    """Correct too: the trapezoid rule is exact for linear extinction and second order."""
    t = np.linspace(t0, t1, n + 1)
    v = sigma_t(t)
    return float(np.exp(-np.sum(0.5 * (v[1:] + v[:-1])) * (t1 - t0) / n))


def _midpoint_product(sigma_t, t0, t1, n):
    """Correct too: a product of per-step transmittances (as a slicer does)."""
    dt = (t1 - t0) / n
    T = 1.0
    for k in range(n):
        T *= math.exp(-float(sigma_t(np.array([t0 + (k + 0.5) * dt]))[0]) * dt)
    return T


def test_reference_and_other_correct_forms_pass():
    L.check_trilinear(_reference_trilinear)
    for march in (_trapezoid, _midpoint_product):
        L.check_transmittance(march)
    L.check_slab(closed_forms.slab_reflected, closed_forms.slab_transmitted)


def _with_reference(transform):
    def wrong(grid, lo, hi, pts):
        return transform(np.asarray(grid), np.asarray(lo, float), np.asarray(hi, float),
                         np.asarray(pts, float))
    return wrong


def _inside(pts, lo, hi):
    return np.all((pts >= lo) & (pts <= hi), axis=1)


def _vox(grid, lo, hi):
    return (hi - lo) / np.array(grid.shape[::-1])


WRONG_TRILINEAR = [
    ("node-centred (voxel i at box_min + i voxel)", _with_reference(
        lambda g, lo, hi, p: _reference_trilinear(g, lo, hi, np.clip(p + _vox(g, lo, hi) / 2, lo, hi))
        * _inside(p, lo, hi)), "half a voxel"),
    ("grid indexed (x, y, z)", _with_reference(
        lambda g, lo, hi, p: _reference_trilinear(g.transpose(2, 1, 0), lo, hi, p)), r"\(z, y, x\)"),
    ("density outside the box", _with_reference(
        lambda g, lo, hi, p: _reference_trilinear(g, lo, hi, np.clip(p, lo, hi))), "zero outside"),
    ("nearest voxel", _with_reference(
        lambda g, lo, hi, p: g[tuple(np.clip(((p - lo) / _vox(g, lo, hi)).astype(int), 0,
                                             np.array(g.shape[::-1]) - 1)[:, ::-1].T)]
        * _inside(p, lo, hi)), "nearest"),
]


def _left_riemann(sigma_t, t0, t1, n):
    dt = (t1 - t0) / n
    return float(np.exp(-np.sum(sigma_t(t0 + np.arange(n) * dt)) * dt))


def _without_dt(sigma_t, t0, t1, n):
    dt = (t1 - t0) / n
    return float(np.exp(-np.sum(sigma_t(t0 + (np.arange(n) + 0.5) * dt))))


def _linearised(sigma_t, t0, t1, n):
    dt = (t1 - t0) / n
    return float(1 - np.sum(sigma_t(t0 + (np.arange(n) + 0.5) * dt)) * dt)


def _endpoints_of_n(sigma_t, t0, t1, n):
    t = np.linspace(t0, t1, n)                       # n points, both ends, one step short
    return float(np.exp(-np.sum(sigma_t(t)) * (t1 - t0) / n))


WRONG_TRANSMITTANCE = [
    ("left Riemann sum (first order)", _left_riemann, "middle of each step"),
    ("step length forgotten", _without_dt, "step length"),
    ("linear in tau", _linearised, "not linear"),
    ("n points with both ends", _endpoints_of_n, "transmittance"),
]


def _naive_transmitted(w, E, p, mu0, mu, tau):
    return w * E * p * mu0 / (mu0 - mu) * (math.exp(-tau / mu0) - math.exp(-tau / mu))


WRONG_SLAB = [
    ("transmitted 0/0 at mu = mu0", (closed_forms.slab_reflected, _naive_transmitted), "limit"),
    ("mu0 factor missing", (lambda w, E, p, mu0, mu, tau: closed_forms.slab_reflected(
        w, E, p, mu0, mu, tau) / mu0, closed_forms.slab_transmitted), "mu0 is missing"),
    ("exponentials swapped", (closed_forms.slab_reflected, lambda *a: -closed_forms.slab_transmitted(
        *a)), "positive"),
    ("phase value forgotten", (lambda w, E, p, mu0, mu, tau: closed_forms.slab_reflected(
        w, E, 1.0, mu0, mu, tau), closed_forms.slab_transmitted), "phase value"),
]


@pytest.mark.parametrize("label, wrong, hint", WRONG_TRILINEAR, ids=[w[0] for w in WRONG_TRILINEAR])
def test_wrong_trilinear_fails(label, wrong, hint):
    with pytest.raises(CheckFailed, match=hint):
        L.check_trilinear(wrong)


@pytest.mark.parametrize("label, wrong, hint", WRONG_TRANSMITTANCE,
                         ids=[w[0] for w in WRONG_TRANSMITTANCE])
def test_wrong_transmittance_fails(label, wrong, hint):
    with pytest.raises(CheckFailed, match=hint):
        L.check_transmittance(wrong)


@pytest.mark.parametrize("label, pair, hint", WRONG_SLAB, ids=[w[0] for w in WRONG_SLAB])
def test_wrong_closed_form_fails(label, pair, hint):
    with pytest.raises(CheckFailed, match=hint):
        L.check_slab(*pair)


def test_the_quadrature_agrees_with_the_closed_forms():
    """Two independent routes to the same number (quadrature vs the spec's forms)."""
    for mu in (0.3, 0.6, 0.9):
        q = L.slab_by_quadrature("reflected", 0.8, 1.0, 0.1, 0.6, mu, 2.0)
        assert math.isclose(q, closed_forms.slab_reflected(0.8, 1.0, 0.1, 0.6, mu, 2.0), rel_tol=1e-12)
        q = L.slab_by_quadrature("transmitted", 0.8, 1.0, 0.1, 0.6, mu, 2.0)
        assert math.isclose(q, closed_forms.slab_transmitted(0.8, 1.0, 0.1, 0.6, mu, 2.0),
                            rel_tol=1e-12)


def test_float32_ground_truth_is_refused_with_the_reason():
    """Lesson 2 asks for float64 (its starters say so); an answer right only to
    float32 fails with that reason, not a bare "allowed 7.1e-15"."""
    from lessons.checking import PRECISION_HINT

    def trilinear32(grid, lo, hi, points):
        return _reference_trilinear(grid.astype(np.float32), lo, hi,
                                    points.astype(np.float32)).astype(np.float32)
    for check, wrong in ((L.check_trilinear, trilinear32),
                         (L.check_transmittance, lambda *a: float(np.float32(_trapezoid(*a))))):
        with pytest.raises(CheckFailed) as e:
            check(wrong)
        assert PRECISION_HINT in str(e.value), str(e.value)
