"""Lesson 2 checker: trilinear sampling, transmittance by ray marching, and
the slab's closed forms.

Expected values come from outside the code under test: trilinear sampling
from SciPy's ``ndimage.map_coordinates`` (order 1, clamped: an independent
library) with zero outside the box; transmittance from the closed-form
optical depth of each profile (constant, linear and sinusoidal extinction),
and the measured convergence order of the march on the sinusoid; the slab's
single scattering from SciPy's adaptive quadrature of the single-scattering
integral along the slab's depth.
"""
from __future__ import annotations

import math

import numpy as np
from scipy import integrate, ndimage

from measure.metrics import convergence_order

from .checking import EPS64, CheckFailed, Passed, Tolerance, call, compare, exact, matches, require

__all__ = ["CHECKS", "check_trilinear", "check_transmittance", "check_slab", "PROFILES",
           "STEP_COUNTS", "slab_by_quadrature"]


# --- trilinear -------------------------------------------------------------------------


def _expected_trilinear(grid, box_min, box_max, points):
    """SciPy's order-1 interpolation between cell centres (clamped at the
    border: mode ``nearest``), zero outside the box."""
    grid = np.asarray(grid, np.float64)
    nz, ny, nx = grid.shape
    lo, hi = np.asarray(box_min, float), np.asarray(box_max, float)
    vox = (hi - lo) / np.array([nx, ny, nz])
    g = (points - lo) / vox - 0.5                          # (N, 3) grid coordinates x, y, z
    inside = np.all((points >= lo) & (points <= hi), axis=1)
    coords = [np.clip(g[:, 2], 0, nz - 1), np.clip(g[:, 1], 0, ny - 1), np.clip(g[:, 0], 0, nx - 1)]
    return np.where(inside, ndimage.map_coordinates(grid, coords, order=1, mode="nearest"), 0.0)


def _trilinear_cases(rng):
    """``(name, grid (z, y, x), box_min, box_max, points (N, 3) x y z)``."""
    grid = rng.uniform(0, 2, (5, 6, 7))
    lo, hi = np.array([-1.0, -0.6, -0.25]), np.array([1.0, 0.6, 0.25])   # non-cubic voxels
    nz, ny, nx = grid.shape
    vox = (hi - lo) / np.array([nx, ny, nz])
    k, j, i = (rng.integers(0, n, 40) for n in (nz, ny, nx))
    centres = lo + (np.stack([i, j, k], 1) + 0.5) * vox
    face = rng.uniform(lo, hi, (40, 3))
    face[:, 0] = np.where(rng.random(40) < 0.5, lo[0], hi[0])          # on the x faces
    rim = rng.uniform(lo, hi, (40, 3))
    rim[:, 1] = lo[1] + rng.uniform(0, 0.5, 40) * vox[1]              # between face and centre
    outside = rng.uniform(lo, hi, (40, 3))
    outside[:, 2] = hi[2] + rng.uniform(1e-9, 0.5, 40)
    return [
        ("random points inside", grid, lo, hi, rng.uniform(lo, hi, (400, 3))),
        ("voxel centres (the voxel's own value)", grid, lo, hi, centres),
        ("points on the box's faces", grid, lo, hi, face),
        ("between the border voxels' centres and the face (clamped)", grid, lo, hi, rim),
        ("points just outside the box (zero)", grid, lo, hi, outside),
        ("a volume of one voxel", np.full((1, 1, 1), 3.0), lo, hi, rng.uniform(lo, hi, (20, 3))),
    ]


