"""The pilots' last level: the few candidates that decide the cost, checked
at full size (issue 29).

A pilot at 16 pixels says little about a denoiser at 48 (the transfer's
sigma for ``pathtrace_oidn`` is 0.39 in log error), so a cheap denoised plan
that would meet the budget is stated at P 0.02-0.75 and a plan 2-60x dearer is
chosen. Successive halving spends more on the candidates near the decision;
here, all the pixels:

1. **Which.** After the pilots, the candidates cheaper than the chosen plan
   (predicted time), at least :data:`P_MIN` likely, cheapest first, unless the
   chosen plan is already within :data:`RATIO` of the cheapest of them; then
   the chosen plan and the next ones at the confidence, while they are under
   :data:`P_SURE`. Nothing when the pilot *was* the full size.
2. **The check truth.** ``pathtrace`` at full size, pooled like the pilot
   truth, until its floor is :data:`TRUTH_FRACTION` of the budget; traced only
   when its predicted time (the pilot truth's rate per sample and pixel) is at
   most :data:`SECONDS` on this device.
3. **Each check** is the candidate's full-size frame, at :data:`SEED` for a
   stochastic plan, the seed the plan then carries (``Estimate.seed``: ``volgi
   render --max-error`` renders it there, so the image delivered is the image
   measured). Its error against the check truth is debiased as a pilot's
   (:func:`volgi.pilot_error.pilot_error`), with no transfer: ``P`` holds the
   measurement's own spread and :data:`MODEL_SD`. Its frame time is measured
   at full size. After each check the candidates are chosen again
   (:func:`next_check`), until none is cheaper than a checked plan that meets
   the budget, :data:`MAX_CHECKS`, or the time limit :data:`SECONDS`.

The path tracer's own plans are not rendered: their noise is the truth's,
scaled (:func:`volgi.pilot_error.transfer_input`).
"""
from __future__ import annotations

import math
import time
from dataclasses import replace

from .pilot_error import is_truth_estimator, pilot_error
from .pilot_transfer import p_meets

#: a candidate this unlikely after its pilot is not checked
P_MIN = 0.02
#: cheaper candidates are checked only where the chosen plan costs over RATIO times one
RATIO = 2.0
#: a chosen plan less likely than this is checked too (and, while it fails, the next)
P_SURE = 0.99
#: the check truth's noise floor, relative to the budget
TRUTH_FRACTION = 1.0
#: the most seconds the check truth and the checks may take, per device
SECONDS = {"cpu": 1.5, "cuda": 0.05}
#: the seed of a checked stochastic plan (that of ``bench.planner_rows``' rows)
SEED = 7919
#: a floor under a check's stated spread in log error (the check truth's variance
#: estimate itself, heavy-tailed paths)
MODEL_SD = 0.03
#: a frame shorter than this is timed again (the first frame at a new size
#: allocates its buffers)
RETIME_S = 0.2
MAX_CHECKS = 8
CHECKED = "checked"


def _skip(e) -> bool:
    return is_truth_estimator(e.plan.method, dict(e.plan.settings))


def candidates(ests: list, confidence: float, max_ms, skip=_skip) -> list:
    """The estimates to check, cheapest first (module docstring, step 1);
    ``skip(e)``: not rendered (the truth's own estimator)."""
    ok = [e for e in ests if e.levels and math.isfinite(e.ms)
          and (max_ms is None or e.ms <= max_ms)]
    sure = sorted((e for e in ok if e.p >= confidence), key=lambda e: e.ms)
    top = sure[0].ms if sure else math.inf
    live = sorted((e for e in ok if e.p >= P_MIN and e.ms < top and not skip(e)),
                  key=lambda e: e.ms)
    if live and sure and sure[0].ms <= RATIO * live[0].ms:
        live = []
    for e in sure:           # the chosen, and the next while they are not sure
        if e.p >= P_SURE or skip(e):
            break
        live.append(e)
    return live[:MAX_CHECKS]


