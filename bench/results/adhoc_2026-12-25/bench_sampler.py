"""Where the bench's main thread spends its time, by sampling its stack.

``python bench/results/adhoc_2026-12-25/bench_sampler.py OUT.txt -- <volgi bench args>``
runs ``volgi bench`` (:mod:`bench.cli`) in this process while a thread reads the main thread's
stack every ``INTERVAL`` seconds (``sys._current_frames``). Python 3.12's
cProfile sees every thread at once, so it cannot split the main thread's own
work from the writer's and the metrics engine's; a sampler of one thread can.
Writes, per function of this project (``bench/``, ``measure/``, ``volgi/``,
``gpu_warp/``), the share of samples with it on the stack (inclusive) and the
share where it is the innermost project frame (own, with what it calls outside
the project), and the bench's own timing line.
"""
from __future__ import annotations

import collections
import sys
import threading
import time

from bench.cli import main as bench_main

INTERVAL = 0.002
OURS = ("/bench/", "/measure/", "/volgi/", "/gpu_warp/", "/volgi_cli/")


def _key(code) -> str:
    path = code.co_filename.split("/main/")[-1]
    return f"{path}:{code.co_firstlineno}({code.co_name})"


def sample(main_id: int, stop: threading.Event, incl: collections.Counter,
           own: collections.Counter, count: list) -> None:
    while not stop.is_set():
        frame = sys._current_frames().get(main_id)
        seen, inner = set(), None
        while frame is not None:
            code = frame.f_code
            if any(p in code.co_filename for p in OURS):
                k = _key(code)
                inner = inner or k
                if k not in seen:
                    seen.add(k)
                    incl[k] += 1
            frame = frame.f_back
        own[inner or "(outside the project)"] += 1
        count[0] += 1
        time.sleep(INTERVAL)


def main() -> int:
    out, args = sys.argv[1], sys.argv[sys.argv.index("--") + 1:]
    incl, own, count, stop = collections.Counter(), collections.Counter(), [0], threading.Event()
    t = threading.Thread(target=sample, args=(threading.main_thread().ident, stop, incl, own,
                                              count), daemon=True)
    t0 = time.perf_counter()
    t.start()
    try:
        rc = bench_main(["bench", *args])
    finally:
        stop.set()
        t.join()
    wall = time.perf_counter() - t0
    n = max(count[0], 1)
    lines = [f"wall {wall:.1f} s, {n} samples of the main thread every {INTERVAL * 1e3:g} ms",
             "", "inclusive (share of samples, seconds):"]
    lines += [f"  {100 * c / n:6.2f} % {wall * c / n:7.2f} s  {k}" for k, c in incl.most_common(60)]
    lines += ["", "own (innermost project frame):"]
    lines += [f"  {100 * c / n:6.2f} % {wall * c / n:7.2f} s  {k}" for k, c in own.most_common(40)]
    with open(out, "w") as f:
        f.write("\n".join(lines) + "\n")
    return rc


if __name__ == "__main__":
    sys.exit(main())
