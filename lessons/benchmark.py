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

import numpy as np

from measure.timing import WallClock, backend_sync, benchmark
from gpu_warp.device import available_warp_devices, init_warp
from gpu_warp.sampling import trilinear as _warp_trilinear
from volgi.registry import METHODS
from volgi.render import resident_renderer

from .plumbing import student_stages


wp = init_warp()


@wp.kernel
def _sample_points(vol: wp.array3d(dtype=float), g: wp.array(dtype=wp.vec3),
                   out: wp.array(dtype=float)):
    """One thread per point: the renderer's own trilinear sampler (lesson 2's Warp twin)."""
    i = wp.tid()
    p = g[i]
    out[i] = _warp_trilinear(vol, p[0], p[1], p[2])


def trilinear_calls(trilinear: Callable, reference: Callable, grid, box_min, box_max, points,
                    warp: bool = True) -> dict[str, tuple[Callable, str]]:
    """Lesson 2's sampler on ``points`` (N, 3): yours and the reference's in NumPy,
    and the renderer's Warp function in a one-thread-per-point kernel (float32;
    its grid coordinates are made once, outside the timed call)."""
    calls = {"yours (NumPy)": (lambda: trilinear(grid, box_min, box_max, points), "numpy"),
             "reference (NumPy)": (lambda: reference(grid, box_min, box_max, points), "numpy")}
    lo = np.asarray(box_min, np.float64)
    vox = (np.asarray(box_max, np.float64) - lo) / np.array(grid.shape[::-1])
    g = ((np.asarray(points, np.float64) - lo) / vox - 0.5).astype(np.float32)
    for device in available_warp_devices() if warp else ():
        vol = wp.array(np.ascontiguousarray(grid, np.float32), dtype=float, device=device)
        gw = wp.array(g, dtype=wp.vec3, device=device)
        out = wp.empty(len(g), dtype=float, device=device)
        calls[f"Warp ({device})"] = ((lambda vol=vol, gw=gw, out=out, d=device: wp.launch(
            _sample_points, dim=len(g), inputs=[vol, gw, out], device=d)), _warp_backend(device))
    return calls


def _warp_backend(device: str) -> str:
    return "warp-cuda" if device.startswith("cuda") else "warp-cpu"


def time_calls(calls: dict, repeat: int = 3, max_s: Optional[float] = 10.0) -> dict:
    """Label -> ``(call, backend)``; returns label -> :class:`measure.timing.Timing`.

    ``backend`` names what to synchronise around each call (``numpy``: nothing).
    Timed calls stop once they took ``max_s`` together (at least one is made):
    a frame of seconds needs fewer repeats for a steady median.
    """
    out = {}
    for label, (fn, backend) in calls.items():
        out[label] = benchmark(fn, repeat, warmup=1, clock=WallClock(backend_sync(backend)),
                               max_s=max_s)
    return out


def render_calls(scene, medium, method: str, stages: dict,
                 warp: bool = True) -> dict[str, tuple[Callable, str]]:
    """Yours (NumPy, your stages in the renderer), the reference (NumPy) and
    Warp on each of its devices, rendering ``method`` of ``scene``: frames of
    the medium's resident scene, each of a new light where the method keeps
    its light between frames (as the bench times them; yours then runs your
    stages every call)."""
    fresh = METHODS[method].light_state

    def frame(backend):
        rd = resident_renderer(scene, medium, backend)
        if fresh:
            rd.forget_light()
        return rd.render(method)

    def yours():
        with student_stages(**stages):
            return frame("numpy")
    calls = {"yours (NumPy)": (yours, "numpy"),
             "reference (NumPy)": (lambda: frame("numpy"), "numpy")}
    for device in available_warp_devices() if warp else ():
        backend = _warp_backend(device)
        calls[f"Warp ({device})"] = ((lambda b=backend: frame(b)), backend)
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
    ax.set_xlabel("ms per call, median of the timed calls")
    ax.set_title(what, fontsize=8, wrap=True)
    return fig
