"""Lesson 1: opacity and compositing.

Motivation. A slice of thickness ``ds`` through extinction ``sigma_t`` lets
``exp(-sigma_t ds)`` of the light through; its opacity is
``alpha = 1 - exp(-sigma_t ds)``. Written that way it cancels to 0 for thin
slices in float32, so the reference writes ``-expm1(-tau)``
(``cpu_reference/transfer.py: opacity``). Slices are then stacked front to
back with the *under* operator (``cpu_reference/compositing.py``):
``C += T c`` and ``T *= 1 - alpha``, with premultiplied colour ``c = alpha s``.

Exercise. Write ``composite_under(C, T, c, alpha) -> (C, T)`` and
``opacity(sigma_t, ds)`` for NumPy arrays, then run ``check_opacity`` and
``check_composite_under`` on them.

Check. Random slices must give the reference's answer, and the extremes
(``sigma_t = 0``, ``sigma_t = 1e30``, ``tau = 1e-9``) must stay finite and exact.
"""
from __future__ import annotations

import numpy as np

from cpu_reference.compositing import composite_under as reference_composite_under
from cpu_reference.transfer import opacity as reference_opacity


def check_opacity(student_opacity, seed: int = 0) -> None:
    """Compare ``student_opacity(sigma_t, ds)`` with the reference."""
    rng = np.random.default_rng(seed)
    sigma = np.concatenate([rng.uniform(0, 50, 100), [0.0, 1e30, 1e-7]]).astype(np.float32)
    ds = np.float32(0.01)
    got = np.asarray(student_opacity(sigma, ds))
    want = reference_opacity(sigma, ds)
    assert np.all(np.isfinite(got)), "opacity: non-finite values (try sigma_t = 1e30)"
    bad = ~np.isclose(got, want, rtol=1e-5, atol=0)
    assert not bad.any(), (f"opacity: sigma_t={sigma[bad][0]:g}, ds={ds}: got {got[bad][0]:.9g}, "
                           f"expected {want[bad][0]:.9g} (thin slices need expm1)")


def check_composite_under(student_under, seed: int = 0) -> None:
    """Composite 50 random slices with ``student_under`` and the reference."""
    rng = np.random.default_rng(seed)
    C_s = C_r = np.zeros((16, 3), np.float32)
    T_s = T_r = np.ones((16, 1), np.float32)
    for i in range(50):
        alpha = rng.uniform(0, 0.3, (16, 1)).astype(np.float32)
        c = (alpha * rng.uniform(0, 1, (16, 3))).astype(np.float32)
        C_s, T_s = student_under(C_s, T_s, c, alpha)
        C_r, T_r = reference_composite_under(C_r, T_r, c, alpha)
        if not (np.allclose(C_s, C_r, rtol=1e-5) and np.allclose(T_s, T_r, rtol=1e-5)):
            raise AssertionError(f"composite_under: differs from the reference after slice {i}")
