"""Pilots: the error-budget planner measures before it promises (issue 29).

Statistics of the medium cannot tell where a per-ray model or P1 diffusion
fails; a render can. :func:`plan_with_pilots` renders the candidate plans at a
reduced size against a path-traced *pilot truth* of the same size and states
for each plan ``P(error <= budget)`` at full size:

1. **Prior.** The log-linear model of :mod:`volgi.error_budget` orders the
   plans and prunes the hopeless ones (its lower bound, predicted log error
   minus :data:`PRUNE_Z` sigma, above the budget).
2. **Pilot truth.** ``pathtrace`` at the pilot size, traced in chunks at seeds
   of their own until its noise floor (relative L2 of its standard error) is
   :data:`TRUTH_FRACTION` of the budget, at most ``TRUTH_MAX_SPP`` samples
   (:class:`volgi.pilot_truth.TruthPool`, on the CPU's cores), while a thread
   beside it renders each candidate method's first, untimed frame
   (:meth:`_Pilots.start_warm`).
3. **Levels** (successive halving, as Hyperband spends its budget on
   configurations, where :data:`PILOT_SIDES` names more than one): every
   candidate at the first size of :func:`level_sides`, then the cheapest
   :data:`ETA`-th of those still likely to meet the budget (and the closest)
   at the next. One level is the default: a slicer's pilot costs nearly the
   same at 16 and 32 pixels (its light pass does not shrink with the camera). A pilot is a frame of the scene's
   :class:`volgi.render.Renderer` with a smaller camera. Within a level the
   candidates go cheapest first, and one predicted to cost over :data:`BOUND`
   times a plan that already meets the budget is not rendered (branch and
   bound: the answer is the cheapest plan that meets it).
4. **Measured error, debiased.** ``D = sum (x - r)^2`` against the truth ``r``
   of standard error ``s`` holds the truth's noise ``S = sum s^2``:
   ``e^2 = (D - S) / (sum r^2 - S)`` with variance
   ``(4 sum ((x - r)^2 - s^2)+ s^2 + 2 sum s^4 + (FLOOR_REL_SD S)^2) / T^2``
   (:func:`pilot_error`).
5. **Transfer** to full size per method (:mod:`volgi.pilot_transfer`) and
   ``P = Phi((log budget - mu) / s)``.
6. **Time from measurement.** The pilot's own frame time, scaled to the full
   size by the time model's work counts (:func:`volgi.error_budget.time_columns`),
   plus, for the methods that keep light state (``diffusion``'s CG solve,
   ``photon_grid``'s photon pass), the light's own time, measured as the first
   frame of a fresh light minus a repeat frame: it does not grow with pixels.
7. **The check** (:mod:`volgi.pilot_check`): the few plans that decide the
   cost (cheaper candidates that may still meet the budget, an unsure choice)
   are rendered at full size against a full-size truth (:func:`_check`).

The chosen plan is the cheapest whose ``P >= confidence`` (and, with
``max_ms``, whose predicted time fits). Plans are cached on the medium by
light, view class (:func:`view_class`), size and budget, so an orbit or the
explorer plans once per class.
"""
from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field, replace
from typing import Callable, Optional

import numpy as np

from .error_budget import Prediction, load_model, plans as all_plans, predict_plan, time_columns
from .errors import MethodError
from .pilot import planning_stats
from .pilot_transfer import load_transfer, p_meets
from .pilot_check import check_level
from .pilot_error import FLOOR_REL_SD, is_truth_estimator, pilot_error, transfer_input  # noqa: F401
from .pilot_truth import TRUTH_MAX_SPP, Truth, TruthPool
from .pilot_warm import warm_light_state
from .registry import BACKENDS, METHODS
from .render import resident_renderer
from .scene import Scene

