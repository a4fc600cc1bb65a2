"""Lesson 5 checker: the shadow volume's light sweep.

Expected values: on instrumented light passes whose attenuation per slice is
known (``f_i``), plane ``k`` of the volume must hold the light reaching it,
``prod_{i < k} f_i``, exactly up to one rounding per factor; inside the
renderer, the reference's ``shadow_volume`` render; on the slab, the closed
form of its reflected single scattering, which ``shadow_volume`` (with the
student's sweep) and ``shadowed`` both approach at first order.
"""
from __future__ import annotations

import numpy as np

from measure.metrics import convergence_order
import cpu_reference.light_buffer as _light_buffer
from volgi.render import render

from .checking import EPS32, CheckFailed, Passed, Tolerance, call, compare, exact, require
from .views import compare_images
from .plumbing import student_stages
from .scenes import lopsided, reflecting_slab

__all__ = ["CHECKS", "check_sweep", "check_render", "check_slab", "sweep_from", "slab_errors",
           "SLICE_COUNTS"]

SLICE_COUNTS = (32, 64, 128, 256)
F32 = np.float32


def _factors(n: int) -> np.ndarray:
    """Distinct per-slice transmittances, so every off-by-one shows."""
    return (0.95 - 0.4 * np.arange(n) / max(n, 1)).astype(F32)


def _probe_sweep(sweep_shadow_volume, n: int, Q: int = 6, C: int = 1):
    f = _factors(n)
    calls = []
    D0 = np.ones((Q, C), F32)

    def light_pass(i, D):
        D = np.asarray(D)
        calls.append((int(i), D.copy()))
        return (D * f[i]).astype(F32)
    out = call("sweep", f"{n} slices", sweep_shadow_volume, n, light_pass, D0.copy(),
               inputs={"n_slices": str(n), "texels": str(Q)})
    return out, calls, f, D0


def check_sweep(sweep_shadow_volume) -> Passed:
    """``sweep_shadow_volume(n_slices, light_pass, light) -> (n, Q, C)`` on
    light passes with known attenuation, for 1, 2, 5 and 16 slices.

    Tolerance: plane ``k`` is a product of ``k`` float32 factors: ``(k + 1) EPS32``.
    """
    worst = 0.0
    for n in (1, 2, 5, 16):
        out, calls, f, D0 = _probe_sweep(sweep_shadow_volume, n)
        case = f"{n} slices, light pass of slice i multiplies by f_i = {exact(f[0])}, ..."
        order = [i for i, _ in calls]
        require("sweep", case, order in (list(range(n)), list(range(n - 1))),
                f"light passes for slices {order}, expected 0 to {n - 1} in order",
                hint="one light pass per slice, in light order")
        for i, D in calls:
            want = np.prod(f[:i].astype(np.float64)) * D0
            if not np.allclose(D, want, rtol=(i + 1) * EPS32, atol=0):
                raise CheckFailed("sweep", case, detail=f"the light pass of slice {i} got the light "
                                  f"after {'no' if np.allclose(D, D0) else 'other'} slices",
                                  hint="each light pass attenuates what the previous one returned")
        vol = np.asarray(out, np.float64)
        require("sweep", case, vol.size == n * D0.size, f"the volume holds {vol.size} values, "
                f"expected {n} planes of {D0.size}",
                hint="one plane per slice: the light reaching it, before its own attenuation")
        vol = vol.reshape(n, *D0.shape)
        want = np.cumprod(np.concatenate([[1.0], f[:-1].astype(np.float64)]))[:, None, None] * D0

        def hint(idx, got, w, f=f):
            k = idx[0]
            if np.isclose(got, np.prod(f[:k + 1].astype(np.float64)), rtol=1e-5):
                return ("plane k holds the light after slice k's own attenuation: store the light "
                        "reaching a plane before its light pass")
            return None
        comp = compare("sweep", case, "volume", vol, want,
                       Tolerance(rtol=(n + 1) * EPS32, why="one float32 rounding per factor"),
                       axes=("plane", "texel", "channel"), hint=hint)
        worst = max(worst, comp.largest)
    return Passed("sweep", f"plane k holds the light reaching it, largest relative error "
                  f"{worst:.2g}, for 1 to 16 slices", worst)


