"""Lesson 10 checker: the light pass as a Warp kernel.

Expected values: the reference's own light buffer after every slice
(``cpu_reference``, traced through :func:`volgi.render.render`), for the
frame the student's kernel is given. The tolerance is derived as in
FlashAttention's tests: the float32 reference's distance from the same
reference run in float64, times four (the student's float32 kernel and the
float32 reference each sit about that far from the truth), and at least a few
float32 roundings per slice.

The kernel runs on Warp's CPU device here (and on ``cuda:0`` where there is
one); the host loop is checked for ping-pong: a launch whose source and
destination are the same array fails.
"""
from __future__ import annotations

import numpy as np

from measure.timing import WallClock, backend_sync, benchmark
import cpu_reference.backend as _backend
import cpu_reference.frame as _frame_setup
import cpu_reference.light_buffer as _light_buffer
import gpu_warp.device as _device
from volgi.features import plan_features
from volgi.render import render

from .checking import EPS32, Passed, Tolerance, call, compare, require
from .scenes import blob

wp = _device.init_warp()

__all__ = ["CHECKS", "check_light_kernel", "LightPassInputs", "light_pass_inputs", "run_sweep",
           "time_light_pass"]


class LightPassInputs:
    """What one frame's light pass needs, as Warp arrays on ``device``.

    ``sigma``: ``(nz, ny, nx)`` float32 extinction; ``g0``, ``gs``: ``(Q,)`` vec3
    (x, y, z) grid coordinates of each texel's light ray at ``s = 0`` and their
    change per unit ``s``; ``s_range``: ``(Q,)`` vec2d, the slice offsets where
    the ray is inside the box; ``s``: ``(N,)`` float64 slice offsets; ``ds``:
    the light's path through one slice; ``Q`` texels of a ``res x res`` buffer.
    """

    def __init__(self, scene, medium, device: str = "cpu"):
        B = _backend.get_backend("numpy")
        features = plan_features(scene, "shadowed", medium)
        F = _frame_setup.setup_frame(B, scene, medium, features, scene.render.slices)
        X = F.texels
        self.device = device
        self.res = F.light.res_u
        self.Q = F.light.res_u * F.light.res_v
        self.s = np.asarray(F.slicing.s, np.float64)
        self.ds = float(F.slicing.ds_light)
        self.sigma = wp.array(np.ascontiguousarray(medium.sigma_t, np.float32), dtype=float,
                              device=device)
        self.g0 = wp.array(np.stack([np.asarray(a, np.float32) for a in X.g0], 1), dtype=wp.vec3,
                           device=device)
        self.gs = wp.array(np.stack([np.asarray(a, np.float32) for a in X.gs], 1), dtype=wp.vec3,
                           device=device)
        self.s_range = wp.array(np.stack([np.asarray(X.s_lo), np.asarray(X.s_hi)], 1),
                                dtype=wp.vec2d, device=device)

    def buffers(self):
        """Two light buffers: the first all ones (the light reaching slice 0), the
        second NaN (garbage a correct loop never reads)."""
        return (wp.array(np.ones(self.Q, np.float32), dtype=float, device=self.device),
                wp.array(np.full(self.Q, np.nan, np.float32), dtype=float, device=self.device))


def light_pass_inputs(scene, medium, device: str = "cpu") -> LightPassInputs:
    return LightPassInputs(scene, medium, device)


def run_sweep(light_pass_kernel, light_sweep, inputs: LightPassInputs):
    """Run the student's host loop with a ``launch(i, src, dst)`` of the student's
    kernel; returns ``(per-slice buffers, problems)``."""
    recorded, problems, last = {}, [], {}

    def launch(i, src, dst):
        if src.ptr == dst.ptr:
            problems.append(f"launch({i}) reads the buffer it writes")
        elif i > 0 and last.get("dst") not in (None, src.ptr):
            problems.append(f"launch({i}) reads a buffer that launch({i - 1}) did not write: "
                            "the light of slice i - 1 is lost")
        last["dst"] = dst.ptr
        wp.launch(light_pass_kernel, dim=inputs.Q,
                  inputs=[inputs.sigma, inputs.g0, inputs.gs, inputs.s_range,
                          wp.float64(inputs.s[i]), float(inputs.ds), src, dst],
                  device=inputs.device)

    def record(i, buffer):
        recorded[int(i)] = buffer.numpy().copy()

    light_sweep(launch, len(inputs.s), inputs.buffers(), record)
    return recorded, problems


def _reference_buffers(scene, medium, precision: str):
    res = render(scene, "shadowed", "numpy", medium=medium, trace={"light_buffer"},
                 precision=precision)
    return [np.asarray(D, np.float64).reshape(-1) for D in res.trace["light_buffer"]]


