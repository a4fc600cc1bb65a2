"""``volgi bench``: the speed/accuracy benchmark from the command line.

``volgi_cli/main.py`` calls :func:`add_parser` on its subparsers and :func:`run`
with the parsed arguments; ``python -m bench.cli ...`` does the same on its own.

Examples
--------
::

    volgi bench my.toml            # which method, at which setting, for 5 / 10 / 20 %
    volgi bench --quick
    volgi bench cloud smoke --methods shadowed,multiple --backends numpy,torch \\
        --sweep slices=64,128,256 taps=1,4,8 --repeat 5 --out bench_out
    volgi bench --full --out results/full
"""
from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from volgi.render import resolve_backend

from .config import BenchConfig
from .locking import EXIT_BUSY, BenchBusy, BenchInterrupted, stop_on_signals
from .peers import PEERS
from .presets import (ALL_BACKENDS, DEFAULT, DEFAULT_REF_ERROR, DEFAULT_SWEEP, MODES, PRESETS,
                      RIVAL_SPP, RIVALS)


def _csv_list(values) -> tuple:
    out = []
    for v in values or ():
        out += [x for x in v.split(",") if x]
    return tuple(out)


def _none_or_list(values):
    """A list flag: None when not given, ``()`` for ``none`` (e.g. ``--methods none
    --peers vtk`` runs the peer alone), else the names."""
    if not values:
        return None
    names = _csv_list(values)
    return () if names == ("none",) else names


def parse_sweep(items) -> dict:
    """``["slices=64,128", "taps=1,4"]`` -> ``{"slices": ("64", "128"), "taps": ("1", "4")}``
    (values are typed later, against the scene's ``[render]`` fields)."""
    sweep = {}
    for item in items or ():
        if "=" not in item:
            raise argparse.ArgumentTypeError(f"--sweep: expected key=v1,v2,..., got {item!r}")
        key, vals = item.split("=", 1)
        values = tuple(v for v in vals.split(",") if v)
        if not values:
            raise argparse.ArgumentTypeError(f"--sweep: {key} has no values")
        sweep[key.strip()] = values
    return sweep


