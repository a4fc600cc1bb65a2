"""``volgi calibrate``: fit a fast model's coefficients to the path tracer and
test them on scenes the fit never sees.

``volgi_cli/main.py`` calls :func:`add_parser` on its subparsers; ``python -m
bench.calibrate ...`` does the same on its own. The fit itself is
:mod:`bench.calibration_fit`, the scene sets :mod:`bench.calibration_sets`.

What it does, in order:

1. renders (or reads from the cache, :func:`measure.reference_cache.reference_image`)
   the ``pathtrace`` reference of every training and test scene;
2. fits each model's continuous coefficients on the training scenes from
   :data:`bench.calibration_fit.PRIOR`, gradient-based (Torch autograd through
   the CPU reference);
3. prints the relative L2 error before and after on every scene, with the
   reference's noise floor beside it (``sqrt(sum se^2) / sqrt(sum ref^2)``:
   an error near it is not resolved);
4. writes the coefficients as a TOML file (atomically: a temporary file, then a
   rename), each table with a ``fitted = "..."`` line saying how; with
   ``--results``, the error tables as JSON, a Markdown report and the test
   scenes' references (so the tests can check the table without a path tracer).

Examples
--------
The shipped defaults (``volgi/data/model_params.toml``) and the committed
tables (``bench/results/calibration/``) are made by::

    volgi calibrate --train calib-train --test calib-test,builtin \\
        -o volgi/data/model_params.toml --results bench/results/calibration
"""
from __future__ import annotations

import argparse
import json
import sys
import time
import tomllib
from pathlib import Path
from typing import Optional

from volgi.imageio import save_npz, write_text_atomic
from volgi.models import PARAMS

from typing import TYPE_CHECKING

from measure.reference_cache import DEFAULT_CACHE_DIR

from .calibration_report import report_markdown, summary
from .calibration_sets import resolve_groups

if TYPE_CHECKING:
    from .calibration_fit import FitResult, Target

