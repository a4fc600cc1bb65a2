"""Lesson 2: the half vector and the compositing order.

Motivation. Half-angle slicing renders the eye image and the light buffer in
one sweep of slices, so each slice must be usable from both the eye and the
light. The slices are perpendicular to a *half vector* ``h`` halfway between
the view direction ``d_v`` and the light's direction of travel ``w_l``; then
the eye ray and the light ray cross every slice at the same angle, and one
path length ``ds = dh / |dot(h, d_v)|`` serves both. The light must meet the
slices first to last (``dot(h, w_l) > 0``), which decides the eye's order:
when the light is behind the viewer (``dot(d_v, w_l) >= 0``) ``h =
normalize(d_v + w_l)`` and the eye composites front to back with lesson 1's
*under* operator; when the light faces the viewer ``h = normalize(w_l - d_v)``
(the inverted view) and the eye composites back to front with *over*
(``docs/ALGORITHM.md`` section 3).

Reference. ``cpu_reference/geometry.py: calc_vectors`` returns a
``SliceVectors`` with ``h``, ``front_to_back`` and the two cosines.

Exercise. Write ``calc_vectors(d_v, w_l) -> (h, front_to_back)`` for two 3-vectors
``(x, y, z)`` that need not be unit length, then run ``check_calc_vectors`` on it.

Check. Random directions and the extremes (light parallel to the view,
antiparallel, at exactly 90 degrees, and a hair either side of 90 degrees) must
give a finite unit ``h`` with ``dot(h, w_l) > 0``, the same crossing angle for
eye and light (``|dot(h, d_v)| = dot(h, w_l)``), and the reference's ``h`` and
order flag (at exactly 90 degrees the convention is front to back).
"""
from __future__ import annotations

import numpy as np

from cpu_reference.geometry import calc_vectors as reference_calc_vectors


def _unit(v):
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v)


def _cases(seed: int):
    """``(name, d_v, w_l)``: named extremes first, then random pairs of random lengths."""
    x, y, z = np.eye(3)
    cases = [
        ("light parallel to the view (d_v = w_l)", -z, -z),
        ("light antiparallel to the view (d_v = -w_l, light faces the viewer)", -z, z),
        ("light at 90 degrees to the view", -z, x),
        ("light just behind 90 degrees (dot = +1e-6)", -z, _unit(x - 1e-6 * z)),
        ("light just past 90 degrees (dot = -1e-6)", -z, _unit(x + 1e-6 * z)),
        ("nearly antiparallel (1e-7 rad apart)", x, _unit(-x + 1e-7 * y)),
        ("unnormalised inputs, light facing the viewer", 5.0 * y, 0.2 * _unit([0.1, -1, 0.2])),
    ]
    rng = np.random.default_rng(seed)
    for k in range(200):
        d_v, w_l = rng.normal(size=3), rng.normal(size=3)
        d_v *= rng.uniform(0.1, 10.0)
        w_l *= rng.uniform(0.1, 10.0)
        cases.append((f"random pair {k} (dot = {np.dot(_unit(d_v), _unit(w_l)):+.3f})", d_v, w_l))
    return cases


def _unpack(result):
    """Accept ``(h, front_to_back)`` or the reference's ``SliceVectors``."""
    if hasattr(result, "h") and hasattr(result, "front_to_back"):
        return result.h, result.front_to_back
    h, front = result
    return h, front


def check_calc_vectors(student_calc_vectors, seed: int = 0, atol: float = 1e-6) -> None:
    """Compare ``student_calc_vectors(d_v, w_l) -> (h, front_to_back)`` with the reference."""
    for name, d_v, w_l in _cases(seed):
        h, front = _unpack(student_calc_vectors(d_v.copy(), w_l.copy()))
        h = np.asarray(h, np.float64).reshape(-1)
        ref = reference_calc_vectors(d_v, w_l)
        where = f"calc_vectors: {name}, d_v={np.round(d_v, 4)}, w_l={np.round(w_l, 4)}"
        assert h.shape == (3,), f"{where}: h has shape {h.shape}, expected (3,)"
        assert np.all(np.isfinite(h)), (f"{where}: h = {h} is not finite (normalize(d_v + w_l) "
                                        "is 0/0 when the light faces the viewer)")
        assert abs(np.linalg.norm(h) - 1.0) < atol, f"{where}: |h| = {np.linalg.norm(h):.9g}, not 1"
        dv, wl = _unit(d_v), _unit(w_l)
        assert float(h @ wl) > 0.0, (f"{where}: dot(h, w_l) = {h @ wl:.6g} <= 0, the light "
                                     "would meet the slices last to first")
        assert abs(abs(h @ dv) - h @ wl) < atol, (
            f"{where}: eye and light cross the slices at different angles "
            f"(|h.d_v| = {abs(h @ dv):.9g}, h.w_l = {h @ wl:.9g})")
        assert bool(front) == ref.front_to_back, (
            f"{where}: front_to_back = {bool(front)}, expected {ref.front_to_back} "
            "(front to back exactly when dot(d_v, w_l) >= 0)")
        assert np.allclose(h, ref.h, rtol=0, atol=atol), (
            f"{where}: h = {np.round(h, 6)}, expected {np.round(ref.h, 6)} "
            + ("(normalize(d_v + w_l))" if ref.front_to_back
               else "(the light faces the viewer: h = normalize(w_l - d_v))"))