def check_truth_spp(truth, budget: float) -> int:
    """The check truth's samples: the pilot truth's floor scaled to
    ``TRUTH_FRACTION budget`` (a pixel's per-sample variance barely depends on
    the pixel count)."""
    return max(1, math.ceil(truth.spp * (truth.floor / (TRUTH_FRACTION * budget)) ** 2))


def check_level(run, ests: list, truth, pilot: tuple, budget: float, confidence: float,
                max_ms) -> tuple[list, dict]:
    """``(estimates, parts)``: :func:`candidates` checked at full size.
    ``run`` is the planning run (:class:`volgi.pilots._Pilots`: its truths,
    frames, scene and device), ``truth`` the pilot truth at size ``pilot``."""
    parts = {"check_truth": 0.0, "check_frames": 0.0, "checks": 0, "check": ""}
    full = (run.scene.camera.width, run.scene.camera.height)
    todo = candidates(ests, confidence, max_ms) if full != tuple(pilot) else []
    if not todo:
        return ests, parts
    limit = SECONDS.get(str(run.device), SECONDS["cpu"])
    spp = check_truth_spp(truth, budget)
    cost = truth.sample_seconds * spp * (full[0] * full[1]) / (pilot[0] * pilot[1])
    if not (cost <= limit and spp <= run.truths.max_spp):
        parts["check"] = f"not checked: its truth would take {cost:.2f} s at {spp} spp"
        return ests, parts
    t0 = time.perf_counter()
    ref = run.truths.truth(full, TRUTH_FRACTION * budget, first_spp=math.ceil(1.1 * spp))
    parts["check_truth"] = time.perf_counter() - t0
    done = {id(e.plan) for e in ests if e.note.startswith(CHECKED)}    # by an earlier pass
    while parts["checks"] < MAX_CHECKS:
        e = next_check(ests, confidence, max_ms, done)
        if e is None:
            break
        if time.perf_counter() - t0 > limit:
            parts["check"] = "stopped at the time limit"
            break
        t1 = time.perf_counter()
        c = checked(run, e, ref, full, budget)
        parts["check_frames"] += time.perf_counter() - t1
        parts["checks"] += 1
        done.add(id(e.plan))
        ests = [c if x is e else x for x in ests]
    return ests, parts


def next_check(ests: list, confidence: float, max_ms, done: set):
    """The next of :func:`candidates` not yet checked (``done``: their plans'
    ids) and cheaper than every checked plan that meets the budget: a check
    measures the full-size frame time, which the pilots' scaled times
    under-predict, so a plan dearer than a checked one may still be cheaper."""
    best = min((e.ms for e in ests if id(e.plan) in done and e.p >= confidence
                and (max_ms is None or e.ms <= max_ms)), default=math.inf)
    return next((e for e in candidates(ests, confidence, max_ms)
                 if id(e.plan) not in done and e.ms < best), None)


def checked(run, e, ref, full: tuple, budget: float):
    """One estimate checked at full size against the check truth ``ref``."""
    stochastic = "spp" in dict(e.plan.settings)
    seed = SEED if stochastic else None
    img, sec = run.frame(e.plan, full, count=False, seed=seed)
    if sec < RETIME_S:
        sec = min(sec, run.frame(e.plan, full, count=False, seed=seed)[1])
    measured, e_hat, sd_log = pilot_error(ref, img)
    mu, s = math.log(e_hat), math.hypot(sd_log, MODEL_SD)
    z = 1.2816
    return replace(e, side=full, measured=measured, pilot_error=e_hat, error=e_hat,
                   error_lo=math.exp(mu - z * s), error_hi=math.exp(mu + z * s),
                   p=p_meets(mu, s, budget), pilot_ms=1e3 * sec,
                   ms=e.light_ms + 1e3 * sec, levels=e.levels + 1, seed=seed,
                   note=f"{CHECKED} at {full[0]}x{full[1]} against pathtrace at {ref.spp} spp")