MODELS = tuple(PARAMS)
#: the seed's model, scored beside the fitted ones (it has no coefficients)
BASELINE = "multiple"
DEFAULT_SPP = 8192
DEFAULT_MAX_DEPTH = 1024
LOSS_WORDS = {"rel_l2": "relative L2", "rel_l2_squared": "squared relative L2"}
#: the choices of --optimizer and --loss: those of :mod:`bench.calibration_fit`
#: (which loads the Torch reference, so the command line names them itself;
#: tests/test_calibration.py checks that the two agree)
OPTIMIZERS = ("lbfgs", "adam")
LOSSES = tuple(LOSS_WORDS)


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        v = 0
    if v <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return v


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``calibrate`` subcommand to an argparse ``subparsers`` object."""
    p = subparsers.add_parser(
        "calibrate", help="fit the fast models' coefficients to the path tracer",
        description="Render (or read cached) pathtrace references, fit each model's "
                    "coefficients on the training scenes by gradient descent through the Torch "
                    "CPU reference, print the error before/after on training and test scenes "
                    "beside the references' noise floor, and write the coefficients as TOML.")
    p.add_argument("--train", required=True,
                   help="training scenes: set names (calib-train, calib-test, builtin), built-in "
                        "scene names or .toml files, comma-separated")
    p.add_argument("--test", required=True, help="held-out scenes, as --train (never fitted on)")
    p.add_argument("--model", default="all", choices=("all",) + MODELS,
                   help="which model to fit (default: all)")
    p.add_argument("-o", "--output", required=True,
                   help="TOML file for the coefficients (tables of models not fitted now are "
                        "kept from it)")
    p.add_argument("--results", help="folder for the error tables (JSON, report.md) and the test "
                                     "scenes' references")
    p.add_argument("--spp", type=_positive_int, default=DEFAULT_SPP,
                   help=f"samples per pixel of the references (default {DEFAULT_SPP})")
    p.add_argument("--max-depth", type=_positive_int, default=DEFAULT_MAX_DEPTH,
                   help=f"most scattering events per reference path (default {DEFAULT_MAX_DEPTH})")
    p.add_argument("--iterations", type=_positive_int, default=20,
                   help="optimiser iterations (default 20)")
    p.add_argument("--optimizer", default="lbfgs", choices=OPTIMIZERS)
    p.add_argument("--loss", default="rel_l2", choices=LOSSES,
                   help="per-scene term: relative L2 (default) or its square, averaged")
    p.add_argument("--lr", type=float, default=0.1, help="Adam's step size (default 0.1)")
    p.add_argument("--octaves", type=_positive_int,
                   help="octave count held fixed in the fit (default: the fit's prior, "
                        "bench/calibration_fit.py PRIOR)")
    p.add_argument("--size", type=_positive_int, help="image side of every scene (default: the "
                                                      "set's own, 32 generated, 48 built-in)")
    p.add_argument("--ref-backend", default="warp", help="Warp backend of the references "
                                                         "(default warp: CUDA if present)")
    p.add_argument("--cache-dir", default=str(DEFAULT_CACHE_DIR), help="reference cache folder")
    p.add_argument("--threads", type=_positive_int, default=1,
                   help="Torch CPU threads (default 1: the cores are shared)")
    p.add_argument("-q", "--quiet", action="store_true", help="no per-evaluation lines")
    p.set_defaults(func=run)
    return p


def command_line(args) -> str:
    """The command that reproduces this run (every setting spelled out)."""
    parts = ["volgi calibrate", f"--train {args.train}", f"--test {args.test}"]
    if args.model != "all":
        parts.append(f"--model {args.model}")
    parts += [f"--spp {args.spp}", f"--max-depth {args.max_depth}",
              f"--iterations {args.iterations}", f"--optimizer {args.optimizer}",
              f"--loss {args.loss}"]
    if args.optimizer == "adam":
        parts.append(f"--lr {args.lr:g}")
    for flag, value in (("--octaves", args.octaves), ("--size", args.size)):
        if value:
            parts.append(f"{flag} {value}")
    parts.append(f"-o {args.output}")
    if args.results:
        parts.append(f"--results {args.results}")
    return " ".join(parts)


def rounded(params: dict) -> dict:
    """Coefficients as written to the TOML file (6 significant digits), so the
    error table is that of the shipped values."""
    return {k: (v if isinstance(v, int) else float(f"{v:.6g}")) for k, v in params.items()}


def _sizes(targets: list[Target]) -> str:
    """``32x32 px, 128 slices`` (every distinct size and slice count)."""
    px = sorted({f"{t.scene.camera.width}x{t.scene.camera.height}" for t in targets})
    sl = sorted({t.scene.render.slices for t in targets})
    return f"{'/'.join(px)} px, {'/'.join(map(str, sl))} slices"


def fitted_text(res: FitResult, args, train: list[Target]) -> str:
    """The ``fitted = "..."`` line: how, on what, how far."""
    opt = {"lbfgs": "L-BFGS (strong-Wolfe line search)", "adam": f"Adam (lr {args.lr:g})"}
    fixed = {k: v for k, v in res.start.items() if isinstance(v, int)}
    return (f"{opt[res.optimizer]} on {args.train} ({len(train)} scenes, {_sizes(train)}; "
            f"pathtrace {args.spp} spp, max_depth {args.max_depth}), loss = mean "
            f"{LOSS_WORDS[res.loss]}, {res.iterations} iterations ({len(res.history)} "
            f"evaluations), loss "
            f"{res.loss_before:.4f} -> {res.loss_after:.4f}, from "
            + ", ".join(f"{k} = {v:g}" for k, v in res.start.items())
            + (f" ({', '.join(fixed)} held fixed)" if fixed else "")
            + f"; by `{command_line(args)}`")


def _read_tables(path: Path) -> dict:
    """``{model: {"values": {...}, "fitted": str}}`` of an existing TOML file ({} if none)."""
    if not path.is_file():
        return {}
    with open(path, "rb") as f:
        data = tomllib.load(f)
    out = {}
    for model, infos in PARAMS.items():
        t = data.get(model)
        if isinstance(t, dict) and all(p.name in t for p in infos):
            out[model] = {"values": {p.name: t[p.name] for p in infos},
                          "fitted": str(t.get("fitted", ""))}
    return out


def params_toml(tables: dict, command: str) -> str:
    """The coefficients file: a header saying how to reproduce it, then one
    table per model with each coefficient's meaning and range as a comment."""
    lines = ["# Coefficients of the fast multiple-scattering models (volgi.models): the shipped",
             "# defaults, written by `volgi calibrate` (bench/calibrate.py). Reproduce with",
             f"#   {command}",
             "# (references cached under .cache/volgi-ref; the error tables beside the fit are",
             "# in bench/results/calibration/). Each table's `fitted` says how it was fitted.", ""]
    for model in MODELS:
        if model not in tables:
            continue
        lines.append(f"[{model}]")
        for p in PARAMS[model]:
            v = tables[model]["values"][p.name]
            lines.append(f"# {p.name}: {p.meaning} (range {p.lo:g} to {p.hi:g})")
            lines.append(f"{p.name} = {int(v) if p.integer else repr(float(v))}")
        lines += [f"fitted = {json.dumps(tables[model]['fitted'])}", ""]
    return "\n".join(lines)


def error_rows(targets: list[Target], before: list[float], after: Optional[list[float]]):
    """One dict per scene: group, scene, size, slices, noise floor, errors."""
    rows = []
    for i, t in enumerate(targets):
        row = {"group": t.group, "scene": t.scene.name,
               "size": f"{t.scene.camera.width}x{t.scene.camera.height}",
               "slices": t.scene.render.slices, "noise_floor": t.floor,
               "before": before[i]}
        if after is not None:
            row["after"] = after[i]
        rows.append(row)
    return rows


