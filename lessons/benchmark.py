"""The benchmark step of a lesson: your version, the reference and Warp, timed alike.

Every lesson whose exercise is a kernel or a loop ends with one: the same
render (or the same light sweep) with the student's functions in the
reference's place, with the reference's own, and on Warp (its CPU device
here, CUDA where there is one), each timed by the bench's one harness
(:func:`measure.timing.benchmark`: a warm-up call that pays for compiling,
then timed calls, the device synchronised around each). A student's NumPy stage
is expected to be about as fast as the reference's; Warp shows what a kernel
buys.
"""
from __future__ import annotations

from typing import Callable, Optional

from measure.timing import WallClock, backend_sync, benchmark
from gpu_warp.device import available_warp_devices
from volgi.render import render

from .plumbing import student_stages


def _warp_backend(device: str) -> str:
    return "warp-cuda" if device.startswith("cuda") else "warp-cpu"


def time_calls(calls: dict, repeat: int = 3, max_s: Optional[float] = 20.0) -> dict:
    """Label -> ``(call, backend)``; returns label -> :class:`measure.timing.Timing`.

    ``backend`` names what to synchronise around each call (``numpy``: nothing).
    """
    out = {}
    for label, (fn, backend) in calls.items():
        out[label] = benchmark(fn, repeat, warmup=1, clock=WallClock(backend_sync(backend)),
                               max_s=max_s)
    return out


def render_calls(scene, medium, method: str, stages: dict,
                 warp: bool = True) -> dict[str, tuple[Callable, str]]:
    """Yours (NumPy, your stages in the renderer), the reference (NumPy) and
    Warp on each of its devices, rendering ``method`` of ``scene``."""
    def yours():
        with student_stages(**stages):
            return render(scene, method, "numpy", medium=medium)
    calls = {"yours (NumPy)": (yours, "numpy"),
             "reference (NumPy)": (lambda: render(scene, method, "numpy", medium=medium),
                                   "numpy")}
    for device in available_warp_devices() if warp else ():
        backend = _warp_backend(device)
        calls[f"Warp ({device})"] = ((lambda b=backend: render(scene, method, b, medium=medium)),
                                     backend)
    return calls


def time_renders(scene, medium, method: str, stages: dict, repeat: int = 3,
                 warp: bool = True) -> dict:
    """:func:`time_calls` of :func:`render_calls`."""
    return time_calls(render_calls(scene, medium, method, stages, warp), repeat)


def report(timings: dict, what: str) -> str:
    """One line per entry: median milliseconds, the first call's (compile), ratio to yours."""
    first = next(iter(timings.values())).median_s
    lines = [f"{what}: median of the timed calls (first call, which compiles, apart)"]
    for label, t in timings.items():
        ratio = first / t.median_s if t.median_s > 0 else float("inf")
        lines.append(f"  {label:24s} {t.median_ms:10.2f} ms   first {1e3 * (t.first_s or 0):9.1f}"
                     f" ms   {ratio:6.2f}x yours")
    return "\n".join(lines)


def figure(timings: dict, what: str):
    """A horizontal bar chart of the medians (a matplotlib figure)."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 1.1 + 0.45 * len(timings)))
    labels = list(timings)
    ax.barh(labels, [t.median_ms for t in timings.values()], color="tab:blue")
    for y, t in enumerate(timings.values()):
        ax.text(t.median_ms, y, f" {t.median_ms:.1f} ms", va="center", fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("ms per frame, median of the timed calls")
    ax.set_title(what, fontsize=8, wrap=True)
    return fig
