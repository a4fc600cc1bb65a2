"""Lesson 10's checker on Warp's CPU device: the worked kernel and another
correct one (a branch-free form) pass; the plausible wrong kernels and host
loops kept here fail (linear opacity, a kernel that skips texels, the axes
swapped, one buffer for both, a loop that never swaps)."""
from __future__ import annotations

import pytest

from gpu_warp.sampling import trilinear
from gpu_warp.transfer import opacity
from lessons import lesson10_warp as L
from lessons.checking import CheckFailed
from lessons.course import load_functions
from tests.lesson_solutions import solutions_dir

wp = L.wp
S, _ = load_functions(10, solutions_dir(10))
CPU = ["cpu"]


@wp.kernel
def branch_free(sigma: wp.array3d(dtype=float), g0: wp.array(dtype=wp.vec3),
                gs: wp.array(dtype=wp.vec3), s_range: wp.array(dtype=wp.vec2d), s_i: wp.float64,
                ds: float, src: wp.array(dtype=float), dst: wp.array(dtype=float)):
    """Correct too: no in-box test (trilinear is 0 outside the box, so the light passes)."""
    q = wp.tid()
    g = g0[q] + float(s_i) * gs[q]
    dst[q] = src[q] - src[q] * opacity(trilinear(sigma, g[0], g[1], g[2]), ds)


@wp.kernel
def linear_opacity(sigma: wp.array3d(dtype=float), g0: wp.array(dtype=wp.vec3),
                   gs: wp.array(dtype=wp.vec3), s_range: wp.array(dtype=wp.vec2d), s_i: wp.float64,
                   ds: float, src: wp.array(dtype=float), dst: wp.array(dtype=float)):
    q = wp.tid()
    g = g0[q] + float(s_i) * gs[q]
    dst[q] = src[q] * (1.0 - trilinear(sigma, g[0], g[1], g[2]) * ds)


@wp.kernel
def skips_outside(sigma: wp.array3d(dtype=float), g0: wp.array(dtype=wp.vec3),
                  gs: wp.array(dtype=wp.vec3), s_range: wp.array(dtype=wp.vec2d), s_i: wp.float64,
                  ds: float, src: wp.array(dtype=float), dst: wp.array(dtype=float)):
    q = wp.tid()
    r = s_range[q]
    if r[0] <= s_i and s_i <= r[1]:
        g = g0[q] + float(s_i) * gs[q]
        dst[q] = src[q] * (1.0 - opacity(trilinear(sigma, g[0], g[1], g[2]), ds))


@wp.kernel
def axes_swapped(sigma: wp.array3d(dtype=float), g0: wp.array(dtype=wp.vec3),
                 gs: wp.array(dtype=wp.vec3), s_range: wp.array(dtype=wp.vec2d), s_i: wp.float64,
                 ds: float, src: wp.array(dtype=float), dst: wp.array(dtype=float)):
    q = wp.tid()
    g = g0[q] + float(s_i) * gs[q]
    dst[q] = src[q] * (1.0 - opacity(trilinear(sigma, g[2], g[1], g[0]), ds))


def _one_buffer(launch, n, buffers, record):
    for i in range(n):
        launch(i, buffers[0], buffers[0])
        record(i, buffers[0])


def _no_swap(launch, n, buffers, record):
    for i in range(n):
        launch(i, buffers[0], buffers[1])
        record(i, buffers[1])


def test_worked_and_branch_free_kernels_pass():
    L.check_light_kernel(S["light_pass_kernel"], S["light_sweep"], devices=CPU)
    L.check_light_kernel(branch_free, S["light_sweep"], devices=CPU)


@pytest.mark.parametrize("kernel, hint", [(linear_opacity, "opacity"), (skips_outside, "garbage"),
                                          (axes_swapped, "x, y, z")],
                         ids=["linear opacity", "texels outside left unwritten", "axes swapped"])
def test_wrong_kernels_fail(kernel, hint):
    with pytest.raises(CheckFailed, match=hint):
        L.check_light_kernel(kernel, S["light_sweep"], devices=CPU)


@pytest.mark.parametrize("sweep, hint", [(_one_buffer, "reads the buffer it writes"),
                                         (_no_swap, "did not write")], ids=["one buffer", "no swap"])
def test_wrong_host_loops_fail(sweep, hint):
    with pytest.raises(CheckFailed, match=hint):
        L.check_light_kernel(S["light_pass_kernel"], sweep, devices=CPU)


def _records_the_source(launch, n, buffers, record):
    src, dst = buffers
    for i in range(n):
        launch(i, src, dst)
        record(i, src)
        src, dst = dst, src


def test_recording_the_source_buffer_says_so():
    """The issue's case: the old hint blamed the (x, y, z) order."""
    with pytest.raises(CheckFailed, match="light before slice i") as e:
        L.check_light_kernel(S["light_pass_kernel"], _records_the_source, devices=CPU)
    assert "x, y, z" not in str(e.value)


def test_the_unchanged_starter_kernel_says_so():
    from lessons.course import starters_dir
    starter, _ = load_functions(10, starters_dir(10))
    with pytest.raises(CheckFailed, match="unchanged") as e:
        L.check_light_kernel(starter["light_pass_kernel"], S["light_sweep"], devices=CPU)
    assert "x, y, z" not in str(e.value)


def test_a_compile_error_is_reported_in_full(tmp_path):
    """Warp's reason sits on the message's last line; the old report cut it."""
    from lessons.course import run_checks, start
    start(10, tmp_path)
    text = (solutions_dir(10) / "light_kernel.py").read_text()
    text = text.replace("g = g0[q] + float(s_i) * gs[q]", "g = g0[q] + s_i * gs[q]")
    (tmp_path / "light_kernel.py").write_text(text)
    (outcome,) = run_checks(10, tmp_path, pictures=tmp_path / "pictures")
    assert isinstance(outcome, CheckFailed)
    assert "light_kernel.py" in str(outcome) and "same scalar type" in str(outcome), str(outcome)
