"""``volgi``, the application on top of every layer: render scenes, list them,
build references and run the bench.

Every error a user can cause (a bad scene key, a missing file, a method that
does not run on a backend) is printed as one line and the command exits with
status 2; ``--debug`` shows the traceback instead.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time
import tomllib
from pathlib import Path

import measure  # noqa: F401  (wires the backends: registering them imports no stage code)
from bench.calibrate import add_parser as add_calibrate
from bench.cli import add_parser as add_bench
from bench.render_all import render_all
from lessons.cli import add_parser as add_lesson
from measure.metrics import exposure_for
from measure.reference_cache import reference_image
import volgi
from volgi.api import scene_for
from volgi.imageio import save_npy, save_png
from volgi.errors import MethodError
from volgi.registry import (BACKENDS, GROUND_TRUTH_METHODS, METHODS, WARP_BACKENDS,
                            default_backend, family_runner)
from volgi.render import render, resolve_backend
from volgi.scene_io import VOLUME_SUFFIXES, check_limits, load_scene
from volgi.scenes import builtin_scenes
from volgi_explore.cli import add_parser as add_explore

from .plan import add_budget_args, render_budget
from .plan import add_parser as add_plan
from .plan import cmd_plan

EPILOG = """examples:
  volgi scenes                                   list the built-in scenes
  volgi render cloud -o out/cloud.png            render a built-in scene with its own settings
  volgi render cloud --method shadowed --slices 256 -o out/cloud_shadowed.png
  volgi render my_scene.toml --backend torch --width 512 --height 512 -o out/img.npy
  volgi render ct.nrrd --set transfer.preset=ct_hounsfield --exposure auto -o out/ct.png
  volgi render-all -o out/render                 every built-in scene in every mode + contact sheets
  volgi plan cloud --max-error 0.1              rank methods by predicted error and time
  volgi render cloud --max-error 0.1 --verify -o out/cloud.png   the cheapest plan that meets it
  volgi bench --quick                            the quick speed/accuracy benchmark (CPU)
  volgi explore cloud --backend warp-cpu         a live page on 127.0.0.1: move the light, see the error