#: longest image side of each pilot level (capped at the full size) ...
PILOT_SIDES = (16,)
#: ... raised where the last level would be more than MAX_RATIO times smaller than
#: the full image (the transfer is validated up to 8: blobs of 64 from 8 and 16)
MAX_RATIO = 8
#: the share of a level's candidates the next level renders (at least MIN_KEEP)
ETA = 3
MIN_KEEP = 4
#: a candidate below this probability at a level is not rendered again
P_KEEP = 0.02
#: the prior prunes a plan whose lower bound (log error - PRUNE_Z sigma) is over the budget
PRUNE_Z = 2.0
#: a level pilots its candidates cheapest first (by the prior's time, scaled by the
#: measured-over-prior ratio so far) and skips those over BOUND times the cheapest
#: plan that already meets the budget: they cannot be chosen
BOUND = 2.0
SKIPPED = "not piloted"
#: the pilot truth's noise floor target, relative to the budget. A half, not a
#: third: 2.25x fewer samples, with the held-out budgets met, the cost ratio
#: and the stated probability's reliability as they were (2026-12-25, README)
TRUTH_FRACTION = 1.0 / 2.0
#: the candidates' seed (not the truth's, so their noise is independent)
PILOT_SEED = 7919
CONFIDENCE = 0.9
#: bins of the angle between the view and the light for the plan cache
VIEW_CLASS_DEGREES = 30.0

_WARM: set = set()


def level_sides(scene: Scene) -> list[int]:
    """The pilot sides of the successive-halving levels: :data:`PILOT_SIDES`,
    each at least ``full / (MAX_RATIO 2^(levels left))``, so that the last
    level is at most :data:`MAX_RATIO` times smaller than the full image."""
    full, n = max(scene.camera.width, scene.camera.height), len(PILOT_SIDES)
    return [max(s, math.ceil(full / (MAX_RATIO * 2 ** (n - 1 - i))))
            for i, s in enumerate(PILOT_SIDES)]


def pilot_size(scene: Scene, side: int) -> tuple[int, int]:
    """The camera of a pilot level: longest side ``side``, the aspect kept,
    never above the full size."""
    w, h = scene.camera.width, scene.camera.height
    k = min(1.0, side / max(w, h))
    return max(1, round(w * k)), max(1, round(h * k))


@dataclass
class Estimate:
    """One plan: its prior, its deepest pilot and what they say at full size."""

    plan: object                    # volgi.error_budget.Plan
    prior: Prediction
    side: tuple = (0, 0)            # the deepest pilot's size ((0, 0): pruned by the prior)
    measured: float = math.nan      # raw relative L2 of the pilot frame against its truth
    pilot_error: float = math.nan   # against the noise-free truth (estimated)
    error: float = math.nan         # predicted full-size error (median)
    error_lo: float = math.nan      # central 80%
    error_hi: float = math.nan
    p: float = 0.0                  # P(full-size error <= budget)
    ms: float = math.nan            # predicted full-size frame time (a new light)
    pilot_ms: float = math.nan      # the pilot frame's measured time
    light_ms: float = 0.0           # the light's own time (light-state methods)
    levels: int = 0
    meets: bool = False
    note: str = ""
    rendered: tuple = ()            # the settings the pilot rendered (() when not rendered)
    seed: Optional[int] = None      # the seed of a checked stochastic plan (render it there)


@dataclass
class PilotPlan:
    """The planner's answer: every estimate ranked (those meeting the budget at
    the confidence cheapest first, then the rest by probability), the chosen
    one (None when none meets), and what the planning cost."""

    budget: float
    confidence: float
    estimates: list
    chosen: Optional[Estimate]
    truth_floor: float
    truth_spp: int
    truth_size: tuple
    seconds: float
    pilots: int
    cached: bool = False
    impossible: bool = False
    message: str = ""
    levels: list = field(default_factory=list)
    truths: dict = field(default_factory=dict)    # pilot (or check) size -> Truth
    parts: dict = field(default_factory=dict)     # seconds: stats, truth, pilot frames, warm wait
    warmed: int = 0      # methods whose first frame rendered beside the truth (untimed)