def _kernel_hint(got_slices, want_slices, i):
    """The hint for slice ``i``'s light: whole-buffer mistakes first (the
    starter's copy, the source buffer recorded), then the failing texel's."""
    before = [np.ones_like(want_slices[0])] + list(want_slices[:-1])

    def same(a, b):
        return bool(np.allclose(a, b, rtol=1e-5, atol=1e-7))
    if all(np.all(np.asarray(got_slices[k]) == 1.0) for k in got_slices) and \
            not same(want_slices[-1], before[0]):
        whole = ("your kernel lets all the light through unchanged (the starter's copy of src "
                 "into dst): attenuate it by the opacity of the slice where the texel's ray "
                 "crosses it")
    elif same(got_slices[i], before[i]) and not same(want_slices[i], before[i]):
        whole = ("what you recorded for slice i is the light before slice i: record the buffer "
                 "the launch wrote (its dst), before you swap")
    else:
        whole = None

    def hint(idx, got, want):
        if whole:
            return whole
        q = idx[0]
        if not np.isfinite(got):
            return ("dst holds garbage where the kernel did not write it: every texel of dst "
                    "must be written (outside the medium, with src's light)")
        if np.isclose(got, before[i][q], rtol=1e-6) and not np.isclose(want, before[i][q],
                                                                        rtol=1e-6):
            return ("this texel's light did not change, though slice i holds medium there: is "
                    "the test of s_i against the texel's s_range right, and is the kernel "
                    "sampling sigma where the texel's ray crosses slice i (g0 + s_i gs)?")
        return ("check the slice's opacity (lesson 1's, gpu_warp.transfer.opacity, of sigma_t and "
                "ds) and where the texel's ray crosses slice i (g0 + s_i gs, in x, y, z order)")
    return hint


def check_light_kernel(light_pass_kernel, light_sweep, devices=None) -> Passed:
    """Your kernel and host loop against the reference's light buffer after every
    slice, on the blob lit from behind the viewer and facing it, on Warp's CPU
    device (and CUDA when present)."""
    worst = 0.0
    for device in devices or _device.available_warp_devices():
        for side, direction in (("light behind the viewer", (0.6, -0.7, -0.2)),
                                ("light facing the viewer", (-0.3, 0.2, 1.0))):
            scene, medium = blob("shadowed", direction=direction, slices=24, pixels=16)
            inputs = light_pass_inputs(scene, medium, device)
            case = f"blob, {side}, {len(inputs.s)} slices, {inputs.res}^2 texels, on {device}"
            got, problems = call("light_kernel", case, run_sweep, light_pass_kernel, light_sweep,
                                 inputs)
            require("light_kernel", case, not problems, problems[0] if problems else "",
                    hint="write into the other buffer, then swap: on a GPU a kernel that reads "
                    "what it writes races, and the next launch reads what this one wrote")
            require("light_kernel", case, sorted(got) == list(range(len(inputs.s))),
                    f"recorded slices {sorted(got)}, expected every slice once",
                    hint="record(i, dst) after each launch")
            want32 = _reference_buffers(scene, medium, "float32")
            want64 = _reference_buffers(scene, medium, "float64")
            gap = max(float(np.max(np.abs(a - b))) for a, b in zip(want32, want64))
            for i in range(len(inputs.s)):
                tol = Tolerance(atol=max(4 * gap, 4 * (i + 2) * EPS32),
                                why="4x the float32 reference's distance from float64")
                comp = compare("light_kernel", f"{case}: light after slice {i}", "D", got[i],
                               want32[i], tol, axes=("texel",),
                               hint=_kernel_hint(got, want32, i))
                worst = max(worst, comp.largest)
    return Passed("light_kernel", f"your kernel's light buffers match the reference after every "
                  f"slice to within {worst:.2g} (float32 reference's own gap from float64 "
                  f"{gap:.2g}), ping-pong kept", worst)


def time_light_pass(light_pass_kernel, light_sweep, scene, medium, device: str,
                    repeat: int = 3) -> float:
    """Median seconds of one frame's light passes on ``device``, by the bench's
    harness (a warm-up that compiles the kernel, the device synchronised
    around each timed call)."""
    inputs = light_pass_inputs(scene, medium, device)

    def sweep():
        light_sweep(lambda i, src, dst: wp.launch(
            light_pass_kernel, dim=inputs.Q, inputs=[inputs.sigma, inputs.g0, inputs.gs,
                                                     inputs.s_range, wp.float64(inputs.s[i]),
                                                     float(inputs.ds), src, dst],
            device=device), len(inputs.s), inputs.buffers(), lambda i, b: None)
    sync = backend_sync("warp-cuda" if device.startswith("cuda") else "warp-cpu")
    return benchmark(sweep, repeat, clock=WallClock(sync)).median_s


def time_numpy_light_pass(scene, medium, repeat: int = 3) -> float:
    """Median seconds of the same frame's light passes in the NumPy reference."""
    B = _backend.get_backend("numpy")
    features = plan_features(scene, "shadowed", medium)
    F = _frame_setup.setup_frame(B, scene, medium, features, scene.render.slices)

    def sweep():
        light = _light_buffer.LightState(np.ones((F.light.res_u * F.light.res_v, 1), np.float32),
                                         None)
        for i in range(scene.render.slices):
            light = _light_buffer.draw_slice_light_view(B, F, i, light, scene)
    return benchmark(sweep, repeat).median_s


CHECKS = ((check_light_kernel, ("light_pass_kernel", "light_sweep")),)
