"""The CPU reference's speed figure: 128^3 volume, 256x256 image, 256 slices.

Each (method, backend) case runs in a fresh subprocess (:func:`child`) so that
its peak resident memory (``ru_maxrss``) is its own: one warm-up frame, then
the median of ``--repeat`` frames (:func:`measure.timing.benchmark` on a wall
clock synchronised on the backend). A study of :mod:`bench.study`: prints a
table and writes ``DIR/cpu_reference.json`` (and ``.csv``) with the run's
environment record.

    python -m bench.cpu_reference_bench [--repeat 3] [--backends numpy torch] [--out DIR]

On this project's 2-core CI machine, run it with OPENBLAS_CORETYPE and
OPENBLAS_L2_SIZE unset in the command alone (they slow a current NumPy).
"""
from __future__ import annotations

import dataclasses
import json
import resource
import subprocess
import sys

from measure.timing import WallClock, backend_sync, benchmark
from volgi.registry import KNISS, light_buffer_methods
from volgi.render import render
from volgi.scene_io import load_scene
from volgi.scenes import scene_path
from volgi.transfer_functions import prepare_medium

from .study import Case, Study, main

#: what the child process runs: this module's :func:`child_main` (own room)
CHILD = "from bench.cpu_reference_bench import child_main; child_main()"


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


def child_main() -> None:
    """The subprocess: ``sys.argv[1:]`` is one case's JSON; prints its row as JSON
    (importing this module imported :mod:`measure`, which wires the backends)."""
    print(json.dumps(child(**json.loads(sys.argv[1]))))


class CpuReference(Study):
    name = "cpu_reference"
    summary = __doc__.splitlines()[0]
    default_out = "bench/results"

    def add_arguments(self, p):
        p.add_argument("--repeat", type=int, default=3)
        p.add_argument("--backends", nargs="+", default=["numpy", "torch"])
        p.add_argument("--methods", nargs="+", default=list(light_buffer_methods(KNISS)))
        p.add_argument("--volume", type=int, default=128)
        p.add_argument("--image", type=int, default=256)
        p.add_argument("--slices", type=int, default=256)

    def cases(self, args):
        if args.repeat < 1:
            raise ValueError(f"--repeat: expected at least 1 timed frame, got {args.repeat}")
        return [Case(f"{m}/{b}", {"method": m, "backend": b})
                for b in args.backends for m in args.methods]

    def run(self, case, args):
        request = dict(case.params, repeat=args.repeat, res=args.volume, px=args.image,
                       slices=args.slices)
        out = subprocess.run([sys.executable, "-c", CHILD, json.dumps(request)],
                             capture_output=True, text=True, check=True)
        row = json.loads(out.stdout.strip().splitlines()[-1])
        print(f"{row['backend']:8s} {row['method']:10s} median {row['median_s']:.3f} s "
              f"(min {row['min_s']:.3f}, max {row['max_s']:.3f}; warm-up {row['warmup_s']:.3f}) "
              f"peak RSS {row['peak_rss_mb']:.0f} MB", flush=True)
        return [row]


STUDY = CpuReference()

if __name__ == "__main__":
    sys.exit(main(STUDY))
