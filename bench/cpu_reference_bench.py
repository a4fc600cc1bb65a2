"""The CPU reference's speed figure: 128^3 volume, 256x256 image, 256 slices.

Each (method, backend) runs in a fresh subprocess so that its peak resident
memory (``ru_maxrss``) is its own: one warm-up frame, then the median of
``--repeat`` frames. Prints a table and writes ``bench/results/cpu_reference.json``.

    python -m bench.cpu_reference_bench [--repeat 3] [--backends numpy torch]

On this project's 2-core CI machine, run it with OPENBLAS_CORETYPE and
OPENBLAS_L2_SIZE unset in the command alone (they slow a current NumPy).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time

CHILD = r"""
import json, resource, statistics, sys, time
from volgi.scene_io import load_scene
from volgi.scenes import scene_path
from volgi.render import render
from volgi.transfer_functions import prepare_medium
method, backend, repeat, res, px, slices = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5]), int(sys.argv[6])
import dataclasses
sc = load_scene(scene_path("cloud"))
sc = dataclasses.replace(sc, volume=dataclasses.replace(sc.volume, resolution=(res, res, res)))
sc = sc.with_camera(width=px, height=px).with_render(slices=slices, light_buffer=px, taps=8)
med = prepare_medium(sc)
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t0 = time.perf_counter(); r = render(sc, method, backend, medium=med); warm = time.perf_counter() - t0
ts = []
for _ in range(repeat):
    t0 = time.perf_counter(); r = render(sc, method, backend, medium=med); ts.append(time.perf_counter() - t0)
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps(dict(method=method, backend=backend, warmup_s=warm, median_s=statistics.median(ts),
                      min_s=min(ts), max_s=max(ts), peak_rss_mb=peak / 1024, rss_before_render_mb=base / 1024,
                      volume=res, image=px, slices=slices, mean_radiance=float(r.image.mean()))))
"""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--backends", nargs="+", default=["numpy", "torch"])
    ap.add_argument("--methods", nargs="+", default=["shadowed", "multiple"])
    ap.add_argument("--volume", type=int, default=128)
    ap.add_argument("--image", type=int, default=256)
    ap.add_argument("--slices", type=int, default=256)
    ap.add_argument("--out", default="bench/results/cpu_reference.json")
    args = ap.parse_args(argv)
    rows = []
    for backend in args.backends:
        for method in args.methods:
            out = subprocess.run([sys.executable, "-c", CHILD, method, backend, str(args.repeat),
                                  str(args.volume), str(args.image), str(args.slices)],
                                 capture_output=True, text=True, check=True)
            row = json.loads(out.stdout.strip().splitlines()[-1])
            rows.append(row)
            print(f"{backend:8s} {method:10s} median {row['median_s']:.3f} s "
                  f"(min {row['min_s']:.3f}, max {row['max_s']:.3f}; warm-up {row['warmup_s']:.3f}) "
                  f"peak RSS {row['peak_rss_mb']:.0f} MB", flush=True)
    import numpy
    meta = dict(machine=platform.processor() or platform.machine(), cores=os.cpu_count(),
                python=platform.python_version(), numpy=numpy.__version__,
                openblas_coretype=os.environ.get("OPENBLAS_CORETYPE"),
                command=" ".join(["python -m bench.cpu_reference_bench"] + (argv or sys.argv[1:])),
                date=time.strftime("%Y-%m-%d"))
    from volgi.imageio import write_text_atomic
    write_text_atomic(args.out, json.dumps(dict(meta=meta, rows=rows), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