"""


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    if v <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return v


def _exposure(text: str):
    """``--exposure``: a finite number > 0, or ``auto``."""
    if text == "auto":
        return text
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"expected a number > 0 or 'auto', got {text!r}")
    return v


def _setting(text: str) -> tuple[str, object]:
    """``--set section.key=VALUE``: the value is read as TOML (``3``, ``[1, 0.5, 0]``,
    ``"hg"``), else taken as a string."""
    key, eq, value = text.partition("=")
    if not eq or "." not in key or not key.split(".")[0]:
        raise argparse.ArgumentTypeError(f"expected section.key=VALUE, got {text!r}")
    try:
        parsed = tomllib.loads(f"v = {value}")["v"]
    except tomllib.TOMLDecodeError:
        parsed = value
    return key.strip(), parsed


def add_set_arg(p) -> None:
    """``--set SECTION.KEY=VALUE`` (repeatable) on a command that loads a scene."""
    p.add_argument("--set", type=_setting, action="append", metavar="SECTION.KEY=VALUE",
                   help="change one scene key, as in a scene file (the value is TOML): "
                        "--set medium.density_scale=12 --set transfer.preset=ct_hounsfield; "
                        "repeat for more")


def _settings(pairs) -> dict:
    """The ``--set`` pairs as TOML sections (``medium.phase.g=0.5`` nests)."""
    out: dict = {}
    for key, value in pairs or ():
        *sections, name = key.split(".")
        table = out
        for sec in sections:
            table = table.setdefault(sec, {})
        table[name] = value
    return out


#: what a scene key is called on the command line, for messages about a flag
FLAG_NAMES = {"render.slices": "--slices", "render.light_buffer": "--light-buffer",
              "render.spp": "--spp", "camera.width": "--width", "camera.height": "--height"}


def _load(scene_arg: str, args, planned: bool = True):
    """The scene with the command line's flags applied (``planned=False``: not
    the method, slices and spp, which the error-budget planner chooses)."""
    scene = scene_for(scene_arg, settings=_settings(getattr(args, "set", None)))
    changes = {}
    if not planned:
        args = argparse.Namespace(**{k: v for k, v in vars(args).items()
                                     if k not in ("method", "slices", "spp")})
    if getattr(args, "method", None):
        changes["method"] = args.method
    if getattr(args, "slices", None):
        changes["slices"] = args.slices
    if getattr(args, "light_buffer", None):
        changes["light_buffer"] = args.light_buffer
    if getattr(args, "spp", None):
        changes["spp"] = args.spp
    if changes:
        scene = scene.with_render(**changes)
    cam = {}
    if getattr(args, "width", None):
        cam["width"] = args.width
    if getattr(args, "height", None):
        cam["height"] = args.height
    if cam:
        scene = scene.with_camera(**cam)
    if changes or cam:   # the flags get the scene file's limits and memory estimate
        check_limits(scene, names=FLAG_NAMES)
    return scene


def cmd_render(args) -> int:
    out = Path(args.output)
    if out.suffix not in (".png", ".npy"):
        raise ValueError(f"--output: expected a .png or .npy file name, got {str(out)!r}")
    if args.max_error is None:
        for flag in ("verify", "max_ms", "device", "error_model"):
            if getattr(args, flag) not in (None, False):
                raise ValueError(f"--{flag.replace('_', '-')}: needs --max-error")
    if args.max_error is not None:
        result, dt, lines = render_budget(_load(args.scene, args, planned=False), args)
        backend = result.info["backend"]
    else:
        scene, lines = _load(args.scene, args), []
        t0 = time.perf_counter()
        # the backend that runs (warp -> warp-cpu or warp-cuda), named in the summary
        backend = resolve_backend(args.backend or default_backend(scene.render.method))
        result = render(scene, backend=backend, progress=not args.quiet)
        dt = time.perf_counter() - t0
    exposure = exposure_for(result.image) if args.exposure == "auto" else args.exposure
    if out.suffix == ".npy":
        save_npy(out, result.image)
    else:
        save_png(out, result.image, exposure=exposure)
    for line in lines:
        print(line)
    if not args.quiet:
        auto = " auto" if args.exposure == "auto" else ""
        print(f"{args.scene}: {result.info['method']} on {backend} in {dt:.2f} s "
              f"-> {out} (exposure{auto} {exposure:.4g}; modelled: "
              f"{result.features.describe()})")
    return 0


def cmd_scenes(args) -> int:
    print(f"{'SCENE':12s} {'METHOD':20s} {'VOLUME':14s} {'SIZE':9s} FILE")
    for name, path in builtin_scenes().items():
        sc = load_scene(path)
        cam = sc.camera
        print(f"{name:12s} {sc.render.method:20s} {sc.volume.source:14s} "
              f"{f'{cam.width}x{cam.height}':9s} {path}")
    return 0


def cmd_render_all(args) -> int:
    render_all(Path(args.output), backend=args.backend, size=args.size, slices=args.slices,
               progress=not args.quiet)
    return 0


def cmd_reference(args) -> int:
    scene = _load(args.scene, args)
    ref = reference_image(scene, method=args.method or "pathtrace", backend=args.backend,
                          spp=scene.render.spp)
    info = ref.info
    print(f"{scene.name}: {info.get('method')} reference, {info.get('spp')} spp, noise (rms std "
          f"error / mean) {info.get('rel_error', float('nan')):.3g}, cache {info.get('cache')} -> "
          f"{info.get('cache_path')}")
    return 0


class _Version(argparse.Action):
    """``--version``: the installed metadata, read only when asked for."""

    def __call__(self, parser, namespace, values, option_string=None):
        print(f"volgi {volgi.__version__}")
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="volgi",
        description="Real-time global volume illumination: half-angle slicing with volumetric "
                    "shadows and approximate multiple scattering, with ground truth to measure "
                    "every approximation against.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    p.add_argument("--version", action=_Version, nargs=0, help="print the version and exit")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    r = sub.add_parser("render", help="render one scene to .png or .npy",
                       description="Render SCENE (a built-in name or a .toml file) to an image. "
                                   ".npy files hold float32 (H, W, 3) linear radiance; .png files "
                                   "are sRGB-encoded after scaling by --exposure.")
    r.add_argument("scene", help="built-in scene name (see `volgi scenes`), a .toml scene file, "
                                 "or a volume file (" + "/".join(VOLUME_SUFFIXES) + ") with the "
                                 "default scene around it")
    r.add_argument("--method", choices=list(METHODS), help="lighting method (default: the scene's)")
    r.add_argument("--backend", choices=list(BACKENDS),
                   help="numpy/torch: CPU reference; torch-cuda: reference on a GPU; warp: Warp "
                        "kernels on CUDA if present else CPU (default: the fastest that runs the "
                        "method, warp; with --max-error, any backend of the device)")
    r.add_argument("--slices", type=_positive_int, help="slice count (default: the scene's)")
    r.add_argument("--light-buffer", type=_positive_int, help="light-buffer side in texels")
    r.add_argument("--spp", type=_positive_int, help="samples per pixel (pathtrace)")
    r.add_argument("--width", type=_positive_int, help="image width in pixels")
    r.add_argument("--height", type=_positive_int, help="image height in pixels")
    r.add_argument("--exposure", type=_exposure, default=1.0,
                   help="PNG exposure multiplier > 0 (default 1), or 'auto': the 99.5th "
                        "percentile of luminance maps to white, as the bench's images")
    add_set_arg(r)
    r.add_argument("-o", "--output", required=True, help="output file, .png or .npy")
    r.add_argument("-q", "--quiet", action="store_true", help="no progress bar or summary")
    add_budget_args(r, render_command=True)
    r.add_argument("--verify", action="store_true",
                   help="with --max-error: also trace pathtrace until its noise floor is a "
                        "quarter of the budget (at most 16384 spp: minutes at 256x256 on a CPU; "
                        "it says what it traces, then shows progress and the time left; cached "
                        "in ~/.cache/volgi or $VOLGI_CACHE) and print the real error")
    r.set_defaults(func=cmd_render)

    s = sub.add_parser("scenes", help="list the built-in scenes")
    s.set_defaults(func=cmd_scenes)

    a = sub.add_parser("render-all", help="render every built-in scene in every slicer mode")
    a.add_argument("-o", "--output", default="out/render", help="output folder")
    a.add_argument("--backend", default="numpy", choices=list(BACKENDS))
    a.add_argument("--size", type=_positive_int, default=None, help="image side (default: scene's)")
    a.add_argument("--slices", type=_positive_int, default=None)
    a.add_argument("-q", "--quiet", action="store_true")
    a.set_defaults(func=cmd_render_all)

    f = sub.add_parser("reference", help="compute and cache a ground-truth image of a scene",
                       description="Render SCENE's ground truth and keep it in the reference "
                                   "cache, where the bench and --verify find it; prints its "
                                   "samples per pixel and its noise (rms std error / mean).")
    f.add_argument("scene", help="built-in scene name, a .toml scene file or a volume file")
    f.add_argument("--method", choices=list(GROUND_TRUTH_METHODS), default="pathtrace",
                   help="pathtrace: the full transport (default); raymarch_single: exact "
                        "single scattering")
    f.add_argument("--backend", default="warp", choices=list(WARP_BACKENDS),
                   help="Warp device (default warp: CUDA if present, else CPU)")
    f.add_argument("--spp", type=_positive_int,
                   help="samples per pixel of pathtrace (default: the scene's render.spp)")
    f.add_argument("--width", type=_positive_int, help="image width in pixels (default: the "
                                                       "scene's)")
    f.add_argument("--height", type=_positive_int, help="image height in pixels (default: the "
                                                        "scene's)")
    add_set_arg(f)
    f.set_defaults(func=cmd_reference)

    pl = add_plan(sub)
    add_set_arg(pl)
    pl.set_defaults(func=lambda a: cmd_plan(a, _load(a.scene, a)))

    add_bench(sub)
    add_calibrate(sub)
    add_lesson(sub)
    add_explore(sub)
    return p


#: commands whose rooms start Warp themselves (the bench's timer and environment
#: record, the explorer's truth process): the registry's quiet probe goes first
WARP_COMMANDS = ("bench", "calibrate", "explore", "reference")


def _start_warp_quietly() -> None:
    """Start the ``warp`` family through the registry, which drops Warp's
    native no-CUDA-driver line (``volgi.native_output``); later starts are no-ops.
    ``render`` and ``plan`` reach the registry before any Warp call of their own."""
    try:
        family_runner("warp")
    except MethodError:           # no Warp: the command says so where it needs it
        pass


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if not getattr(args, "func", None):
            parser.print_help()
            return 2
        if args.command in WARP_COMMANDS:
            _start_warp_quietly()
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("volgi: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:          # `volgi scenes | head`: the reader left, nothing is wrong
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())   # no flush error at exit
        return 0
    except (ValueError, RuntimeError, OSError, FloatingPointError, ImportError) as e:
        if debug:
            raise
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        print(f"volgi: error: {msg}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