def sweep_from(sweep_shadow_volume):
    """The renderer's ``sweep_light_buffer(B, F, light, scene, n_slots)`` driving
    the student's sweep with the reference's light pass."""
    def sweep_light_buffer(B, F, light, scene, n_slots):
        def light_pass(i, D):
            return _light_buffer.draw_slice_light_view(
                B, F, i, _light_buffer.LightState(D, None), scene).D
        vol = sweep_shadow_volume(n_slots, light_pass, light.D)
        Q, C = light.D.shape
        return B.xp.reshape(B.asarray(np.asarray(vol)), (n_slots * Q, C))
    return sweep_light_buffer


def check_render(sweep_shadow_volume, slices: int = 24) -> Passed:
    """Your sweep in the ``shadow_volume`` renderer (the lopsided scene), against the
    reference's render: the same arithmetic, so ``(slices + 2) EPS32`` of the
    brightest pixel."""
    scene, medium = lopsided("shadow_volume", slices=slices)
    want = render(scene, "shadow_volume", "numpy", medium=medium).image
    with student_stages(sweep_light_buffer=sweep_from(sweep_shadow_volume)):
        got = render(scene, "shadow_volume", "numpy", medium=medium).image
    tol = Tolerance(rtol=(slices + 2) * EPS32, why="float32 roundings over the slices")
    comp = compare_images("render", f"shadow_volume lopsided scene, {slices} slices", got, want,
                          tol, hint=lambda *_: "run the sweep check first")
    return Passed("render", f"your sweep renders the lopsided scene to within {comp.largest:.2g} of the "
                  "reference", comp.largest)


def slab_errors(method: str, sweep_shadow_volume=None, slice_counts=SLICE_COUNTS):
    """Signed relative errors of the reflecting slab rendered by ``method``
    (the student's sweep in ``shadow_volume`` when given)."""
    stages = {} if sweep_shadow_volume is None else {
        "sweep_light_buffer": sweep_from(sweep_shadow_volume)}
    errs = []
    for n in slice_counts:
        scene, medium, expected = reflecting_slab(n, method=method)
        with student_stages(**stages):
            value = float(render(scene, method, "numpy", medium=medium).image.mean())
        errs.append((value - expected) / expected)
    return errs


def check_slab(sweep_shadow_volume) -> Passed:
    """``shadow_volume`` with your sweep and ``shadowed`` on the slab: both within
    3% of the closed form at 256 slices, both first order (0.7 to 1.4)."""
    out = {}
    for method, sweep in (("shadow_volume", sweep_shadow_volume), ("shadowed", None)):
        errs = slab_errors(method, sweep)
        order = convergence_order(SLICE_COUNTS, np.abs(errs))
        table = ", ".join(f"{n}: {e:+.4f}" for n, e in zip(SLICE_COUNTS, errs))
        case = f"{method} on the reflecting slab, 32 to 256 slices"
        inputs = {"relative errors by slice count": table}
        if not (np.all(np.isfinite(errs)) and abs(errs[-1]) < 0.03 and 0.7 < order < 1.4):
            raise CheckFailed("slab", case, inputs=inputs,
                              detail=f"error {errs[-1]:+.4f} at 256 slices (allowed 0.03), order "
                              f"{order:.2f} (allowed 0.7 to 1.4)",
                              hint="check the sweep first: a plane holding the light after its "
                              "own slice darkens the whole image")
        out[method] = (errs[-1], order)
    (e_sv, o_sv), (e_sh, o_sh) = out["shadow_volume"], out["shadowed"]
    return Passed("slab", f"at 256 slices shadow_volume {e_sv:+.4f} (order {o_sv:.2f}), shadowed "
                  f"{e_sh:+.4f} (order {o_sh:.2f}) against the closed form", abs(e_sv))


CHECKS = (
    (check_sweep, ("sweep_shadow_volume",)),
    (check_render, ("sweep_shadow_volume",)),
    (check_slab, ("sweep_shadow_volume",)),
)
