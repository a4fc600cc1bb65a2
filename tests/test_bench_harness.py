"""Tests of what the bench shares with its stand-alone scripts: the registries
its lists come from (``volgi.registry``, ``bench.peers``), the one timing
harness (``measure.timing``), the environment record (``measure.environment``),
the relative L2 of ``measure.metrics`` (scikit-image's NRMSE), the image grid of
``bench.contact``, and tiny runs of two of the scripts.

Expected values come from the registries themselves, from definitions (the
NRMSE with the euclidean norm is ``||b - a|| / ||a||``) and, for the Torch
baseline, from the CPU reference it reimplements.
"""
from __future__ import annotations

import numpy as np
import pytest

from measure import metrics as bm


def _image(h=24, w=20, seed=0):
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:h, 0:w]
    base = np.stack([x / w, y / h, 0.5 + 0.0 * x], axis=-1)
    return (base * 2.0 + 0.1 * rng.random((h, w, 3))).astype(np.float32)  # (H, W, 3)


# --- the registries the bench reads ---------------------------------------------
class TestRegistries:
    """The bench's lists are the registries' (volgi.registry and bench.peers)."""

    def test_presets_derive_from_the_method_registry(self):
        from bench import presets
        from volgi.registry import BACKENDS, GROUND_TRUTH_METHODS, METHODS, SLICER_METHODS

        assert presets.MODES == SLICER_METHODS and presets.REFERENCES == GROUND_TRUTH_METHODS
        assert all(presets.PRIMARY_REFERENCE[m] == info.reference for m, info in METHODS.items())
        for key, methods in presets.SWEEP_METHODS.items():
            assert set(methods) == {m for m, info in METHODS.items() if key in info.sweep}
        assert set(presets.ALL_BACKENDS) <= set(BACKENDS)
        assert all(BACKENDS[presets.REFERENCE_BACKEND].family in METHODS[m].entry
                   for m in GROUND_TRUTH_METHODS)

    def test_peers(self):
        from bench import presets
        from bench.matrix import peer_backend
        from bench.peers import PEERS, PeerInfo, peer_unavailable

        for name, peer in PEERS.items():
            assert presets.PRIMARY_REFERENCE[name] == peer.reference
            assert peer.reference in presets.REFERENCES
            assert peer_backend(name) == peer.backend
            if peer.unavailable() is None:
                assert callable(peer.load())
        assert "unknown peer" in peer_unavailable("nope")
        ghost = PeerInfo("ghost", "not installed", "no_such_module:render", "pathtrace",
                         "ghost", requires=("no_such_module_volgi",))
        assert "no_such_module_volgi" in ghost.unavailable()

    def test_backend_checks_follow_the_registry(self):
        from measure.environment import backend_unavailable, cuda_backend_of
        from measure.timing import backend_sync

        assert backend_unavailable("numpy") is None
        assert "unknown backend" in backend_unavailable("nope")
        assert cuda_backend_of("torch") == "torch-cuda" and cuda_backend_of("warp") == "warp-cuda"
        assert cuda_backend_of("pyvista") is None
        assert backend_sync("numpy") is None and backend_sync("warp-cpu") is None
        assert backend_sync("torch-cuda") is not None


# --- the one timing harness ----------------------------------------------------
class TestBenchmark:
    def test_warm_up_then_timed_calls(self):
        """Warm-ups are not timed by the clock; the first is timed on a wall
        clock with the clock's synchronisation; one more sync before timing."""
        from measure.timing import benchmark

        events = []

        class FakeClock:
            def sync(self):
                events.append("sync")

            def __call__(self, fn):
                events.append("timed")
                return fn(), 0.25

        calls = iter(range(100))
        t = benchmark(lambda: next(calls), 4, warmup=3, clock=FakeClock(),
                      seconds_of=lambda r: r * 0.5)
        assert t.result == 6 and t.first_s is not None and t.first_s >= 0
        assert t.times == [0.25] * 4 and t.median_ms == pytest.approx(250.0)
        assert t.own == [1.5, 2.0, 2.5, 3.0]
        assert events == ["sync", "sync", "sync"] + ["timed"] * 4

    def test_no_warm_up_and_max_s(self):
        from measure.timing import WallClock, benchmark

        t = benchmark(lambda: 1, 3, warmup=0, clock=WallClock())
        assert t.first_s is None and len(t.times) == 3
        t = benchmark(lambda: 1, 5, warmup=1, clock=lambda fn: (fn(), 1.0), max_s=2.5)
        assert len(t.times) == 3

    def test_event_clock_rejects_unknown_library(self):
        from measure.timing import CudaEventClock

        with pytest.raises(ValueError, match="library"):
            CudaEventClock("jax")


def test_run_record():
    from measure.environment import run_record

    rec = run_record("bench.some_script", ["--small"], warp="cpu")
    assert rec["command"] == "python -m bench.some_script --small"
    assert rec["versions"]["numpy"] and rec["git_commit"] and rec["devices"] == {"warp": "cpu"}


def test_rel_l2_is_skimage_nrmse():
    """rel_l2 is scikit-image's normalized_root_mse (euclidean), argument order
    (image_true, image_test): the norm of the difference over the true image's."""
    from skimage.metrics import normalized_root_mse

    a, b = _image(seed=1).astype(np.float64), _image(seed=2).astype(np.float64)
    assert bm.rel_l2(a, b) == pytest.approx(normalized_root_mse(a, b), rel=1e-12)
    assert bm.rel_l2(a, b) == pytest.approx(np.linalg.norm(b - a) / np.linalg.norm(a), rel=1e-6)
    assert bm.rel_l2(a, b) != pytest.approx(bm.rel_l2(b, a), rel=1e-6)


def test_image_grid(tmp_path):
    import matplotlib.image as mpimg

    from bench.contact import image_grid

    img = _image(8, 8)
    p = image_grid(tmp_path / "grid.png", [("a", [("x", img), ("y", img)]), ("b", [("z", img)])],
                   [1.0, 0.5], title="t")
    assert mpimg.imread(p).ndim == 3 and not list(tmp_path.glob(".*tmp*"))


def test_torch_baseline_is_the_reference_algorithm():
    """The plain-PyTorch baseline at a tiny size renders the reference's image
    (relative L2 at float32 rounding), timed through the shared harness."""
    pytest.importorskip("torch")
    import torch

    from bench import torch_baseline

    rows = torch_baseline.run(torch, "cpu", 8, 12, 8, 8, 1, 0, False, "torch", lambda m: None)
    assert [r["method"] for r in rows] == ["shadowed", "multiple"]
    for r in rows:
        assert r["rel_l2_vs_reference"] < 1e-5 and len(r["eager_frames_ms"]) == 1
        assert r["first_frame_s"] > 0 and r["graph_ms"] is None


def test_cpu_reference_bench_child():
    from bench.cpu_reference_bench import child

    row = child("shadowed", "numpy", 2, 8, 8, 8)
    assert row["min_s"] <= row["median_s"] <= row["max_s"] and row["warmup_s"] > 0
    assert row["peak_rss_mb"] >= row["rss_before_render_mb"] > 0 and row["mean_radiance"] > 0
