"""Where the bench's main thread spends its time, by sampling its stack.

``python -m bench.main_sampler --bench-args "cloud sphere --backends warp-cuda
--peers none --no-plots --no-progress --out DIR2" [--out DIR]`` runs ``volgi
bench`` (:mod:`bench.cli`) in this process while a thread reads the main
thread's stack every :data:`INTERVAL` seconds (``sys._current_frames``).
Python 3.12's cProfile sees every thread at once, so it cannot split the main
thread's own work from the writer's and the metrics engine's; a sampler of one
thread can. Rows: the run's wall time, then per function of this project
(:data:`OURS`) its share of the samples with it on the stack (``inclusive``)
and as the innermost project frame (``own``, with what it calls outside the
project).
"""
from __future__ import annotations

import collections
import shlex
import sys
import threading
import time

from .cli import main as bench_main
from .study import Case, Study, main

INTERVAL = 0.002
OURS = ("/bench/", "/measure/", "/volgi/", "/gpu_warp/", "/volgi_cli/")
TOP = {"inclusive": 60, "own": 40}


def _key(code) -> str:
    return f"{code.co_filename.split('/main/')[-1]}:{code.co_firstlineno}({code.co_name})"


def sample(main_id: int, stop: threading.Event, incl: collections.Counter,
           own: collections.Counter, count: list) -> None:
    while not stop.is_set():
        frame = sys._current_frames().get(main_id)
        seen, inner = set(), None
        while frame is not None:
            if any(p in frame.f_code.co_filename for p in OURS):
                k = _key(frame.f_code)
                inner = inner or k
                if k not in seen:
                    seen.add(k)
                    incl[k] += 1
            frame = frame.f_back
        own[inner or "(outside the project)"] += 1
        count[0] += 1
        time.sleep(INTERVAL)


class MainSampler(Study):
    name = "main_sampler"
    summary = __doc__.splitlines()[0]
    default_out = "out/main_sampler"

    def add_arguments(self, p):
        p.add_argument("--bench-args", default="sphere --backends warp-cpu --peers none "
                       "--no-plots --no-progress --out out/main_sampler_bench",
                       help="the volgi bench arguments, one string")

    def cases(self, args):
        return [Case("bench", {"args": shlex.split(args.bench_args)})]

    def run(self, case, args):
        counts = {"inclusive": collections.Counter(), "own": collections.Counter()}
        n, stop = [0], threading.Event()
        t = threading.Thread(target=sample, daemon=True,
                             args=(threading.main_thread().ident, stop, counts["inclusive"],
                                   counts["own"], n))
        t0 = time.perf_counter()
        t.start()
        try:
            rc = bench_main(["bench", *case.params["args"]])
        finally:
            stop.set()
            t.join()
        wall, total = time.perf_counter() - t0, max(n[0], 1)
        rows = [{"kind": "run", "wall_s": wall, "samples": n[0], "interval_s": INTERVAL,
                 "exit": rc}]
        for kind, c in counts.items():
            rows += [{"kind": kind, "function": k, "share": v / total, "seconds": wall * v / total}
                     for k, v in c.most_common(TOP[kind])]
        return rows

    def report(self, rows, args):
        for r in rows:
            if r["kind"] == "run":
                print(f"wall {r['wall_s']:.1f} s, {r['samples']} samples of the main thread "
                      f"every {1e3 * r['interval_s']:g} ms")
            else:
                print(f"  {r['kind']:9s} {100 * r['share']:6.2f} % {r['seconds']:7.2f} s  "
                      f"{r['function']}")


STUDY = MainSampler()

if __name__ == "__main__":
    raise SystemExit(main(STUDY))
