"""Timing: a warm-up call then timed calls with the device synchronised, the
fields a row stores from them, and the :class:`Clock` that splits a bench run's
wall time into rendering and the bench's own overhead.
"""
from __future__ import annotations

import threading
import time
from contextlib import contextmanager
from typing import Any, Callable, Optional

import numpy as np


class Clock:
    """Wall time split into rendering (``render``) and the bench's own buckets."""

    def __init__(self):
        self.t0 = time.perf_counter()
        self.buckets: dict[str, float] = {}
        self._lock = threading.Lock()

    @contextmanager
    def measure(self, bucket: str):
        t = time.perf_counter()
        try:
            yield
        finally:
            dt = time.perf_counter() - t
            with self._lock:
                self.buckets[bucket] = self.buckets.get(bucket, 0.0) + dt

    @property
    def total(self) -> float:
        return time.perf_counter() - self.t0

    def summary(self) -> dict:
        total = self.total
        render = self.buckets.get("render", 0.0)
        overhead = max(total - render, 0.0)
        return {"total_s": total, "render_s": render, "overhead_s": overhead,
                "overhead_pct": 100.0 * overhead / total if total > 0 else 0.0,
                "buckets": dict(self.buckets)}


def synchronize(backend: str) -> None:
    """Wait for queued device work of ``backend`` (no-op on CPU backends)."""
    if backend == "torch-cuda":
        import torch
        torch.cuda.synchronize()
    elif backend in ("warp-cuda", "warp"):
        from gpu_warp.device import cuda_available, init_warp
        if cuda_available():
            init_warp().synchronize_device("cuda:0")


def time_render(fn: Callable[[], Any], repeat: int, backend: str,
                seconds_of: Callable[[Any], Optional[float]] = lambda r: None,
                max_s: Optional[float] = None):
    """Warm-up call, then ``repeat`` timed calls, each synchronised on ``backend``.

    With ``max_s``, the timed calls stop once they have taken ``max_s`` seconds
    together (at least one is made): a render of seconds needs fewer repeats
    for a steady median than one of milliseconds, and the row says how many
    it got (``repeats``).

    Returns
    -------
    result : Any
        The last call's result.
    compile_s : float
        Wall time of the warm-up (compile / first-call time).
    times : list of float
        Wall time of each timed call (``perf_counter``).
    own : list of float
        The method's own timings (``seconds_of(result)``) where it reports them.
    """
    synchronize(backend)
    t = time.perf_counter()
    result = fn()
    synchronize(backend)
    compile_s = time.perf_counter() - t
    times, own = [], []
    for _ in range(max(int(repeat), 0)):
        synchronize(backend)
        t = time.perf_counter()
        result = fn()
        synchronize(backend)
        times.append(time.perf_counter() - t)
        s = seconds_of(result)
        if s is not None:
            own.append(float(s))
        if max_s is not None and sum(times) >= max_s:
            break
    if not times:  # repeat 0: the warm-up is all there is
        times = [compile_s]
    return result, compile_s, times, own


def timing_fields(compile_s, times, own) -> dict:
    t = np.asarray(times, dtype=np.float64)
    out = {"compile_s": float(compile_s), "time_median": float(np.median(t)),
           "time_min": float(t.min()), "time_max": float(t.max()),
           "time_std": float(t.std()), "repeats": int(t.size)}
    if own:
        out["method_seconds_median"] = float(np.median(own))
    return out


def info_seconds(result) -> Optional[float]:
    return seconds_from_info(getattr(result, "info", None) or {})


def seconds_from_info(info: dict) -> Optional[float]:
    """A method's own render time: ``info["seconds"]`` (a number or ``{"total": ...}``)
    or ``info["time_s"]``."""
    s = info.get("seconds", info.get("time_s"))
    if isinstance(s, dict):
        s = s.get("total")
    return float(s) if isinstance(s, (int, float)) else None