def _trilinear_hint(grid, lo, hi, points):
    nz, ny, nx = grid.shape
    vox = (hi - lo) / np.array([nx, ny, nz])

    def hint(idx, got, want):
        p = points[idx[0]]
        if want == 0.0 and got != 0.0:
            return "density is zero outside the box"
        if grid.size == 1:
            return None
        if grid.shape[0] != grid.shape[2]:           # the axes swapped: a different grid
            swapped = _expected_trilinear(grid.transpose(2, 1, 0), lo, hi, p[None])[0]
            if matches(got, swapped, 1e-9):
                return "arrays are indexed (z, y, x) while points are (x, y, z)"
        node = _expected_trilinear(grid, lo, hi, np.clip(p + vox / 2, lo, hi)[None])[0]
        if matches(got, node, 1e-9):
            return ("half a voxel off: voxel [k, j, i] is a cell whose centre lies half a "
                    "voxel inside its lower corner")
        i = np.clip(np.floor((p - lo) / vox).astype(int), 0, np.array([nx, ny, nz]) - 1)
        if matches(got, grid[i[2], i[1], i[0]], 1e-9) and not matches(got, want, 1e-9):
            return "values are interpolated between voxel centres, not taken from the nearest"
        g = (p - lo) / vox - 0.5
        if min(g) < 0 or g[0] > nx - 1 or g[1] > ny - 1 or g[2] > nz - 1:
            return ("near the faces, clamp: between a border voxel's centre and the box face "
                    "the value is the border voxel's")
        return None
    return hint


def check_trilinear(trilinear, seed: int = 0) -> Passed:
    """``trilinear(grid, box_min, box_max, points)`` against SciPy.

    Tolerance: seven linear interpolations, two float64 roundings each, on
    the scale of the grid's largest value: ``16 EPS64 max|grid|``.
    """
    rng = np.random.default_rng(seed)
    worst, count = 0.0, 0
    for name, grid, lo, hi, pts in _trilinear_cases(rng):
        inputs_at = (lambda pts: lambda idx: {"point": exact(pts[idx[0]]),
                                              "grid shape (z, y, x)": str(grid.shape),
                                              "box_min": exact(lo), "box_max": exact(hi)})(pts)
        got = call("trilinear", name, trilinear, grid.copy(), tuple(lo), tuple(hi), pts.copy())
        want = _expected_trilinear(grid, lo, hi, pts)
        tol = Tolerance(atol=16 * EPS64 * float(np.abs(grid).max()), why="float64 lerps")
        comp = compare("trilinear", name, "value", got, want, tol, axes=("point",),
                       inputs_at=inputs_at, hint=_trilinear_hint(grid, lo, hi, pts))
        worst, count = max(worst, comp.largest), count + comp.count
    return Passed("trilinear", f"largest error {worst:.2g} against SciPy's map_coordinates over "
                  f"{count} points (centres, faces, rim, outside, one voxel)", worst)


# --- transmittance -------------------------------------------------------------------------


#: name -> (sigma_t(t), optical depth from t0 to t1, closed form)
PROFILES = {
    "constant sigma_t = 3": (lambda t: np.full_like(np.asarray(t, float), 3.0),
                             lambda t0, t1: 3.0 * (t1 - t0)),
    "linear ramp sigma_t = 1 + 4 t": (lambda t: 1.0 + 4.0 * np.asarray(t, float),
                                      lambda t0, t1: (t1 - t0) + 2.0 * (t1 ** 2 - t0 ** 2)),
    "sinusoid sigma_t = 2 + 1.5 sin(5 t)": (
        lambda t: 2.0 + 1.5 * np.sin(5.0 * np.asarray(t, float)),
        lambda t0, t1: 2.0 * (t1 - t0) + 0.3 * (math.cos(5.0 * t0) - math.cos(5.0 * t1))),
}
STEP_COUNTS = (4, 8, 16, 32, 64)


def _transmittance_hint(profile, t0, t1, n, got, want):
    sigma, _ = PROFILES[profile]
    dt = (t1 - t0) / n
    tau_left = float(np.sum(sigma(t0 + np.arange(n) * dt)) * dt)
    tau_mid = float(np.sum(sigma(t0 + (np.arange(n) + 0.5) * dt)) * dt)
    if matches(got, math.exp(-tau_mid / dt), 1e-9):
        return "the step length is missing from the optical depth"
    if matches(got, 1 - tau_mid, 1e-9):
        return "transmittance is not linear in the optical depth (it goes negative for thick media)"
    if matches(got, math.exp(-tau_left), 1e-9) and not matches(got, want, 1e-6):
        return ("sampling each step at its start is first-order accurate; sample the middle "
                "of each step")
    return None


