"""Lesson 4: the Henyey-Greenstein phase function and its stable form.

Motivation. A phase function ``p(mu)`` says how scattered light is spread over
directions, as a function of ``mu = cos_theta = dot(w_l, -d_v)``; here it is
normalised to integrate to 1 over the sphere (``2 pi int p dmu = 1``, unit
1/sr). Henyey-Greenstein has one parameter, its mean cosine ``g``
(``g > 0`` forward, ``g < 0`` backward, ``g = 0`` isotropic ``1 / (4 pi)``):
``p = (1 - g^2) / (4 pi d^(3/2))`` with ``d = 1 + g^2 - 2 g mu``. Clouds have
``g`` near 0.9 and strongly forward-peaked media go towards 1, and there the
naive ``d`` cancels: at ``g = 0.9999``, ``mu = 1`` in float32 ``1 + g^2`` and
``2 g mu`` round to the same number, ``d`` becomes 0 (or a rounding error) and
``p`` inf (or garbage), although the exact value is ``(1 + g) / (4 pi (1 -
g)^2)``, about 1.6e7. Rewrite ``d = (1 - g)^2 + 2 g (1 - mu)``: for ``g >= 0``
both terms are non-negative, so nothing cancels (for ``g < 0`` use the mirror
form ``(1 + g)^2 - 2 g (1 + mu)``), and write ``1 - g^2 = (1 - g)(1 + g)``
(``docs/ALGORITHM.md`` section 5). GPU backends have no float64 to fall back on.

Reference. ``cpu_reference/phase.py: hg_eval`` (and ``hg_denominator``).

Exercise. Write ``hg(mu, g)`` for a NumPy array ``mu`` in [-1, 1] (float32 or
float64; return the same dtype) and a Python float ``g`` in (-1, 1), then run
``check_hg`` on it.

Check. Random ``mu`` and ``g`` must give the reference's values in float64;
the integral over the sphere must be 1 and the mean cosine ``g`` (quadrature on
a grid that resolves the peaks); the extremes ``g = +-0.9999`` at ``mu = +-1``
(and next to the peak) and ``g = 0`` must be finite and correct to 1e-3 in
float32; and random ``mu`` and ``g`` must match the reference in float32 too.
"""
from __future__ import annotations

import math

import numpy as np

from cpu_reference.phase import hg_eval as reference_hg

#: g at which the naive float32 denominator cancels.
G_EXTREME = 0.9999


def _quadrature_grid(n: int = 4000) -> np.ndarray:
    """Float64 ``mu`` in [-1, 1], geometrically refined towards both ends, where
    the peaks of ``|g| -> 1`` lie (spacing 1e-12 at the ends)."""
    s = np.geomspace(1e-12, 1.0, n)
    return np.unique(np.concatenate([[-1.0, 1.0], -1.0 + s, 1.0 - s]))


def _sphere_integral(mu: np.ndarray, f: np.ndarray) -> float:
    """``2 pi int f dmu`` by the trapezoidal rule."""
    return float(2.0 * math.pi * np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(mu)))


def _exact(mu: float, g: float) -> float:
    """HG in float64 from the stable form (the checker's ground truth at the extremes)."""
    return float(reference_hg(np.array([mu], np.float64), g)[0])


def _check_random(student_hg, rng, dtype, rtol) -> None:
    """Random ``g`` (and 0) and random ``mu`` (and -1, 0, 1) against the reference."""
    for g in [0.0, *rng.uniform(-0.95, 0.95, 12)]:
        g = float(g)
        mu = np.concatenate([rng.uniform(-1, 1, 64), [-1.0, 0.0, 1.0]]).astype(dtype)
        got = np.asarray(student_hg(mu.copy(), g))
        want = reference_hg(mu, g)
        where = f"hg: g={g:.4f}, {np.dtype(dtype).name}"
        assert got.shape == mu.shape, f"{where}: shape {got.shape}, expected {mu.shape}"
        assert got.dtype == dtype, f"{where}: returned {got.dtype}, expected {np.dtype(dtype).name}"
        assert np.all(np.isfinite(got)), f"{where}: non-finite values"
        bad = ~np.isclose(got, want, rtol=rtol, atol=0)
        if bad.any():
            k = int(np.argmax(bad))
            if np.isclose(got[k], 4 * np.pi * want[k]):
                hint = " (forgot the 1/(4 pi)?)"
            elif dtype == np.float32 and abs(g * mu[k]) > 0.5:
                hint = " (float32 cancellation in 1 + g^2 - 2 g mu?)"
            else:
                hint = ""
            raise AssertionError(f"{where}, mu={mu[k]:.7g}: got {got[k]:.9g}, expected "
                                 f"{want[k]:.9g}{hint}")


def check_hg(student_hg, seed: int = 0) -> None:
    """Compare ``student_hg(mu, g)`` with the reference; check normalisation,
    mean cosine and the float32 extremes."""
    rng = np.random.default_rng(seed)
    # 1. Random mu and g in float64.
    _check_random(student_hg, rng, np.float64, 1e-9)
    # 2. Normalisation and mean cosine by quadrature (float64).
    mu = _quadrature_grid()
    for g in (0.0, 0.3, -0.5, 0.9, -0.9, 0.99):
        p = np.asarray(student_hg(mu.copy(), g), np.float64)
        total = _sphere_integral(mu, p)
        assert abs(total - 1.0) < 1e-4, (f"hg: g={g}: integral over the sphere {total:.6g}, "
                                         "expected 1 (normalised to 1/sr, not 4 pi)")
        mean = _sphere_integral(mu, mu * p)
        assert abs(mean - g) < 1e-4, (f"hg: g={g}: mean cosine {mean:.6g}, expected g "
                                      "(is mu = dot(w_l, -d_v), g > 0 forward?)")
    # 3. Extremes in float32: the peak and the far side of |g| -> 1, and g = 0.
    extremes = [(1.0, G_EXTREME, "forward peak"), (-1.0, G_EXTREME, "backward tail"),
                (-1.0, -G_EXTREME, "backward peak (g < 0)"),
                (1.0, -G_EXTREME, "forward tail (g < 0)"),
                (0.9999, G_EXTREME, "next to the forward peak"), (0.5, 0.0, "isotropic")]
    for mu0, g, name in extremes:
        got = np.asarray(student_hg(np.array([mu0], np.float32), g))
        want = _exact(float(np.float32(mu0)), g)
        where = f"hg: {name}, g={g}, mu={mu0} in float32"
        assert got.dtype == np.float32, f"{where}: returned {got.dtype}, expected float32"
        val = float(got.reshape(-1)[0])
        assert math.isfinite(val), (f"{where}: got {val} (the naive 1 + g^2 - 2 g mu cancels; "
                                    "use (1 - g)^2 + 2 g (1 - mu), and (1 + g)^2 - 2 g (1 + mu) "
                                    "for g < 0)")
        assert abs(val - want) <= 1e-3 * want, (
            f"{where}: got {val:.7g}, expected {want:.7g} (cancellation in d = 1 + g^2 - 2 g mu? "
            "use (1 - g)^2 + 2 g (1 - mu), and its mirror for g < 0)")
    # 4. Random mu and g in float32.
    _check_random(student_hg, rng, np.float32, 2e-5)
