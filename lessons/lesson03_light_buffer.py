"""Lesson 3: the light buffer and its first-order bias.

Motivation. The light buffer holds, per texel of a plane perpendicular to the
light, how much of the light's irradiance has reached the current slice (in
units of ``E``; it starts at 1). After the eye pass has read it for slice
``i``, the light pass attenuates it by that slice's opacity:
``D_{i+1} = D_i (1 - alpha_i)`` with lesson 1's ``alpha_i = -expm1(-sigma_t ds)``
(``docs/ALGORITHM.md`` sections 3 and 4). Because the eye pass of slice ``i``
comes first, a sample on slice ``i`` is lit by slices ``< i`` only: it misses
its own slice's attenuation (about half a slice, ``sigma_t ds / 2``, on
average). So sliced single scattering is biased by ``O(ds)``: doubling the
slice count halves the error -- it converges with order 1. A homogeneous slab,
whose single scattering has a closed form (section 6), measures the order.

Reference. ``cpu_reference/light_buffer.py: draw_slice_light_view_direct``
(called by the light pass, ``draw_slice_light_view``, in the same file); the slab's
reflected single scattering ``L = w E p mu0 / (mu0 + mu) (1 - exp(-tau (1/mu0 +
1/mu)))`` is section 6's closed form.

Exercise. Write ``attenuate(D, alpha)``: the direct light after a slice of
opacity ``alpha`` (NumPy arrays of the same shape, float32), then run
``check_attenuate`` and ``check_convergence`` on it. ``check_convergence``
renders the slab with the real ``shadowed`` renderer, your ``attenuate`` in
place of the reference's, and returns the measured order and errors.

Check. Random buffers and the extremes (``alpha = 0``: nothing removed,
``alpha = 1``: all removed, ``D = 0``, ``alpha = 1e-9``) must give the
reference's answer, stay in ``[0, D]`` and keep float32. On the slab, the
relative error must fall with the slice count at an order of about 1 (0.7 to
1.4), the rendered value must lie above the closed form (the bias is missing
light attenuation), and the error must be under 3% at 256 slices. (Mistaking
the opacity for an optical depth, ``D exp(-alpha)``, still converges -- it agrees
with ``D (1 - alpha)`` to first order in ``ds`` -- but with a larger error; the
first check names it.)
"""
from __future__ import annotations

from unittest import mock

import numpy as np

import cpu_reference.light_buffer as _light_buffer
from bench.metrics import convergence_order  # the one fit of the order (lessons and bench)
from cpu_reference.light_buffer import draw_slice_light_view_direct as reference_attenuate
from cpu_reference.phase import phase_eval
from volgi import closed_forms
from volgi.render import render
from volgi.scene import PhaseSpec

SLICE_COUNTS = (32, 64, 128, 256)


def check_attenuate(student_attenuate, seed: int = 0) -> None:
    """Compare ``student_attenuate(D, alpha)`` with the reference on random and extreme texels."""
    rng = np.random.default_rng(seed)
    cases = [
        ("random", rng.uniform(0, 1, 256), rng.uniform(0, 1, 256)),
        ("thin slices (alpha = 1e-9)", rng.uniform(0.5, 1, 16), np.full(16, 1e-9)),
        ("empty slice (alpha = 0)", rng.uniform(0, 1, 16), np.zeros(16)),
        ("opaque slice (alpha = 1)", rng.uniform(0, 1, 16), np.ones(16)),
        ("no light left (D = 0)", np.zeros(16), rng.uniform(0, 1, 16)),
        ("tiny light (D = 1e-30)", np.full(16, 1e-30), rng.uniform(0, 1, 16)),
    ]
    for name, D, alpha in cases:
        D, alpha = D.astype(np.float32), alpha.astype(np.float32)
        got = np.asarray(student_attenuate(D.copy(), alpha.copy()))
        want = reference_attenuate(D, alpha)
        where = f"attenuate: {name}"
        assert got.shape == want.shape, f"{where}: shape {got.shape}, expected {want.shape}"
        assert got.dtype == np.float32, f"{where}: dtype {got.dtype}, expected float32"
        assert np.all(np.isfinite(got)), f"{where}: non-finite values"
        assert np.all((got >= 0) & (got <= D)), (f"{where}: light outside [0, D] "
                                                 "(a slice can only remove light)")
        bad = ~np.isclose(got, want, rtol=1e-6, atol=0)
        if bad.any():
            k = int(np.argmax(bad))
            raise AssertionError(f"{where}: D={D[k]:.9g}, alpha={alpha[k]:.9g}: got {got[k]:.9g}, "
                                 f"expected D (1 - alpha) = {want[k]:.9g}")


def slab_scene(n_slices: int, tau: float = 1.0, albedo: float = 0.8, g: float = 0.5,
               theta0_deg: float = 30.0, theta_deg: float = 20.0):
    """A homogeneous slab (4 x 0.25 x 4, optical thickness ``tau`` along y) lit
    from above at ``theta0`` from the normal, seen from above at ``theta`` by a
    16 x 16 orthographic camera. Returns ``(scene, medium, expected)``:
    ``expected`` is the closed-form reflected single scattering."""
    scene, medium, mu0, mu, cos_theta = closed_forms.slab_scene(
        tau, 0.25, 4.0, theta0_deg, theta_deg, albedo, slices=n_slices, light_buffer=64,
        pixels=16, method="shadowed", phase=PhaseSpec("hg", g=g))
    p = float(phase_eval(scene.medium.phase, np.array([cos_theta]))[0])
    expected = closed_forms.slab_reflected(albedo, 1.0, p, mu0, mu, tau)
    return scene, medium, expected


def slab_errors(attenuate, slice_counts=SLICE_COUNTS):
    """Signed relative errors ``(rendered - expected) / expected`` of the slab
    rendered by ``shadowed`` with ``attenuate`` as the light pass's attenuation."""
    errs = []
    with mock.patch.object(_light_buffer, "draw_slice_light_view_direct", attenuate):
        for n in slice_counts:
            scene, medium, expected = slab_scene(n)
            value = float(render(scene, "shadowed", "numpy", medium=medium).image.mean())
            errs.append((value - expected) / expected)
    return errs


def check_convergence(student_attenuate) -> tuple[float, list[float]]:
    """Render the slab with ``student_attenuate``; return ``(order, relative errors)``."""
    errs = slab_errors(student_attenuate)
    table = ", ".join(f"{n}: {e:+.4f}" for n, e in zip(SLICE_COUNTS, errs))
    assert all(np.isfinite(errs)), f"convergence: non-finite errors ({table})"
    assert all(e > 0 for e in errs), (
        f"convergence: rendered below the closed form ({table}); the light reaching "
        "slice i should miss only slice i's own attenuation, so the bias is positive")
    order = convergence_order(SLICE_COUNTS, errs)
    assert abs(errs[-1]) < 0.03, f"convergence: error {errs[-1]:+.4f} at 256 slices ({table})"
    assert 0.7 < order < 1.4, f"convergence: order {order:.2f}, expected about 1 ({table})"
    return order, errs
