"""``bench.scale``'s per-method row: what its kernel column adds up.

The kernel time is Warp's CUDA activity timing plus, where a frame calls a
library that does its own device work (OIDN in ``pathtrace_oidn``), that call's
wall time from the frame's ``info["external_device_seconds"]``. On the CPU
device there is no activity timing, and no frame reports the key.
"""
from __future__ import annotations

import argparse

import pytest

import measure  # noqa: F401  (registers the backends)
import bench.scale as scale
from volgi.render import Renderer
from volgi.transfer_functions import prepare_medium


@pytest.fixture(scope="module")
def renderer():
    sc = scale.cloud(16, 8, slices=8, light_buffer=8)
    return sc, Renderer(sc, "warp-cpu", medium=prepare_medium(sc))


ARGS = argparse.Namespace(repeat=1, spp=4, rival_spp=1)


def test_no_kernel_time_on_the_cpu_device(renderer):
    sc, rd = renderer
    row = scale.method_rows(rd, sc, "shadowed", ARGS)
    assert row["frame_ms"] > 0 and row["kernel_ms"] is None and row["api_over_kernel"] is None


def test_a_librarys_device_time_is_added_to_the_kernels(renderer, monkeypatch):
    """Warp's timing said 1 ms; the frame reports 2 ms of a library's own device
    work: the kernel column is 3 ms and the ratio the frame over it."""
    sc, rd = renderer

    def timed(fn, device):
        r = fn()
        r.info["external_device_seconds"] = 0.002
        return r, 0.001
    monkeypatch.setattr(scale, "kernel_seconds", timed)
    row = scale.method_rows(rd, sc, "shadowed", ARGS)
    assert row["kernel_ms"] == pytest.approx(3.0)
    assert row["api_over_kernel"] == pytest.approx(row["frame_ms"] / 3.0)


def test_a_cpu_denoise_reports_no_device_work(renderer):
    pytest.importorskip("pyoidn")
    sc, rd = renderer
    r = rd.render("pathtrace_oidn", scene=sc, spp=1)
    assert "external_device_seconds" not in r.info and r.info["denoise_seconds"] > 0