def print_table(title: str, rows: list[dict], out=sys.stdout) -> None:
    """Per-scene errors and each group's summary, the noise floor beside them."""
    print(f"\n{title}", file=out)
    print(f"  {'group':12s} {'scene':30s} {'floor':>7s} {'before':>8s} {'after':>8s}", file=out)
    for r in rows:
        after = f"{r['after']:8.4f}" if "after" in r else ""
        print(f"  {r['group']:12s} {r['scene']:30s} {r['noise_floor']:7.4f} "
              f"{r['before']:8.4f} {after}", file=out)
    for group, s in summary(rows).items():
        after = (f"{s['mean_after']:8.4f}   max {s['max_after']:.4f}, "
                 f"{s['within_10pct']}/{s['n']} within 0.10" if "mean_after" in s else "")
        print(f"  {group:12s} {'mean':30s} {s['mean_noise_floor']:7.4f} "
              f"{s['mean_before']:8.4f} {after}", file=out)


def _log(args):
    return (lambda s: None) if args.quiet else (lambda s: print(s, flush=True))


def _calibrate_model(model: str, args, train, test, log) -> tuple[dict, dict]:
    """Fit one model; returns its TOML table and its results record."""
    from .calibration_fit import PRIOR, evaluate, fit
    start = dict(PRIOR[model])
    if args.octaves and "octaves" in start:           # the octave count, held fixed
        start["octaves"] = args.octaves
    print(f"\n== {model}: fitting {', '.join(p.name for p in PARAMS[model] if not p.integer)} "
          f"on {len(train)} scenes", flush=True)
    res = fit(model, train, start, args.iterations, args.optimizer, args.lr, loss=args.loss,
              log=log)
    params = rounded(res.params)
    everything = train + test
    rows = error_rows(everything, evaluate(model, everything, start),
                      evaluate(model, everything, params))
    print_table(f"{model}: relative L2 against pathtrace, before (prior) and after the fit "
                f"({res.seconds:.0f} s)", rows)
    print("  coefficients: " + ", ".join(f"{k} {start[k]:g} -> {v:g}" for k, v in params.items()))
    text = fitted_text(res, args, train)
    record = {"model": model, "command": command_line(args), "fitted": text, "prior": start,
              "params": params, "loss": args.loss, "loss_before": res.loss_before,
              "loss_after": res.loss_after,
              "fit_seconds": res.seconds, "history": res.history,
              "reference": {"method": "pathtrace", "spp": args.spp, "max_depth": args.max_depth,
                            "backend": sorted({t.info.get("backend", "?") for t in everything})},
              "train": args.train, "test": args.test, "rows": rows, "summary": summary(rows)}
    return {"values": params, "fitted": text}, record


def _save_references(folder: Path, test: list[Target]) -> None:
    """The generated test scenes' references (small), so the committed table
    can be checked without a path tracer."""
    arrays = {}
    for t in test:
        if t.group.startswith("calib"):
            arrays[f"{t.scene.name}__image"] = t.reference
            arrays[f"{t.scene.name}__std_error"] = t.std_error
    if arrays:
        save_npz(folder / "references.npz", **arrays)


def run(args) -> int:
    # the fit (Torch, the CPU reference's stages) loads when a calibration runs,
    # not when the command line is built
    import torch

    from .calibration_fit import evaluate, load_targets
    torch.set_num_threads(args.threads)
    log = _log(args)
    models = MODELS if args.model == "all" else (args.model,)
    train_groups = resolve_groups(args.train, args.size, loose="train")
    test_groups = resolve_groups(args.test, args.size, loose="test")
    train_names = {s.name for _, scs in train_groups for s in scs}
    for _, scs in test_groups:
        for s in scs:
            if s.name in train_names:
                raise ValueError(f"--test: scene {s.name} is also a training scene (--train)")
    t0 = time.perf_counter()
    print(f"references: pathtrace {args.spp} spp, max_depth {args.max_depth}", flush=True)
    kw = dict(spp=args.spp, max_depth=args.max_depth, backend=args.ref_backend,
              cache_dir=Path(args.cache_dir), log=log)
    train = load_targets(train_groups, **kw)
    test = load_targets(test_groups, **kw)
    out = Path(args.output)
    tables = _read_tables(out)
    results = Path(args.results) if args.results else None
    for model in models:
        tables[model], record = _calibrate_model(model, args, train, test, log)
        if results is not None:
            write_text_atomic(results / f"{model}.json", json.dumps(record, indent=1) + "\n")
    write_text_atomic(out, params_toml(tables, command_line(args)))
    if results is not None:
        everything = train + test
        base = error_rows(everything, evaluate(BASELINE, everything, None), None)
        write_text_atomic(results / f"baseline_{BASELINE}.json",
                          json.dumps({"method": BASELINE, "rows": base}, indent=1) + "\n")
        _save_references(results, test)
        write_text_atomic(results / "report.md", report_markdown(results))
    print(f"\nwrote {out}" + (f" and {results}/" if results else "")
          + f" in {time.perf_counter() - t0:.0f} s")
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.calibrate")
    sub = parser.add_subparsers(dest="command", required=True)
    add_parser(sub)
    args = parser.parse_args(["calibrate", *(sys.argv[1:] if argv is None else argv)])
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