def _seconds(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        v = -1.0
    if not v >= 0.0 or v == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a finite number of seconds >= 0, got {text!r}")
    return v


def _fraction(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        v = -1.0
    if not 0.0 <= v < 1.0:
        raise argparse.ArgumentTypeError(f"expected a relative error in [0, 1), got {text!r}")
    return v


def _size(text: str) -> tuple[int, int]:
    w, _, h = text.lower().partition("x")
    return int(w), int(h or w)


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``bench`` subcommand to an argparse ``subparsers`` object."""
    p = subparsers.add_parser(
        "bench", help="speed/accuracy benchmark of every mode, backend and setting",
        description="Render every scene x method x setting x backend, time it (warm-up, "
                    "then median of repeats), score it against the path-traced truth (and "
                    "single scattering against raymarch_single) and write results.json, "
                    "results.csv, images, plots, report.md and report.html, which open with "
                    "the method and settings to use for a budget of 1/5/10/20 % relative "
                    "error. On its defaults it runs every mode and the rival on the fastest "
                    "backend here, sweeping each method's cost knob ("
                    + ", ".join(f"{k}={','.join(map(str, v))}" for k, v in DEFAULT_SWEEP.items())
                    + f"), against a reference traced until its noise floor is "
                    f"{DEFAULT_REF_ERROR:.3g} (a third of 5 %), with progress and the time left. "
                    "Peers (VTK, Mitsuba) run only when named.")
    p.add_argument("scenes", nargs="*", help="built-in scene names or scene TOML paths "
                   "(default: the preset's; all built-ins)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--quick", action="store_true",
                   help="small sizes, CPU backends, slices 32,64,128, the rival at spp "
                        f"{','.join(map(str, RIVAL_SPP))}: under 2 minutes on 2 cores")
    g.add_argument("--full", action="store_true", help="the GPU run: every backend, full sweep")
    p.add_argument("--methods", nargs="+",
                   help=f"modes ({', '.join(MODES)}) and rivals ({', '.join(RIVALS)}; "
                        "comma or space separated), or none")
    p.add_argument("--backends", nargs="+", help=f"{', '.join(ALL_BACKENDS)}, or none")
    p.add_argument("--sweep", nargs="+", metavar="KEY=V1,V2",
                   help="[render] keys to sweep, e.g. slices=64,128 taps=1,4,8")
    p.add_argument("--sweep-mode", choices=("product", "axes"),
                   help="every combination (product) or one key at a time (axes)")
    p.add_argument("--set", nargs="+", metavar="KEY=V", dest="fixed",
                   help="[render] keys fixed for every run, e.g. light_buffer=128")
    p.add_argument("--repeat", type=int, help="timed repeats after the warm-up")
    p.add_argument("--max-repeat-s", type=_seconds, metavar="S",
                   help="stop repeating a run once its timed calls took S seconds")
    p.add_argument("--out", type=Path, help="output folder (default bench_out/<preset>)")
    p.add_argument("--size", type=_size, metavar="WxH", help="image size override")
    p.add_argument("--volume-res", type=int, metavar="N",
                   help="longest voxel side of every volume (resolution override)")
    p.add_argument("--spp", type=int, help="samples per pixel of the pathtrace reference "
                   "(alone: a fixed count; with --ref-error: the most it may take)")
    p.add_argument("--ref-error", type=_fraction, metavar="E",
                   help="trace the reference until its noise floor (relative L2 of its "
                        f"standard error) is E (default {DEFAULT_REF_ERROR:.3g}: a third of the "
                        "smallest budget resolved, 5 %%; 0.0033 resolves 1 %%); 0: a fixed --spp")
    p.add_argument("--max-depth", type=int, help="path depth of the pathtrace reference")
    p.add_argument("--max-scenes", type=int, help="how many built-ins when no scene is named")
    p.add_argument("--threads", type=int, help="torch.set_num_threads for the run")
    p.add_argument("--peers", nargs="+", help=f"{', '.join(PEERS)}, or none")
    p.add_argument("--no-features-check", action="store_true",
                   help="skip the full-pipeline (features=full_features()) comparison")
    p.add_argument("--no-resume", action="store_true",
                   help="start over instead of skipping rows already in results.json")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-plots", action="store_true", help="no contact sheets or plots")
    p.set_defaults(func=run)
    return p


def config_from_args(args):
    """A :class:`bench.config.BenchConfig` from the preset and the flags."""
    preset = PRESETS["quick"] if args.quick else PRESETS["full"] if args.full else DEFAULT
    fixed = None
    if args.fixed:
        fixed = {k: v[0] for k, v in parse_sweep(args.fixed).items()}
        fixed = {**preset.fixed, **fixed}
    peers, methods, backends = (_none_or_list(v) for v in (args.peers, args.methods,
                                                           args.backends))
    width, height = args.size if args.size else (None, None)
    # --spp alone is a fixed count; --ref-error 0 turns convergence off
    ref_error = args.ref_error if args.ref_error is not None else (0.0 if args.spp else None)
    cfg = BenchConfig.from_preset(
        preset, args.out or Path("bench_out") / preset.name,
        scenes=list(args.scenes) or None,
        methods=methods, backends=backends,
        sweep=parse_sweep(args.sweep) if args.sweep else None,
        sweep_mode=args.sweep_mode, fixed=fixed, repeat=args.repeat,
        max_repeat_s=args.max_repeat_s,
        width=width, height=height, volume_max=args.volume_res, ref_spp=args.spp,
        ref_max_depth=args.max_depth, threads=args.threads,
        ref_error=ref_error,
        twins=True if backends else None, max_scenes=args.max_scenes, peers=peers,
        features_check=False if args.no_features_check else None,
        resume=False if args.no_resume else None,
        progress=False if args.no_progress else None,
        plots=False if args.no_plots else None,
        command="volgi " + " ".join(shlex.quote(a) for a in (
            ["bench"] + args.argv if getattr(args, "argv", None) is not None else sys.argv[1:])),
    )
    if args.sweep:  # an explicit sweep replaces the preset's per-backend one too
        cfg.backend_sweep = {}
    if cfg.ref_error == 0.0:
        cfg.ref_error = None
    return cfg


def resolve_backends(cfg) -> None:
    """``warp`` (the default's backend) as the device it picks here, so that every
    row names the backend that ran (``warp-cuda`` or ``warp-cpu``)."""
    cfg.backends = tuple(dict.fromkeys(resolve_backend(b) if b == "warp" else b
                                       for b in cfg.backends))


def run(args) -> int:
    """Run the bench for parsed ``args``; prints where the results went and the
    bench's own overhead. Returns the exit status: 1 when no run succeeded,
    75 when another bench holds the output folder, 128 + the signal number
    when SIGINT or SIGTERM stopped it (see :mod:`bench.locking`)."""
    # the runner (Torch, the metrics, the backends' stage code) loads when a bench runs,
    # not when the command line is built
    from .runner import Bench
    cfg = config_from_args(args)
    resolve_backends(cfg)
    try:
        bench = Bench(cfg)
    except BenchBusy as exc:            # another bench writes this folder
        print(f"bench: {exc}", file=sys.stderr)
        return EXIT_BUSY
    try:
        with stop_on_signals():
            summary = bench.run()
    except BenchInterrupted as exc:     # the store is written: a rerun resumes
        print(f"bench: stopped by {exc.name}; {len(bench.store.rows)} rows kept in "
              f"{cfg.out}; run the same command again to resume", file=sys.stderr)
        return 128 + exc.signum
    rows = [r for r in bench.store.all_rows() if r.get("scene") in bench.cases]
    counts = {s: sum(r.get("status") == s for r in rows) for s in ("ok", "skipped", "failed")}
    print(f"bench: {counts['ok']} ok, {counts['skipped']} skipped, {counts['failed']} failed "
          f"-> {cfg.out / 'report.md'}")
    from .recommend import by_scene, recommend, sentence
    for scene, picks in by_scene(recommend(rows)).items():   # the report's first section
        print(f"bench: {scene}: " + sentence(picks).replace("**", ""))
    b = summary["buckets"]
    print(f"bench: wall {summary['total_s']:.1f} s, rendering {summary['render_s']:.1f} s, "
          f"bench overhead {summary['overhead_s']:.2f} s ({summary['overhead_pct']:.1f} %: "
          + ", ".join(f"{k} {v:.2f} s" for k, v in b.items() if k != "render") + ")")
    return 0 if counts["ok"] else 1


def main(argv=None) -> int:
    """``python -m bench.cli``: the bench subcommand on its own."""
    parser = argparse.ArgumentParser(prog="volgi")
    sub = parser.add_subparsers(dest="command", required=True)
    add_parser(sub)
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(argv)
    args.argv = argv[1:]
    return args.func(args)


if __name__ == "__main__":
    raise SystemExit(main())
