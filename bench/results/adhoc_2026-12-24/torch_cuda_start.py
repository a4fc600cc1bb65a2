"""Where the torch-cuda metrics engine's first reference spends its seconds, and
whether that start can run beside the main thread (issue 26, bench overhead).

``python3 bench/results/adhoc_2026-12-24/torch_cuda_start.py``: in one process,
each step's wall time after the imports (the bench imports Torch with its
scorer): the CUDA context, a first elementwise kernel, a first conv2d,
``TorchReference.prepare`` and a first row at 256^2; then, in a fresh
process, the same start on a thread while the main thread counts Python loop
iterations: the share of its rate left to it (1.0: the start never held the GIL).
"""
import subprocess
import sys
import threading
import time

import numpy as np
import torch

from measure.metrics_torch import TorchReference   # the bench imports Torch with its scorer


def steps():
    t = time.perf_counter()
    out = []

    def mark(name):
        nonlocal t
        if torch.cuda.is_initialized():
            torch.cuda.synchronize()
        now = time.perf_counter()
        out.append((name, now - t))
        t = now

    torch.cuda.init()
    mark("torch.cuda.init")
    x = torch.ones(64, device="cuda") * 2.0
    mark("first elementwise kernel")
    w = torch.ones(1, 1, 7, 7, device="cuda", dtype=torch.float64)
    torch.nn.functional.conv2d(torch.ones(1, 1, 32, 32, device="cuda", dtype=torch.float64), w)
    mark("first conv2d (float64)")
    rng = np.random.default_rng(0)
    a = rng.random((256, 256, 3)).astype(np.float32)
    ref = TorchReference.prepare(a, 1.0, None, device="cuda")
    mark("TorchReference.prepare 256^2")
    ref.metrics((a * 1.01).astype(np.float32), prefix="ref_", shared={})
    mark("first row's metrics")
    ref.metrics((a * 1.02).astype(np.float32), prefix="ref_", shared={})
    mark("second row's metrics")
    del x
    return out


def beside():
    rate = []
    done = threading.Event()
    th = threading.Thread(target=lambda: (steps(), done.set()))
    t_base = time.perf_counter()
    n = 0
    while time.perf_counter() - t_base < 0.5:
        n += 1
    base = n / 0.5
    t0 = time.perf_counter()
    th.start()
    while not done.is_set():
        n, t = 0, time.perf_counter()
        while time.perf_counter() - t < 0.05:
            n += 1
        rate.append(n / (time.perf_counter() - t))
    th.join()
    print(f"start on a thread: {time.perf_counter() - t0:.2f} s; main thread kept "
          f"{sum(rate) / len(rate) / base:.2f} of its loop rate")


if __name__ == "__main__":
    if sys.argv[1:] == ["beside"]:
        beside()
    else:
        for name, s in steps():
            print(f"{name:32s} {s * 1e3:9.1f} ms")
        sys.stdout.flush()
        subprocess.run([sys.executable, __file__, "beside"], check=False)
