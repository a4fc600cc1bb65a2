"""``volgi plan`` and ``volgi render --max-error``: the error-budget planner on
the command line (pilots: :mod:`volgi.pilots`; the prior: :mod:`volgi.error_budget`).

``volgi plan SCENE --max-error E`` renders pilots of the candidate plans and
prints every plan ranked: those whose probability of meeting the budget is at
least ``--confidence`` (default 0.9), and whose time is at most ``--max-ms``
when given, cheapest first, then the rest by probability; then how long the
planning took. ``volgi render SCENE --max-error E`` renders the first and
prints it; ``--verify`` also renders the converged path tracer and reports the
real error. ``--prior-only`` ranks by the regression alone (no pilots).
"""
from __future__ import annotations

import sys
import time

from measure.metrics import noise_rel_l2
from measure.reference_cache import PROBE_SPP, converged_reference, print_progress

from volgi.error_budget import DEVICE_CLASSES, Prediction, choose, load_model
from volgi.errors import MethodError
from volgi.pilots import CONFIDENCE, Estimate, PilotPlan, plan_with_pilots
from volgi.registry import BACKENDS, METHODS
from volgi.render import render, resolve_backend
from volgi.pilot import planning_stats
from volgi.transfer_functions import prepare_medium

#: flags that fix what the planner chooses: refused beside --max-error
PLANNED_FLAGS = {"method": "--method", "slices": "--slices", "spp": "--spp"}
TABLE_ROWS = 12
VERIFY_MAX_SPP = 16384


def add_budget_args(p, render_command: bool) -> None:
    p.add_argument("--max-error", type=float, required=not render_command,
                   help="error budget: relative L2 against the converged path tracer"
                        + (" (the planner then chooses method and settings)" if render_command
                           else ""))
    p.add_argument("--max-ms", type=float, help="time limit per frame in milliseconds")
    p.add_argument("--device", choices=DEVICE_CLASSES,
                   help="device class to plan for (default: the --backend's, else cpu)")
    p.add_argument("--error-model", help="error-model TOML (default: the shipped one)")
    p.add_argument("--confidence", type=float, default=CONFIDENCE,
                   help=f"the least probability of meeting --max-error (default {CONFIDENCE})")
    p.add_argument("--prior-only", action="store_true",
                   help="rank by the regression on scene statistics alone, without pilots")


def add_parser(subparsers):
    p = subparsers.add_parser(
        "plan", help="rank methods and settings by predicted error and time for a budget",
        description="Predict, from cheap statistics of the scene, each method's relative L2 "
                    "error against the converged path tracer and its frame time, and rank the "
                    "plans: those meeting --max-error cheapest first.")
    p.add_argument("scene", help="built-in scene name, a .toml scene file or a volume file")
    p.add_argument("--backend", choices=list(BACKENDS), help="plan for this backend only")
    p.add_argument("--width", type=int, help="image width in pixels (default: the scene's)")
    p.add_argument("--height", type=int, help="image height in pixels (default: the scene's)")
    p.add_argument("--all", action="store_true", help=f"every plan, not the first {TABLE_ROWS}")
    add_budget_args(p, render_command=False)
    return p


def device_of(args) -> str:
    if args.backend is not None:
        dev = BACKENDS[resolve_backend(args.backend)].device
        if args.device is not None and args.device != dev:
            raise MethodError(f"--device: {args.device} does not match --backend {args.backend} "
                              f"({dev})")
        return dev
    return args.device or "cpu"


def plan_backend(args) -> str:
    """The backend the pilots render on: ``--backend``, else Warp on the device."""
    dev = device_of(args)
    backend = resolve_backend(args.backend or "warp")
    if BACKENDS[backend].device != dev:
        raise MethodError(f"--device: the pilots render on Warp, which runs on "
                          f"{BACKENDS[backend].device} here, not {dev}; pass --prior-only")
    return backend