def check_transmittance(transmittance) -> Passed:
    """``transmittance(sigma_t, t0, t1, n_steps)``: constant and linear profiles
    exactly (the midpoint rule integrates them exactly), a thick medium, and a
    sinusoid whose error must fall at order 2 (1.8 to 2.2), or be below 1e-12.

    Tolerance for the exact cases: ``n_steps`` additions and one ``exp`` in
    float64: ``(n_steps + 4) EPS64`` relative.
    """
    worst = 0.0
    for profile, (sigma, tau_of) in PROFILES.items():
        errors = []
        for n in STEP_COUNTS:
            t0, t1 = 0.2, 1.7
            want = math.exp(-tau_of(t0, t1))
            case = f"{profile}, from t = {t0} to {t1}, {n} steps"
            inputs = {"t0": exact(t0), "t1": exact(t1), "n_steps": str(n)}
            got = float(np.asarray(call("transmittance", case, transmittance, sigma, t0, t1, n,
                                        inputs=inputs)))
            errors.append(abs(got - want) / want)
            if not profile.startswith("sinusoid"):
                comp = compare("transmittance", case, "T", np.float64(got), np.float64(want),
                               Tolerance(rtol=(n + 4) * EPS64, why="float64 sums"),
                               inputs_at=lambda idx, inputs=inputs: inputs,
                               hint=lambda idx, g, w, p=profile, n=n: _transmittance_hint(
                                   p, t0, t1, n, g, w))
                worst = max(worst, comp.largest)
        if profile.startswith("sinusoid") and max(errors) > 1e-12:
            order = convergence_order(STEP_COUNTS, errors)
            table = ", ".join(f"{n}: {e:.2e}" for n, e in zip(STEP_COUNTS, errors))
            if not 1.8 <= order <= 2.2:
                raise CheckFailed("transmittance", f"{profile}, 4 to 64 steps",
                                  inputs={"relative errors by steps": table},
                                  detail=f"measured convergence order {order:.2f}, expected 2 "
                                  "(1.8 to 2.2)",
                                  hint=_transmittance_hint(profile, 0.2, 1.7, 64, got, want)
                                  or "sample the middle of each step")
            worst = max(worst, errors[-1])
    thick = call("transmittance", "a thick medium (tau = 60)", transmittance,
                 lambda t: np.full_like(np.asarray(t, float), 40.0), 0.0, 1.5, 16)
    require("transmittance", "a thick medium (tau = 60)",
            0.0 < float(thick) and abs(float(thick) / math.exp(-60.0) - 1) < 32 * EPS64,
            f"T = {exact(float(thick))}, expected {exact(math.exp(-60.0))}",
            hint="a transmittance is a product of per-step transmittances: it stays positive")
    return Passed("transmittance", "exact for constant and linear extinction, order 2 on the "
                  f"sinusoid (error {worst:.2g} at 64 steps), positive at tau = 60", worst)


# --- the slab's closed forms ------------------------------------------------------------------


def slab_by_quadrature(side: str, w, E, p, mu0, mu, tau) -> float:
    """Single scattering of a homogeneous slab by adaptive quadrature over its
    optical depth ``t`` (0 at the lit face): light reaches depth ``t`` with
    ``exp(-t / mu0)``, scatters ``w p E`` per unit optical depth along the eye
    ray (``dt / mu`` of path), and reaches the eye with ``exp(-t / mu)``
    (reflected) or ``exp(-(tau - t) / mu)`` (transmitted)."""
    if side == "reflected":
        f = lambda t: math.exp(-t / mu0) * math.exp(-t / mu)              # noqa: E731
    else:
        f = lambda t: math.exp(-t / mu0) * math.exp(-(tau - t) / mu)      # noqa: E731
    val, _ = integrate.quad(f, 0.0, tau, epsabs=0.0, epsrel=1e-13, limit=200)
    return w * E * p * val / mu


