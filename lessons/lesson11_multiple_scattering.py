"""Lesson 11 checker: the diffusion method's source, the sun light scattered
once per unit volume (``docs/ALGORITHM.md`` section 4b).

Expected values: on a homogeneous slab cut into strata along the light, the
closed form ``albedo (exp(-sigma z0) - exp(-sigma z1)) / c`` of the light a
stratum ``[z0, z1]`` scatters, which decays as ``exp(-sigma z)`` (and equals
``albedo sigma exp(-sigma z)`` as the stratum thins); energy: along any row of
strata the scattered light ``sum q c`` is ``albedo (1 - T)`` of the whole row,
the light the beam loses times the albedo, for strata of any thickness;
Monte Carlo: where delta tracking (the path tracer's free-flight sampler,
with a majorant) puts photons' first collisions along such a row, a z-test
per stratum; inside the renderer, the reference's ``diffusion`` render of the lopsided scene.
"""
from __future__ import annotations

import numpy as np

from volgi.render import Renderer

from .checking import CheckFailed, Passed, Tolerance, call, compare, matches
from .plumbing import student_stages
from .scenes import lopsided
from .views import compare_images

__all__ = ["CHECKS", "check_slab", "check_energy", "check_monte_carlo", "check_render",
           "slab_strata", "first_collisions"]

#: float64 rounding of a few exponentials; 1 - exp(-x) loses ~eps/x, x >= 1e-6 here
RTOL = 1e-8


def slab_strata(sigma: float, albedo: float, chord: float, n: int):
    """``n`` strata of chord ``chord`` in a row along the light through a
    homogeneous slab: the inputs ``(sigma_t, albedo, tau_front)``, ``(n, 3)``
    each, and the closed form of each stratum's source."""
    z0 = chord * np.arange(n, dtype=np.float64)
    sig = np.full((n, 3), sigma) * np.array([1.0, 0.5, 2.0])     # chromatic extinction
    alb = np.full((n, 3), albedo) * np.array([1.0, 0.9, 0.8])
    tau = sig * z0[:, None]
    want = alb * (np.exp(-tau) - np.exp(-sig * (z0[:, None] + chord))) / chord
    return sig, alb, tau, want


def _hint(sig, alb, tau, chord):
    def hint(idx, got, want):
        i = idx
        mistakes = {
            "albedo sigma_t T at the stratum's centre is first order: it gains or loses light in "
            "a thick stratum; use the exact (1 - exp(-sigma_t c)) / c":
                alb[i] * sig[i] * np.exp(-tau[i] - 0.5 * sig[i] * chord),
            "albedo sigma_t T_front is the source at the stratum's front face only: average "
            "over the stratum, (1 - exp(-sigma_t c)) / c": alb[i] * sig[i] * np.exp(-tau[i]),
            "the albedo is missing: only the scattered part of the lost light is a source":
                np.exp(-tau[i]) * -np.expm1(-sig[i] * chord) / chord,
            "the source is per unit volume: divide the stratum's scattered light by its chord":
                alb[i] * np.exp(-tau[i]) * -np.expm1(-sig[i] * chord),
            "the light reaching the stratum is exp(-tau_front), the sun's transmittance":
                alb[i] * -np.expm1(-sig[i] * chord) / chord,
        }
        for text, value in mistakes.items():
            if matches(got, value, 1e-6):
                return text
        return None
    return hint


def _run(check, stratum_source, sig, alb, tau, chord, case):
    inputs = {"sigma_t[0]": str(sig[0].tolist()), "albedo[0]": str(alb[0].tolist()),
              "chord": repr(chord)}
    return call(check, case, stratum_source, sig.copy(), alb.copy(), tau.copy(), chord,
                inputs=inputs)


def check_slab(stratum_source) -> Passed:
    """``stratum_source(sigma_t, albedo, tau_front, chord) -> (M, 3)`` on a
    homogeneous slab, strata from ``sigma c = 1e-6`` (clear) to 20 (opaque),
    and a stratum of no medium (source 0)."""
    worst = 0.0
    for sigma, chord in ((1e-6, 1.0), (0.3, 0.25), (2.0, 0.5), (40.0, 0.5)):
        sig, alb, tau, want = slab_strata(sigma, 0.8, chord, 8)
        case = f"slab, sigma_t {sigma:g}, strata of chord {chord:g} along the light"
        got = _run("slab", stratum_source, sig, alb, tau, chord, case)
        comp = compare("slab", case, "source", got, want,
                       Tolerance(rtol=RTOL, atol=1e-300, why="float64 rounding"),
                       axes=("stratum", "channel"), hint=_hint(sig, alb, tau, chord))
        worst = max(worst, comp.largest)
    zero = np.zeros((2, 3))
    got = np.asarray(_run("slab", stratum_source, zero, zero + 0.9, zero, 0.5, "no medium"),
                     np.float64)
    if not (np.all(np.isfinite(got)) and np.all(got == 0)):
        raise CheckFailed("slab", "a stratum with sigma_t = 0", got=str(got[0].tolist()),
                          expected="0 in every channel",
                          hint="no medium scatters nothing: keep sigma_t = 0 finite "
                          "(1 - exp(-0 c)) / c = 0")
    return Passed("slab", f"the source decays as exp(-sigma_t z) on the slab, exact for any "
                  f"stratum thickness, largest relative error {worst:.2g}", worst)