def plan_scene(scene, args):
    """``(PilotPlan or list of Predictions, medium)``."""
    medium = prepare_medium(scene)
    model = load_model(args.error_model)
    if getattr(args, "prior_only", False):
        stats = planning_stats(scene, medium)
        size = (scene.camera.width, scene.camera.height, scene.render.light_buffer,
                scene.render.taps)
        backend = resolve_backend(args.backend) if args.backend else None
        return choose(model, stats, size, args.max_error, device_of(args), backend,
                      args.max_ms), medium
    return plan_with_pilots(scene, medium, args.max_error, backend=plan_backend(args),
                            confidence=args.confidence, max_ms=args.max_ms, model=model), medium


def _row(p: Prediction) -> str:
    mark = "yes" if p.meets else "no"
    return (f"{p.plan.label:44s} {p.error:7.3f} [{p.error_lo:.3f}, {p.error_hi:.3f}] "
            f"{p.ms:10.1f} {mark:>5s}  {p.why}")


def print_table(preds: list[Prediction], limit) -> None:
    print(f"{'plan':44s} {'error':>7s} {'80% interval':>16s} {'ms':>10s} {'meets':>5s}  why")
    for p in preds[:limit]:
        print(_row(p))


#: the plan column's width: the longest built-in label
#: ("emission_absorption slices=128 on warp-cuda") and a space
PLAN_WIDTH = 45


def _pilot_row(e: Estimate) -> str:
    w = PLAN_WIDTH
    if not e.levels:
        return f"{e.plan.label:{w}s} {'-':>7s} {'-':>6s} {'':24s} {'':>9s} {'no':>5s}  {e.note}"
    side = f"{e.side[0]}x{e.side[1]}"
    return (f"{e.plan.label:{w}s} {side:>7s} {e.p:6.2f} {e.error:7.3f} [{e.error_lo:.3f}, "
            f"{e.error_hi:.3f}] {e.ms:9.1f} {'yes' if e.meets else 'no':>5s}  "
            f"pilot {e.pilot_error:.3f}")


def print_pilot_table(pp: PilotPlan, limit) -> None:
    print(f"{'plan':{PLAN_WIDTH}s} {'pilot':>7s} {'P':>6s} {'error':>7s} {'80% interval':>16s} "
          f"{'ms':>9s} {'meets':>5s}")
    for e in pp.estimates[:limit]:
        print(_pilot_row(e))


def planning_line(pp: PilotPlan) -> str:
    if pp.cached:
        return "planned: from the plan cache (same scene, view class and budget)"
    parts = pp.parts
    warm = (f", {pp.warmed} methods' first frames beside the truth, waited "
            f"{parts['warm_wait']:.2f} s" if pp.warmed else "")
    check = (f", {parts['checks']} checked at full size {parts['check_frames']:.2f} s against a "
             f"truth of {parts['check_truth']:.2f} s" if parts.get("checks") else "")
    return (f"planned in {pp.seconds:.2f} s (statistics {parts['stats']:.2f} s, truth "
            f"{parts['truth']:.2f} s{warm}, {pp.pilots} pilot frames "
            f"{parts['pilot_frames']:.2f} s{check}): "
            f"truth pathtrace at {pp.truth_spp} spp (floor {pp.truth_floor:.4f}) at "
            f"{pp.truth_size[0]}x{pp.truth_size[1]}")


def failure(preds: list[Prediction], args) -> str:
    best = preds[0]
    limit = f" within {args.max_ms:g} ms" if args.max_ms is not None else ""
    return (f"no plan is predicted to meet --max-error {args.max_error:g}{limit}; the closest is "
            f"{best.plan.label} (predicted {best.error:.3f}, up to {best.error_upper:.3f} at 90%, "
            f"{best.ms:.1f} ms)")


