"""Timing: the one harness of the bench and of the stand-alone bench scripts.

:func:`benchmark` makes warm-up calls (the first one's wall time is the
compile / first-call time), then timed calls, each measured by a clock:

- :class:`WallClock`: ``perf_counter`` around the call, the device
  synchronised before and after it (CPU backends: nothing to wait for);
- :class:`CudaEventClock`: CUDA events recorded on the stream around the call
  (Torch or Warp), so only the GPU's time between them counts; a CUDA graph's
  ``replay``/``launch`` is timed the same way.

:func:`time_render` is the bench's use of it (one warm-up, backend-synchronised
wall clock; the warm-up may be a different call, e.g. the same render at
another seed, whose result the bench keeps for its temporal-stability column),
:func:`timing_fields` the fields a row stores, and :class:`Clock` splits a
bench run's wall time into rendering and the bench's own overhead.
"""
from __future__ import annotations

import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any, Callable, Optional

import numpy as np

from gpu_warp.device import cuda_available, init_warp
from volgi.registry import BACKENDS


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


# --- device synchronisation ----------------------------------------------------
def _sync_torch_cuda() -> None:
    import torch
    torch.cuda.synchronize()


def _sync_warp_cuda() -> None:
    if cuda_available():
        init_warp().synchronize_device("cuda:0")


def backend_sync(backend: str) -> Optional[Callable[[], None]]:
    """The function that waits for ``backend``'s queued device work (None on a
    CPU backend or an unknown name: nothing to wait for)."""
    info = BACKENDS.get(backend)
    if info is None or info.device == "cpu":
        return None
    return _sync_torch_cuda if info.family == "cpu" else _sync_warp_cuda


def synchronize(backend: str) -> None:
    """Wait for queued device work of ``backend`` (no-op on CPU backends)."""
    sync = backend_sync(backend)
    if sync is not None:
        sync()


# --- clocks -----------------------------------------------------------------------
class WallClock:
    """``perf_counter`` around a call, ``sync`` (if any) called before and after.

    Parameters
    ----------
    sync : callable, optional
        Waits for queued device work (:func:`backend_sync`).
    """

    def __init__(self, sync: Optional[Callable[[], None]] = None):
        self.sync = sync

    def __call__(self, fn: Callable[[], Any]) -> tuple[Any, float]:
        """Call ``fn``; returns ``(result, seconds)``."""
        if self.sync is not None:
            self.sync()
        t = time.perf_counter()
        result = fn()
        if self.sync is not None:
            self.sync()
        return result, time.perf_counter() - t


class CudaEventClock:
    """CUDA events recorded before and after a call; the GPU time between them.

    The host does not wait before the call, only for the second event, so a
    call that only enqueues work (a graph replay) is timed by what the GPU
    does, without the launch gaps of a synchronised wall clock.

    Parameters
    ----------
    library : {"torch", "warp"}
        Whose events and stream: ``torch.cuda.Event`` on Torch's current
        stream, or ``wp.Event`` on Warp's stream of ``device``.
    device : str
        Warp device (``cuda:0``); Torch uses its current device.
    """

    def __init__(self, library: str = "torch", device: str = "cuda:0"):
        if library not in ("torch", "warp"):
            raise ValueError(f"library: expected torch or warp, got {library!r}")
        self.library = library
        self.device = device
        self.sync = _sync_torch_cuda if library == "torch" else self._sync_warp

    def _sync_warp(self) -> None:
        init_warp().synchronize_device(self.device)

    def __call__(self, fn: Callable[[], Any]) -> tuple[Any, float]:
        """Call ``fn`` between two events; returns ``(result, seconds)``."""
        if self.library == "torch":
            import torch
            e0, e1 = (torch.cuda.Event(enable_timing=True) for _ in range(2))
            e0.record()
            result = fn()
            e1.record()
            e1.synchronize()
            return result, e0.elapsed_time(e1) * 1e-3
        wp = init_warp()
        e0, e1 = (wp.Event(self.device, enable_timing=True) for _ in range(2))
        wp.record_event(e0)
        result = fn()
        wp.record_event(e1)
        wp.synchronize_event(e1)
        return result, wp.get_event_elapsed_time(e0, e1) * 1e-3