def _slab_cases(rng):
    cases = [("mu = mu0 (the limit)", 0.8, 0.7, 0.1, 0.6, 0.6, 1.0),
             ("mu = mu0, thick", 0.9, 1.0, 0.2, 0.35, 0.35, 8.0),
             ("mu a hair from mu0 (1e-9)", 0.8, 1.0, 0.1, 0.6, 0.6 * (1 + 1e-9), 1.0),
             ("thin slab (tau = 1e-3)", 0.5, 2.0, 0.3, 0.9, 0.4, 1e-3),
             ("thick slab (tau = 30)", 0.95, 1.0, 0.05, 0.5, 0.8, 30.0)]
    for k in range(20):
        cases.append((f"random slab {k}", rng.uniform(0, 1), rng.uniform(0.5, 3), rng.uniform(0.01, 1),
                      rng.uniform(0.1, 1), rng.uniform(0.1, 1), float(10 ** rng.uniform(-2, 1))))
    return cases


def _slab_hint(side, w, E, p, mu0, mu, tau, got):
    if not math.isfinite(got):
        return "at mu = mu0 the formula is 0/0: use its limit there"
    if side == "transmitted" and got < 0:
        return "transmitted light is positive: check the order of the two exponentials"
    if matches(got, slab_by_quadrature(side, w, E, p, mu0, mu, tau) / mu0, 1e-6):
        return "the light's slant enters once: a factor mu0 is missing"
    if matches(got, slab_by_quadrature(side, w, E, 1.0, mu0, mu, tau), 1e-6):
        return "the phase value p is missing"
    return None


def check_slab(slab_reflected, slab_transmitted, seed: int = 0) -> Passed:
    """``slab_reflected`` and ``slab_transmitted(w, E, p, mu0, mu, tau)`` against
    quadrature of the single-scattering integral.

    Tolerance: 1e-10 relative (the quadrature's 1e-13 and the closed form's
    few roundings, amplified where the exponentials nearly cancel), except a
    hair from ``mu = mu0``, where the difference form cancels by
    ``EPS64 / 1e-9``: 1e-6 there.
    """
    rng = np.random.default_rng(seed)
    worst = 0.0
    for side, fn in (("reflected", slab_reflected), ("transmitted", slab_transmitted)):
        for name, w, E, p, mu0, mu, tau in _slab_cases(rng):
            inputs = {"w": exact(w), "E": exact(E), "p": exact(p), "mu0": exact(mu0),
                      "mu": exact(mu), "tau": exact(tau)}
            case = name
            got = float(call(f"slab_{side}", case, fn, w, E, p, mu0, mu, tau, inputs=inputs,
                             hint="at mu = mu0 the formula is 0/0: use its limit there"
                             if mu == mu0 else None))
            want = slab_by_quadrature(side, w, E, p, mu0, mu, tau)
            near = "hair" in name
            tol = Tolerance(rtol=1e-6 if near else 1e-10,
                            why="cancellation a hair from the limit" if near else "quadrature")
            comp = compare(f"slab_{side}", case, "L", np.float64(got), np.float64(want), tol,
                           inputs_at=lambda idx, inputs=inputs: inputs,
                           hint=lambda idx, g, wv, a=(side, w, E, p, mu0, mu, tau): _slab_hint(*a, g))
            worst = max(worst, comp.largest)
    return Passed("slab", f"largest relative error {worst:.2g} against quadrature over 50 slabs "
                  "(the limit mu = mu0 included)", worst)


CHECKS = (
    (check_trilinear, ("trilinear",)),
    (check_transmittance, ("transmittance",)),
    (check_slab, ("slab_reflected", "slab_transmitted")),
)