def cmd_plan(args, scene) -> int:
    planned, _ = plan_scene(scene, args)
    print(f"{scene.name}: budget relative L2 {args.max_error:g}"
          + (f", {args.max_ms:g} ms" if args.max_ms is not None else "")
          + f", device {device_of(args)}"
          + ("" if args.prior_only else f", confidence {args.confidence:g}"))
    limit = None if args.all else TABLE_ROWS
    if args.prior_only:
        print_table(planned, limit)
        if not planned[0].meets:
            print(failure(planned, args))
            return 1
        print(f"chosen: {planned[0].plan.label}")
        return 0
    print_pilot_table(planned, limit)
    print(planning_line(planned))
    print(planned.message)
    return 0 if planned.chosen is not None else 1


def check_budget_flags(args) -> None:
    for key, flag in PLANNED_FLAGS.items():
        if getattr(args, key, None) is not None:
            raise MethodError(f"{flag}: the planner chooses it under --max-error; give one or "
                              "the other")


def verify(scene, medium, image, pred, budget: float, quiet: bool = False) -> str:
    """The real error against a path-traced reference converged until its own
    noise floor (relative L2 of its standard error) is a quarter of the budget
    (or :data:`VERIFY_MAX_SPP` samples). It says first what it will trace, then
    its progress and the time left on stderr (``quiet``: neither)."""
    from skimage.metrics import normalized_root_mse   # 0.6 s of scipy.stats: not at start-up
    target = budget / 4
    w, h = scene.camera.width, scene.camera.height
    if not quiet:
        print(f"verify: tracing pathtrace at {w}x{h} ({w * h} pixels) until its noise floor is "
              f"{target:.4g} (a quarter of --max-error), at most {VERIFY_MAX_SPP} spp; a "
              f"{PROBE_SPP}-spp probe estimates the samples and time (read back if cached)",
              file=sys.stderr, flush=True)
    ref = converged_reference(scene, target, max_spp=VERIFY_MAX_SPP, medium=medium,
                              progress=None if quiet else print_progress("verify: pathtrace"))
    err = float(normalized_root_mse(ref.image, image))
    floor = noise_rel_l2(ref.image, ref.std_error) or 0.0
    cached = " (cached)" if ref.info.get("cache") == "hit" else ""
    return (f"verified: relative L2 {err:.4f} against pathtrace at {ref.info.get('spp')} spp"
            f"{cached} (its noise floor {floor:.4f}); predicted {pred.error:.4f} "
            f"[{pred.error_lo:.4f}, {pred.error_hi:.4f}]")


def render_budget(scene, args):
    """Choose the plan, render it; returns (result, seconds, lines to print)."""
    check_budget_flags(args)
    planned, medium = plan_scene(scene, args)
    if getattr(args, "prior_only", False):
        best = planned[0]
        if not best.meets:
            raise MethodError(failure(planned, args))
        said = f"predicted error {best.error:.3f} [{best.error_lo:.3f}, {best.error_hi:.3f}], " \
               f"{best.ms:.1f} ms ({best.why})"
    else:
        if planned.chosen is None:
            raise MethodError(planned.message)
        best = planned.chosen
        said = (f"P(error <= {args.max_error:g}) = {best.p:.2f}, predicted error "
                f"{best.error:.3f} [{best.error_lo:.3f}, {best.error_hi:.3f}], {best.ms:.1f} ms; "
                + planning_line(planned))
    plan = best.plan
    seed = getattr(best, "seed", None)      # a checked plan: the image measured at full size
    chosen = scene.with_render(method=plan.method, **plan.scene_changes(),
                               **({} if seed is None else {"seed": seed}))
    t0 = time.perf_counter()
    result = render(chosen, backend=plan.backend, medium=medium, progress=not args.quiet)
    dt = time.perf_counter() - t0
    lines = [f"plan: {plan.label}: {said}; {METHODS[plan.method].summary}"]
    if getattr(args, "verify", False):
        lines.append(verify(scene, medium, result.image, best, args.max_error,   # its own reference
                            quiet=getattr(args, "quiet", False)))
    return result, dt, lines