# --- the harness ------------------------------------------------------------------
@dataclass
class Timing:
    """What :func:`benchmark` measured.

    Attributes
    ----------
    result : Any
        The last call's result.
    first_result : Any
        The first warm-up call's result (None without warm-up).
    first_s : float or None
        Wall time of the first warm-up call (compile / first-call time; None
        without warm-up).
    times : list of float
        Seconds of each timed call, by the clock.
    own : list of float
        The callee's own timings (``seconds_of(result)``) where it reports them.
    """

    result: Any
    first_s: Optional[float]
    times: list = field(default_factory=list)
    first_result: Any = None
    own: list = field(default_factory=list)

    @property
    def median_s(self) -> float:
        return float(np.median(self.times))

    @property
    def median_ms(self) -> float:
        return 1e3 * self.median_s

    @property
    def times_ms(self) -> list[float]:
        return [1e3 * t for t in self.times]


def benchmark(fn: Callable[[], Any], repeat: int, *, warmup: int = 1,
              clock: Optional[Callable] = None, max_s: Optional[float] = None,
              seconds_of: Optional[Callable[[Any], Optional[float]]] = None,
              first: Optional[Callable[[], Any]] = None) -> Timing:
    """``warmup`` untimed calls, then ``repeat`` calls timed by ``clock``.

    Parameters
    ----------
    fn : callable
        Called with no arguments.
    repeat : int
        Timed calls (0: only the warm-up).
    warmup : int
        Calls before the timed ones; the first is timed on a wall clock
        synchronised like ``clock`` (``first_s``). The device is synchronised
        once more before the timed calls.
    clock : callable, optional
        ``clock(fn) -> (result, seconds)``: :class:`WallClock` (default, no
        synchronisation) or :class:`CudaEventClock`.
    max_s : float, optional
        Stop once the timed calls took this many seconds together (at least
        one is made): a call of seconds needs fewer repeats for a steady
        median than one of milliseconds.
    seconds_of : callable, optional
        The callee's own time from its result (collected in ``own``).
    first : callable, optional
        Made instead of ``fn`` for the first warm-up call (its result is
        ``first_result``): the same work on other inputs (it must compile what
        ``fn`` needs, or the first timed call pays for it).

    Returns
    -------
    Timing
    """
    clock = clock if clock is not None else WallClock()
    sync = getattr(clock, "sync", None)
    out = Timing(result=None, first_s=None)
    for i in range(max(int(warmup), 0)):
        if i == 0:
            out.result, out.first_s = WallClock(sync)(first or fn)
            out.first_result = out.result
        else:
            out.result = fn()
    if warmup > 0 and sync is not None:
        sync()
    for _ in range(max(int(repeat), 0)):
        out.result, secs = clock(fn)
        out.times.append(secs)
        s = seconds_of(out.result) if seconds_of is not None else None
        if s is not None:
            out.own.append(float(s))
        if max_s is not None and sum(out.times) >= max_s:
            break
    return out


def time_render(fn: Callable[[], Any], repeat: int, backend: str,
                seconds_of: Callable[[Any], Optional[float]] = lambda r: None,
                max_s: Optional[float] = None,
                first: Optional[Callable[[], Any]] = None) -> Timing:
    """The bench's timing of a render: one warm-up call (``first`` if given),
    then ``repeat`` timed calls, each on a wall clock synchronised on
    ``backend`` (:func:`benchmark`).

    Returns
    -------
    Timing
        ``result`` (the last call's), ``first_result`` (the warm-up's),
        ``first_s`` (the warm-up's wall time: compile / first call), ``times``
        (each timed call's wall time; the warm-up's alone when ``repeat`` is 0)
        and ``own`` (the method's own timings, ``seconds_of(result)``).
    """
    t = benchmark(fn, repeat, warmup=1, clock=WallClock(backend_sync(backend)), max_s=max_s,
                  seconds_of=seconds_of, first=first)
    if not t.times:
        t.times = [t.first_s]
    return t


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


def own_medians(infos: list[dict]) -> dict:
    """Median of every ``*_seconds`` part a method reports (``pathtrace_oidn``:
    ``pathtrace_seconds``, ``denoise_seconds``) over the timed calls."""
    keys = {k for info in infos for k, v in info.items()
            if k.endswith("_seconds") and isinstance(v, (int, float))}
    return {f"{k}_median": float(np.median([i[k] for i in infos if k in i])) for k in sorted(keys)}