def check_energy(stratum_source) -> Passed:
    """Along a row of strata of varying extinction and one albedo, ``sum q c``
    is ``albedo (1 - T)``: what the beam loses, times the albedo."""
    rng = np.random.default_rng(11)
    worst = 0.0
    for chord, n in ((0.05, 40), (0.5, 12), (3.0, 6)):
        sig = rng.uniform(0.0, 4.0, (n, 3))
        alb = np.full((n, 3), 0.7)
        tau = np.concatenate([np.zeros((1, 3)), np.cumsum(sig * chord, axis=0)[:-1]])
        case = f"{n} strata of chord {chord:g}, sigma_t random in [0, 4]"
        got = np.asarray(_run("energy", stratum_source, sig, alb, tau, chord, case), np.float64)
        if got.shape != sig.shape:
            raise CheckFailed("energy", case, detail=f"source has shape {got.shape}, expected "
                              f"{sig.shape}")
        total = (got * chord).sum(axis=0)
        want = 0.7 * -np.expm1(-(sig * chord).sum(axis=0))
        comp = compare("energy", case, "scattered light of the row", total, want,
                       Tolerance(rtol=RTOL * n, why="float64 rounding over the row"),
                       axes=("channel",),
                       hint=lambda *_: "strata in a row must telescope: each scatters albedo "
                       "(T_front - T_back) of what reaches it")
        worst = max(worst, comp.largest)
    return Passed("energy", f"the source integrates to albedo (1 - T) along rows of 6 to 40 "
                  f"strata, largest relative error {worst:.2g}", worst)


def first_collisions(sigma: np.ndarray, chord: float, photons: int, seed: int = 11):
    """Counts of first collisions per stratum of a row (extinction ``sigma``
    ``(n,)``), by delta tracking against the majorant ``max(sigma)``."""
    rng = np.random.default_rng(seed)
    majorant = float(sigma.max())
    t = np.zeros(photons)
    where = np.full(photons, -1)
    alive = np.ones(photons, bool)
    while alive.any():
        t[alive] -= np.log1p(-rng.random(int(alive.sum()))) / majorant
        k = np.minimum((t / chord).astype(np.int64), sigma.size)
        out = alive & (k >= sigma.size)
        alive &= ~out
        real = alive & (rng.random(photons) * majorant < sigma[np.minimum(k, sigma.size - 1)])
        where[real] = k[real]
        alive &= ~real
    return np.bincount(where[where >= 0], minlength=sigma.size)


def check_monte_carlo(stratum_source, photons: int = 200_000) -> Passed:
    """Your ``q c / albedo`` is the probability that a photon's first collision
    falls in the stratum: against delta tracking's counts, ``|z| < 5`` per stratum."""
    rng = np.random.default_rng(5)
    sigma = rng.uniform(0.2, 3.0, 10)
    chord = 0.3
    sig = np.repeat(sigma[:, None], 3, axis=1)
    alb = np.full_like(sig, 0.6)
    tau = np.concatenate([np.zeros((1, 3)), np.cumsum(sig * chord, axis=0)[:-1]])
    case = f"a row of 10 strata of chord {chord:g}, sigma_t random in [0.2, 3], {photons} photons"
    got = np.asarray(_run("monte_carlo", stratum_source, sig, alb, tau, chord, case), np.float64)
    if got.shape != sig.shape:
        raise CheckFailed("monte_carlo", case, detail=f"source has shape {got.shape}, expected "
                          f"{sig.shape}")
    p = got[:, 0] * chord / 0.6
    counts = first_collisions(sigma, chord, photons)
    with np.errstate(all="ignore"):
        z = (counts - photons * p) / np.sqrt(np.maximum(photons * p * (1 - p), 1.0))
    bad = ~np.isfinite(z) | (np.abs(z) >= 5)
    if bad.any():
        i = int(np.argmax(np.where(np.isfinite(z), np.abs(z), np.inf)))
        raise CheckFailed("monte_carlo", case, output=f"stratum {i}",
                          got=f"{photons * p[i]:.1f} first collisions expected from yours",
                          expected=f"{counts[i]} counted by delta tracking", error=f"z = {z[i]:.1f}",
                          hint="q c / albedo is the chance that the first collision falls in the "
                          "stratum: T_front (1 - exp(-sigma_t c))")
    return Passed("monte_carlo", f"delta tracking's first collisions agree with your source in "
                  f"every stratum, largest |z| {np.abs(z).max():.2f} of 5", float(np.abs(z).max()))


def check_render(stratum_source, n: int = 12) -> Passed:
    """Your source in the ``diffusion`` renderer (the lopsided scene) against the
    reference's render: same arithmetic, then a CG solve to ``1e-6``; allowed
    ``1e-5`` of the brightest pixel."""
    scene, medium = lopsided("diffusion", n=n, pixels=16, slices=16)
    rd = Renderer(scene, "numpy", medium=medium)
    want = rd.render("diffusion").image
    rd.forget_light()           # the solve is kept per light: yours solves anew
    with student_stages(stratum_source=stratum_source):
        got = rd.render("diffusion").image
    comp = compare_images("render", f"diffusion, lopsided scene, {n}^3 grid", got, want,
                          Tolerance(rtol=1e-5, why="the solver's tolerance"),
                          hint=lambda *_: "run the slab and energy checks first")
    return Passed("render", f"your source renders the lopsided scene by diffusion to within "
                  f"{comp.largest:.2g} of the reference", comp.largest)


CHECKS = (
    (check_slab, ("stratum_source",)),
    (check_energy, ("stratum_source",)),
    (check_monte_carlo, ("stratum_source",)),
    (check_render, ("stratum_source",)),
)
