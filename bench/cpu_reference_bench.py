"""The CPU reference's speed figure: 128^3 volume, 256x256 image, 256 slices.

Each (method, backend) runs in a fresh subprocess (this module with
``--child``) so that its peak resident memory (``ru_maxrss``) is its own: one
warm-up frame, then the median of ``--repeat`` frames (:func:`measure.timing.benchmark`
on a wall clock synchronised on the backend). Prints a table and writes
``bench/results/cpu_reference.json`` with the run's :func:`measure.environment.run_record`.

    python -m bench.cpu_reference_bench [--repeat 3] [--backends numpy torch]

On this project's 2-core CI machine, run it with OPENBLAS_CORETYPE and
OPENBLAS_L2_SIZE unset in the command alone (they slow a current NumPy).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import resource
import subprocess
import sys

from volgi.imageio import write_text_atomic
from volgi.registry import KNISS, light_buffer_methods
from volgi.render import render
from volgi.scene_io import load_scene
from volgi.scenes import scene_path
from volgi.transfer_functions import prepare_medium

from measure.environment import run_record
from measure.timing import WallClock, backend_sync, benchmark


def child(method: str, backend: str, repeat: int, res: int, px: int, slices: int) -> dict:
    """Time one (method, backend) in this process; its row of the table."""
    sc = load_scene(scene_path("cloud"))
    sc = dataclasses.replace(sc, volume=dataclasses.replace(sc.volume, resolution=(res, res, res)))
    sc = sc.with_camera(width=px, height=px).with_render(slices=slices, light_buffer=px, taps=8)
    med = prepare_medium(sc)
    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t = benchmark(lambda: render(sc, method, backend, medium=med), repeat, warmup=1,
                  clock=WallClock(backend_sync(backend)))
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return dict(method=method, backend=backend, warmup_s=t.first_s, median_s=t.median_s,
                min_s=min(t.times), max_s=max(t.times), peak_rss_mb=peak / 1024,
                rss_before_render_mb=base / 1024, volume=res, image=px, slices=slices,
                mean_radiance=float(t.result.image.mean()))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--backends", nargs="+", default=["numpy", "torch"])
    ap.add_argument("--methods", nargs="+", default=list(light_buffer_methods(KNISS)))
    ap.add_argument("--volume", type=int, default=128)
    ap.add_argument("--image", type=int, default=256)
    ap.add_argument("--slices", type=int, default=256)
    ap.add_argument("--out", default="bench/results/cpu_reference.json")
    ap.add_argument("--child", nargs=2, metavar=("METHOD", "BACKEND"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error(f"--repeat: expected at least 1 timed frame, got {args.repeat}")
    if args.child:
        print(json.dumps(child(*args.child, args.repeat, args.volume, args.image, args.slices)))
        return 0
    rows = []
    for backend in args.backends:
        for method in args.methods:
            out = subprocess.run([sys.executable, "-m", "bench.cpu_reference_bench",
                                  "--child", method, backend, "--repeat", str(args.repeat),
                                  "--volume", str(args.volume), "--image", str(args.image),
                                  "--slices", str(args.slices)],
                                 capture_output=True, text=True, check=True)
            row = json.loads(out.stdout.strip().splitlines()[-1])
            rows.append(row)
            print(f"{backend:8s} {method:10s} median {row['median_s']:.3f} s "
                  f"(min {row['min_s']:.3f}, max {row['max_s']:.3f}; warm-up {row['warmup_s']:.3f}) "
                  f"peak RSS {row['peak_rss_mb']:.0f} MB", flush=True)
    meta = run_record("bench.cpu_reference_bench", argv)
    write_text_atomic(args.out, json.dumps(dict(meta=meta, rows=rows), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