def view_class(scene: Scene) -> tuple:
    """The plan cache's view class: the view-light angle in bins of
    :data:`VIEW_CLASS_DEGREES`, and the image size."""
    cam = scene.camera
    v = np.asarray(cam.target, float) - np.asarray(cam.position, float)
    w = np.asarray(scene.light.direction, float)
    c = float(np.clip(v @ w / (np.linalg.norm(v) * np.linalg.norm(w) + 1e-300), -1.0, 1.0))
    return (int(math.degrees(math.acos(c)) // VIEW_CLASS_DEGREES), cam.width, cam.height)


def _cache_key(scene, backend, budget, confidence, max_ms, methods, check) -> tuple:
    r = scene.render
    settings = tuple(sorted((k, v) for k, v in vars(r).items()
                            if k not in ("method", "slices", "spp", "seed")))
    return (backend, repr(scene.light), repr(scene.medium.phase), view_class(scene), settings,
            float(budget), float(confidence), max_ms, methods, check)


def _work(model, stats, plan, size, scene, device) -> Optional[float]:
    tc = model.time.get((device, plan.backend, plan.method))
    if tc is None:
        return None
    return float(tc @ time_columns(stats, plan.method, plan.settings, size[0], size[1],
                                   scene.render.light_buffer, scene.render.taps))


class _Pilots:
    """One planning run's state: the renderer, the truths, the light times."""

    def __init__(self, scene, medium, backend, model, transfer, stats, log):
        self.scene, self.backend, self.model, self.transfer = scene, backend, model, transfer
        self.medium = medium
        self.stats, self.log = stats, log
        self.rd = resident_renderer(scene, medium, backend)
        self.truths = TruthPool(self.rd, scene)
        self.device = BACKENDS[backend].device
        self.light_s = medium.__dict__.setdefault("_volgi_light_seconds", {})
        self.frames, self.frame_s = 0, 0.0
        self.warmer, self.warmed, self.warm_wait = None, 0, 0.0
        self.stop_warm = threading.Event()

    def frame(self, plan, size, count: bool = True, seed: Optional[int] = None
              ) -> tuple[np.ndarray, float]:
        sc = self.scene.with_camera(width=size[0], height=size[1]).with_render(
            **plan.scene_changes())
        kw = {"seed": PILOT_SEED if seed is None else seed} if "spp" in dict(plan.settings) else {}
        t0 = time.perf_counter()
        r = self.rd.render(plan.method, scene=sc, **kw)
        img = r.image
        if count:
            self.frames += 1
            self.frame_s += time.perf_counter() - t0
        return img, time.perf_counter() - t0 - r.info.get("resident_build_seconds", 0.0)

    def start_warm(self, ests: list, size: tuple) -> None:
        """Load each candidate method's kernels and resident parts in an untimed
        frame on a thread of its own, cheapest method first, while the pilot
        truth traces: that is Python work (Warp hashes and loads its modules, 0.2
        s a method here), and the truth's launches let go of the interpreter. A
        light-state method warms on a small copy of the medium
        (:mod:`volgi.pilot_warm`), so that its light is not solved twice. Only
        on a CPU device: on a GPU the truth is traced in milliseconds."""
        if self.device != "cpu":
            return
        plans, seen = [], set()
        for e in sorted(ests, key=lambda e: e.prior.ms):
            m = e.plan.method
            if (self.backend, m) in _WARM or m in seen \
                    or is_truth_estimator(m, dict(e.plan.settings)):
                continue
            seen.add(m)
            plans.append(e.plan)
        if plans:
            self.warmer = threading.Thread(target=self._warm, args=(plans, size), daemon=True,
                                           name="volgi-pilot-warm")
            self.warmer.start()

    def _warm(self, plans: list, size: tuple) -> None:
        for plan in plans:
            if self.stop_warm.is_set():
                return
            try:
                if METHODS[plan.method].light_state:
                    warm_light_state(self.scene, self.medium, self.backend, plan, size)
                else:
                    self.frame(plan, size, count=False)
            except Exception:   # noqa: BLE001 - the timed pilot renders it again and reports it
                return
            _WARM.add((self.backend, plan.method))
            self.warmed += 1

    def join_warm(self) -> None:
        """Stop the warm thread after the method it is on: pilots are timed with
        nothing beside them (a method it did not reach warms in its pilot)."""
        self.stop_warm.set()
        if self.warmer is not None:
            t0 = time.perf_counter()
            self.warmer.join()
            self.warm_wait += time.perf_counter() - t0
            self.warmer = None

    def timed_frame(self, plan, size) -> tuple[np.ndarray, float]:
        """The frame and its time, with the light's own time measured first for
        a light-state method (fresh frame minus repeat), and a method's first
        frame in this process untimed (kernels load then; :meth:`start_warm`
        has most often rendered it already). A light-state method's first
        frame is untimed too, so that its light time leaves the kernels' load
        out (on this CPU 0.25-0.4 s of `diffusion`'s first fresh frame, against a
        solve of 0.4-0.6 s), at the cost of one more solve."""
        info = METHODS[plan.method]
        key = (self.backend, plan.method, repr(self.scene.light.direction),
               repr(self.scene.medium.phase))
        if (self.backend, plan.method) not in _WARM:
            self.frame(plan, size)
        _WARM.add((self.backend, plan.method))
        if info.light_state and key not in self.light_s:
            self.rd.forget_light(plan.method)      # the other methods' solves are kept
            _, fresh = self.frame(plan, size)
            img, again = self.frame(plan, size)
            self.light_s[key] = max(fresh - again, 0.0)
            return img, again
        return self.frame(plan, size)

    def light_seconds(self, plan) -> float:
        key = (self.backend, plan.method, repr(self.scene.light.direction),
               repr(self.scene.medium.phase))
        return self.light_s.get(key, 0.0)

    def measure(self, plan, truth: Truth, size: tuple) -> tuple:
        """``(measured, log e, sd of log e, frame seconds, rendered settings)`` of
        ``plan`` at ``size``. The truth's own estimator is not rendered: its noise
        is the truth's scaled by the samples (:func:`transfer_input`) and its
        time the truth's per sample (the same kernels on the same pixels)."""
        s = dict(plan.settings)
        if is_truth_estimator(plan.method, s):
            log_e, sd = transfer_input(plan.method, s, truth.floor, truth.spp, 1.0, 0.0)
            return math.exp(log_e), log_e, sd, truth.sample_seconds * s["spp"], ()
        img, sec = self.timed_frame(plan, size)
        measured, e_hat, sd_log = pilot_error(truth, img)
        return measured, math.log(e_hat), sd_log, sec, plan.settings

    def estimate(self, est: Estimate, truth: Truth, size: tuple, budget: float) -> Estimate:
        plan = est.plan
        measured, log_e, sd, sec, rendered = self.measure(plan, truth, size)
        full = (self.scene.camera.width, self.scene.camera.height)
        ratio = max(full) / max(size)
        mu, s = self.transfer.of(plan.method).predict(log_e, sd, ratio, max(size))
        w_full = _work(self.model, self.stats, est.plan, full, self.scene, self.device)
        w_pilot = _work(self.model, self.stats, est.plan, size, self.scene, self.device)
        scale = (w_full / w_pilot if w_full and w_pilot
                 else full[0] * full[1] / (size[0] * size[1]))
        light = self.light_seconds(est.plan)
        z = 1.2816
        return replace(est, side=size, measured=measured, pilot_error=math.exp(log_e),
                       error=math.exp(mu), error_lo=math.exp(mu - z * s),
                       error_hi=math.exp(mu + z * s), p=p_meets(mu, s, budget),
                       pilot_ms=1e3 * sec, light_ms=1e3 * light, ms=1e3 * (light + sec * scale),
                       levels=est.levels + 1, rendered=rendered, note="")


def _pilot_level(run, live: list, truth, size: tuple, budget: float, confidence: float,
                 max_ms) -> list:
    """One level's pilots, cheapest first by the prior's time (scaled by the
    median measured-over-prior ratio of the pilots so far), skipping a plan
    predicted over :data:`BOUND` times the cheapest that meets the budget."""
    out, best, ratios = [], math.inf, []
    for e in sorted(live, key=lambda e: e.prior.ms):
        scale = float(np.median(ratios)) if ratios else 1.0
        if e.prior.ms * scale > BOUND * best:
            out.append(replace(e, note=f"{SKIPPED}: predicted over {BOUND:g}x a plan "
                                       f"that meets the budget"))
            continue
        est = run.estimate(e, truth, size, budget)
        if e.prior.ms > 0 and math.isfinite(est.ms):
            ratios.append(est.ms / e.prior.ms)
        if est.p >= confidence and (max_ms is None or est.ms <= max_ms):
            best = min(best, est.ms)
        out.append(est)
    return out


def _survivors(ests: list, max_ms) -> list:
    """The next level's candidates: the cheapest ETA-th (at least MIN_KEEP) of
    those piloted and likely enough to meet the budget in time, the closest, and
    those the bound skipped."""
    piloted = [e for e in ests if not e.note.startswith(SKIPPED)]
    ok = sorted((e for e in piloted if e.p >= P_KEEP and (max_ms is None or e.ms <= max_ms)),
                key=lambda e: e.ms)
    keep = ok[:max(math.ceil(len(piloted) / ETA), MIN_KEEP)]
    best = max(piloted, key=lambda e: (e.p, -e.error))
    # a plan the bound skipped is still a candidate: the next level's bound may need it
    return keep + ([best] if best not in keep else []) + [e for e in ests if e not in piloted]


def rank(ests: list, confidence: float, max_ms) -> list:
    marked = [replace(e, meets=e.levels > 0 and e.p >= confidence
                      and (max_ms is None or e.ms <= max_ms)) for e in ests]
    good = sorted((e for e in marked if e.meets), key=lambda e: e.ms)
    rest = sorted((e for e in marked if not e.meets),
                  key=lambda e: (e.levels == 0, -e.p, e.error if e.levels else e.prior.error))
    return good + rest


def _levels(run, live: list, sizes: list, max_error: float, confidence: float, max_ms,
            log) -> tuple:
    """The successive-halving levels: ``(done, impossible, levels, truth)``."""
    done: dict = {}
    impossible, levels, truth = False, [], None
    for i, size in enumerate(sizes):
        truth = run.truths.truth(size, max_error * TRUTH_FRACTION)
        run.join_warm()
        levels.append({"size": size, "candidates": len(live), "truth_spp": truth.spp,
                       "truth_floor": truth.floor})
        live = _pilot_level(run, live, truth, size, max_error, confidence, max_ms)
        done.update({id(e.plan): e for e in live})
        if log:
            log(f"pilots at {size[0]}x{size[1]}: {len(live)} plans against pathtrace at "
                f"{truth.spp} spp (floor {truth.floor:.4f})")
        if truth.floor > max_error:
            impossible = True
            break
        if i + 1 < len(sizes):
            live = _survivors(live, max_ms)
    return done, impossible, levels, truth


def _check(run, ests: list, truth, size: tuple, budget: float, confidence: float,
           max_ms) -> tuple[list, dict]:
    """The full-size check (:mod:`volgi.pilot_check`). The bound skipped plans
    dearer than twice one that met the budget at its pilot; where the checks
    overturned that, those predicted under the plan that now meets it are
    piloted, and the check runs again."""
    ests, parts = check_level(run, ests, truth, size, budget, confidence, max_ms)
    best = min((e.ms for e in ests if e.levels and e.p >= confidence
                and (max_ms is None or e.ms <= max_ms)), default=math.inf)
    skipped = [e for e in ests if e.note.startswith(SKIPPED) and e.prior.ms < best]
    if parts["checks"] and skipped:
        more = {id(e.plan): e for e in _pilot_level(run, skipped, truth, size, budget,
                                                     confidence, max_ms)}
        ests, again = check_level(run, [more.get(id(e.plan), e) for e in ests], truth, size,
                                  budget, confidence, max_ms)
        parts = {k: (v + again[k] if not isinstance(v, str) else v or again[k])
                 for k, v in parts.items()}
    return ests, parts


def plan_with_pilots(scene: Scene, medium, max_error: float, *, backend: str = "warp-cpu",
                     confidence: float = CONFIDENCE, max_ms: Optional[float] = None,
                     model=None, transfer=None, methods: Optional[tuple] = None,
                     max_truth_spp: int = TRUTH_MAX_SPP, cache: bool = True,
                     check: bool = True,
                     log: Optional[Callable[[str], None]] = None) -> PilotPlan:
    """Plan ``scene`` for ``max_error`` (relative L2 against the converged
    path tracer) with pilots: the module docstring's steps. ``methods``
    restricts the candidates; ``max_truth_spp`` is the most samples the pilot
    truth may trace (a budget under its floor there is *impossible*: the
    answer names the closest plan and the floor); ``check``: the last level
    at full size (:mod:`volgi.pilot_check`)."""
    if not (isinstance(max_error, (int, float)) and max_error > 0 and math.isfinite(max_error)):
        raise MethodError(f"--max-error: expected a positive relative L2 error, got {max_error!r}")
    if not 0.0 < confidence < 1.0:
        raise MethodError(f"--confidence: expected a probability in (0, 1), got {confidence!r}")
    if max_ms is not None and not (max_ms > 0 and math.isfinite(max_ms)):
        raise MethodError(f"--max-ms: expected a positive time in milliseconds, got {max_ms!r}")
    key = _cache_key(scene, backend, max_error, confidence, max_ms, methods, check)
    kept = medium.__dict__.setdefault("_volgi_plans", {})
    if cache and key in kept:
        return replace(kept[key], cached=True, seconds=0.0)
    t0 = time.perf_counter()
    model = load_model() if model is None else model
    transfer = load_transfer() if transfer is None else transfer
    stats = planning_stats(scene, medium, backend)
    t_stats = time.perf_counter() - t0
    full = (scene.camera.width, scene.camera.height, scene.render.light_buffer, scene.render.taps)
    dev = BACKENDS[backend].device
    cands = [p for p in (predict_plan(model, stats, pl, full, dev)
                         for pl in all_plans(model, dev, backend, methods)) if p is not None]
    if not cands:
        raise MethodError(f"--backend: the planner has no plans on {backend}")
    ests = [Estimate(p.plan, p) for p in cands]
    sigma = {m: em.sigma for m, em in model.error.items()}
    live = [e for e in ests
            if e.prior.error * math.exp(-PRUNE_Z * sigma[e.plan.method]) <= max_error]
    for e in ests:
        if e not in live:
            e.note = "pruned by the prior"
    if not live:     # the prior is only a prior: the closest few still get a pilot
        live = sorted(ests, key=lambda e: e.prior.error)[:MIN_KEEP]
    run = _Pilots(scene, medium, backend, model, transfer, stats, log)
    sizes = list(dict.fromkeys(pilot_size(scene, s) for s in level_sides(scene)))
    run.truths.max_spp = int(max_truth_spp)
    run.start_warm(live, sizes[0])
    try:
        done, impossible, levels, truth = _levels(run, live, sizes, max_error, confidence,
                                                  max_ms, log)
    finally:        # a pilot that raises leaves no thread rendering behind it
        run.join_warm()
    final, checks = [done.get(id(e.plan), e) for e in ests], {}
    if not impossible and check:
        final, checks = _check(run, final, truth, sizes[len(levels) - 1], max_error,
                               confidence, max_ms)
    ranked = rank(final, confidence, max_ms)
    chosen = ranked[0] if ranked[0].meets and not impossible else None
    out = PilotPlan(max_error, confidence, ranked, chosen, truth.floor, truth.spp,
                    tuple(sizes[len(levels) - 1]), time.perf_counter() - t0, run.frames,
                    impossible=impossible, levels=levels,
                    truths={sz: run.truths.truth(sz, math.inf) for sz in run.truths.pools},
                    parts={"stats": t_stats,
                           "truth": sum(run.truths.pools[sz]["s"] for sz in sizes[:len(levels)]),
                           "pilot_frames": run.frame_s, "warm_wait": run.warm_wait, **checks},
                    warmed=run.warmed)
    out.message = answer_line(out, max_ms)
    if cache:
        kept[key] = out
    return out


def answer_line(pp: PilotPlan, max_ms=None) -> str:
    """The one line the planner answers with."""
    best = pp.estimates[0]
    what = "pilot error" if best.rendered or not best.levels else "truth-scaled noise"
    closest = (f"{best.plan.label} ({what} {best.pilot_error:.3g}, predicted "
               f"{best.error:.3g}, P(error <= {pp.budget:g}) = {best.p:.2f}, {best.ms:.1f} ms)")
    if pp.impossible:
        return (f"no plan is predicted to meet --max-error {pp.budget:g}: it is below the pilot "
                f"truth's noise floor {pp.truth_floor:.3g} (pathtrace at {pp.truth_spp} spp, the "
                f"most the planner traces, at {pp.truth_size[0]}x{pp.truth_size[1]}); the "
                f"closest is {closest}")
    if pp.chosen is None:
        limit = f" within {max_ms:g} ms" if max_ms is not None else ""
        return (f"no plan is predicted to meet --max-error {pp.budget:g}{limit} with probability "
                f"{pp.confidence:g}; the closest is {closest}")
    return f"chosen: {closest}"
