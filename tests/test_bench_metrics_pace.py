"""Bench scoring that keeps pace with millisecond frames (issue 13).

Expected values come from the libraries the spec (:mod:`measure.metrics`) calls:
colour-science's ``delta_E(method="CIE 2000")`` and colour's sRGB -> XYZ -> Lab,
scikit-image's metrics through :func:`measure.metrics.all_metrics`; and three
pairs of Sharma, Wu and Dalal's (2005) CIEDE2000 test data. The Torch twin
(:mod:`measure.metrics_torch`, float64) must agree with colour to 1e-4 in
Delta E (as the issue asks; it agrees to ~1e-12) and with every row metric to
1e-6 relative; the NumPy :class:`measure.metrics.Reference` makes the same
library calls and must agree to 1e-12.
"""
from __future__ import annotations

import json
import math
import threading
import warnings

import colour
import numpy as np
import pytest
import torch

from measure import metrics as bm
from measure import metrics_torch as mt
from bench.recorder import Writer
from tests.test_bench import _tiny_scene, fake_bench  # noqa: F401  (the fixture)

#: Delta E tolerance the issue sets for the Torch CIEDE2000 against colour.
DE_TOL = 1e-4
#: Row metrics of an engine against :func:`measure.metrics.all_metrics` (relative).
ROW_TOL = {"torch": 1e-6, "torch-cuda": 1e-6, "numpy": 1e-12}
#: Engines under test: the CUDA one where a CUDA device is (same test bodies).
ENGINES = ["numpy", "torch", pytest.param("torch-cuda", marks=pytest.mark.skipif(
    not torch.cuda.is_available(), reason="no CUDA device"))]
#: Sharma, Wu and Dalal (2005), Table 1: pairs 1, 7 and 17 (Lab_1, Lab_2, Delta E00).
SHARMA = [((50.0, 2.6772, -79.7751), (50.0, 0.0, -82.7485), 2.0425),
          ((50.0, 0.0, 0.0), (50.0, -1.0, 2.0), 2.3669),
          ((50.0, 2.5, 0.0), (73.0, 25.0, -18.0), 27.1492)]


def _colour_de(lab_1, lab_2):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return np.asarray(colour.difference.delta_E(lab_1, lab_2, method="CIE 2000"))


def _t(x):
    return torch.as_tensor(np.asarray(x, dtype=np.float64))


def _edge_labs():
    """Lab pairs on the formula's case boundaries: grey (a = b = 0, hue undefined),
    equal colours, hue differences at and around +-180, hue sums at 360, the
    a' = 0 axis, very large and very small chroma."""
    pairs = [((50, 0, 0), (50, 0, 0)), ((50, 0, 0), (60, 0, 0)), ((50, 0, 0), (50, 10, 0)),
             ((50, 10, 0), (50, -10, 0)), ((50, 0, 10), (50, 0, -10)),
             ((50, 10, 1e-9), (50, -10, -1e-9)), ((50, 10, 1), (50, 10, -1)),
             ((50, -10, 1), (50, -10, -1)), ((50, 1, 1), (50, -1, -1)),
             ((0, 0, 0), (100, 0, 0)), ((50, 120, -90), (55, -100, 110)),
             ((50, 1e-6, 0), (50, 0, 1e-6)), ((20, 0, 30), (20, 0, 30.001))]
    for h in (179.0, 180.0, 181.0, 359.0, 0.5):  # hue pairs straddling 180 and 360
        r = math.radians(h)
        pairs.append(((50, 30, 0), (50, 30 * math.cos(r), 30 * math.sin(r))))
    a, b = zip(*pairs)
    return np.array(a, dtype=np.float64), np.array(b, dtype=np.float64)


class TestDeltaE2000Torch:
    def test_random_lab_against_colour(self):
        rng = np.random.default_rng(2000)
        n = 20000
        lab_1 = np.column_stack([rng.uniform(0, 100, n), rng.uniform(-128, 128, (n, 2))])
        lab_2 = lab_1 + rng.normal(0, 1, (n, 3)) * rng.choice([0.01, 1, 30], (n, 1))
        got = mt.delta_e_2000(_t(lab_1), _t(lab_2)).numpy()
        ref = _colour_de(lab_1, lab_2)
        assert np.max(np.abs(got - ref)) <= DE_TOL

    def test_edge_cases_against_colour(self):
        lab_1, lab_2 = _edge_labs()
        got = mt.delta_e_2000(_t(lab_1), _t(lab_2)).numpy()
        np.testing.assert_allclose(got, _colour_de(lab_1, lab_2), rtol=0, atol=DE_TOL)
        # and symmetric, as the formula is
        back = mt.delta_e_2000(_t(lab_2), _t(lab_1)).numpy()
        np.testing.assert_allclose(back, got, rtol=0, atol=DE_TOL)

    def test_sharma_2005_pairs(self):
        lab_1, lab_2, want = (np.array(x, dtype=np.float64) for x in zip(*SHARMA))
        got = mt.delta_e_2000(_t(lab_1), _t(lab_2)).numpy()
        np.testing.assert_allclose(got, want, atol=1e-4)
        np.testing.assert_allclose(_colour_de(lab_1, lab_2), want, atol=1e-4)

    def test_display_lab_against_colour(self):
        rng = np.random.default_rng(5)
        img = rng.random((9, 11, 3)) ** 3 * 3  # past display white: clipped
        img[0, 0] = 0.0
        for exposure in (1.0, 0.37):
            want = colour.XYZ_to_Lab(colour.sRGB_to_XYZ(
                bm.to_srgb_float(img, exposure)))
            got = mt.srgb_lab(_t(img), exposure).numpy()
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)


def _cases():
    rng = np.random.default_rng(13)
    a = (rng.random((40, 33, 3)) ** 3 * 2).astype(np.float32)
    noisy = (a * (1 + 0.1 * rng.standard_normal(a.shape))).astype(np.float32)
    return {"noisy": (a, noisy), "same": (a, a.copy()), "black_ref": (np.zeros_like(a), noisy),
            "small_5": (a[:5, :6], noisy[:5, :6]), "tiny_2": (a[:2, :2], noisy[:2, :2]),
            "tiny_same": (a[:2, :2], a[:2, :2].copy())}


def _prepare(engine, a, exposure, std=None):
    if engine == "numpy":
        return bm.Reference.prepare(a, exposure, std)
    return mt.TorchReference.prepare(a, exposure, std,
                                     device="cuda" if engine == "torch-cuda" else "cpu")


def _agree(got: dict, want: dict, tol: float) -> None:
    assert got.keys() == want.keys()
    for k, w in want.items():
        g = got[k]
        if w is None or (isinstance(w, float) and math.isinf(w)):
            assert g == w, k
        else:
            assert g == pytest.approx(w, rel=tol, abs=tol * 1e-3), (k, g, w)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_a_cuda_graph_scores_as_eager_bit_for_bit(monkeypatch):
    """On CUDA, with ``VOLGI_METRICS_GRAPH=1``, a reference's metrics are one
    graph, captured once and replayed for every row: the same kernels as the eager operations, so the same
    numbers bit for bit (three rows, one graph); a non-finite row still raises."""
    a, b = _cases()["noisy"]
    rows = (b, a, (0.5 * b).astype(np.float32))
    ref = mt.TorchReference.prepare(a, bm.exposure_for(a), np.full_like(a, 0.01), device="cuda")
    monkeypatch.setenv(mt.GRAPH_ENV, "1")
    graphed = [ref.metrics(x, "pt_") for x in rows]
    graph = ref.__dict__["_graph"]
    assert isinstance(graph, mt.GraphedMetrics) and ref.metrics(b)["ssim"] == graphed[0]["pt_ssim"]
    assert ref.__dict__["_graph"] is graph
    monkeypatch.setenv(mt.GRAPH_ENV, "0")
    assert [ref.metrics(x, "pt_") for x in rows] == graphed
    monkeypatch.setenv(mt.GRAPH_ENV, "1")
    bad = b.copy()
    bad[3, 4, 1] = np.inf
    with pytest.raises(ValueError, match="finite"):
        ref.metrics(bad)


@pytest.mark.parametrize("engine", ENGINES)
class TestReferenceMetrics:
    @pytest.mark.parametrize("case", list(_cases()))
    def test_matches_all_metrics(self, engine, case):
        a, b = _cases()[case]
        std = np.full_like(a, 0.01)
        exposure = bm.exposure_for(a)
        want = bm.all_metrics(a, b, exposure=exposure, std_error=std, prefix="pt_")
        got = _prepare(engine, a, exposure, std).metrics(b, prefix="pt_")
        _agree(got, want, ROW_TOL[engine])

    def test_shared_parts_across_references(self, engine):
        """One row against two references (the second reusing the row's Lab and
        SSIM terms) scores as two separate calls do."""
        a, b = _cases()["noisy"]
        a2 = (a * 1.05).astype(np.float32)
        exposure = bm.exposure_for(a)
        shared: dict = {}
        r1 = _prepare(engine, a, exposure).metrics(b, "ref_", shared)
        r2 = _prepare(engine, a2, exposure).metrics(b, "pt_", shared)
        assert shared  # the row's parts were kept
        _agree(r1, bm.all_metrics(a, b, exposure=exposure, prefix="ref_"), ROW_TOL[engine])
        _agree(r2, bm.all_metrics(a2, b, exposure=exposure, prefix="pt_"), ROW_TOL[engine])

    def test_refuses_what_all_metrics_refuses(self, engine):
        a, b = _cases()["noisy"]
        ref = _prepare(engine, a, 1.0)
        with pytest.raises(ValueError):
            ref.metrics(b[:-1])
        bad = b.copy()
        bad[0, 0, 0] = np.nan
        with pytest.raises(ValueError):
            ref.metrics(bad)


def test_scorer_prepares_each_reference_once(monkeypatch):
    """Rows of a scene reuse its prepared references; a new reference image is
    prepared again (and, since the scene's exposure comes from it, so is the
    other reference)."""
    from bench.scoring import Scorer
    from measure.timing import Clock

    calls = []
    inner = bm.Reference.prepare.__func__
    monkeypatch.setattr(bm.Reference, "prepare",
                        classmethod(lambda cls, *a, **k: calls.append(1) or inner(cls, *a, **k)))
    a, b = _cases()["noisy"]
    sc = Scorer(Clock(), "numpy")
    sc.refs[("s", "raymarch_single")] = (a, None, None)
    sc.refs[("s", "pathtrace")] = (a * 1.01, np.full_like(a, 0.01), None)
    rows = [{} for _ in range(4)]
    for row in rows:
        sc.score("s", "shadowed", b, row)
    assert len(calls) == 2
    want = bm.all_metrics(a, b, exposure=sc.exposure("s"), prefix="ref_")
    _agree({k: rows[-1][k] for k in want}, want, 1e-12)
    sc.refs[("s", "pathtrace")] = (a * 1.02, None, None)
    sc.score("s", "shadowed", b, {})
    assert len(calls) == 4  # the new pathtrace, and raymarch_single at the new exposure


def test_engine_start_on_a_thread_scores_the_same(monkeypatch):
    """:meth:`bench.scoring.Scorer.start_engine` loads a Torch engine on a
    thread; a row scored after it equals one scored by a scorer that never
    started (the expected value), and the first metric waits for the start.
    The NumPy engine starts nothing."""
    from bench import scoring
    from measure.timing import Clock

    gate, ran = threading.Event(), []
    inner = scoring._start_torch_engine
    monkeypatch.setattr(scoring, "_start_torch_engine",
                        lambda dev: (gate.wait(10), inner(dev), ran.append(dev)))
    a, b = _cases()["noisy"]
    rows = []
    for start in (True, False):
        sc = scoring.Scorer(Clock(), "torch-cpu")
        sc.refs[("s", "pathtrace")] = (a, np.full_like(a, 0.01), None)
        if start:
            sc.start_engine()
            assert sc.starting
            gate.set()
        rows.append({})
        sc.score("s", "shadowed", b, rows[-1])
        assert not sc.starting
    assert ran == ["cpu"]
    assert rows[0] == rows[1] and "pt_rel_l2" in rows[0]
    sc = scoring.Scorer(Clock(), "numpy")
    sc.start_engine()
    assert not sc.starting and sc._start is None


def test_engine_start_that_fails_stays_quiet(monkeypatch):
    """A start that raises prints no thread traceback; scoring goes on (an engine
    that truly cannot start raises at its first real use, in the bench's way)."""
    from bench import scoring
    from measure.timing import Clock

    monkeypatch.setattr(scoring, "_start_torch_engine",
                        lambda dev: (_ for _ in ()).throw(RuntimeError("no CUDA here")))
    uncaught = []
    monkeypatch.setattr(threading, "excepthook", uncaught.append)   # what prints the traceback
    a, b = _cases()["noisy"]
    sc = scoring.Scorer(Clock(), "torch-cpu")
    sc.refs[("s", "pathtrace")] = (a, np.full_like(a, 0.01), None)
    sc.start_engine()
    sc.wait_engine()
    row = {}
    sc.score("s", "shadowed", b, row)
    assert "pt_rel_l2" in row and not uncaught


def test_scene_exposure_and_floor_once_per_reference(monkeypatch):
    """A scene's exposure and noise floor are computed once per reference image
    (each row asks several times) and again for a new image; the values are
    :mod:`measure.metrics`' own (the expected values)."""
    from bench import scoring
    from measure.timing import Clock

    calls = []
    inner = bm.noise_rel_l2
    monkeypatch.setattr(scoring.bm, "noise_rel_l2", lambda a, s: calls.append(1) or inner(a, s))
    a, _b = _cases()["noisy"]
    sc = scoring.Scorer(Clock(), "numpy")
    assert sc.exposure("s") == 1.0 and sc.noise_floor("s") is None
    sc.refs[("s", "pathtrace")] = (a, np.full_like(a, 0.01), None)
    for _ in range(3):
        assert sc.noise_floor("s") == inner(a, np.full_like(a, 0.01))
        assert sc.exposure("s") == bm.exposure_for(a)
    assert len(calls) == 1
    sc.refs[("s", "pathtrace")] = (a * 2.0, np.full_like(a, 0.01), None)
    assert sc.exposure("s") == bm.exposure_for(a * 2.0) and sc.noise_floor("s") is not None
    assert len(calls) == 2


def test_resolve_engine():
    from bench.scoring import resolve_engine

    assert resolve_engine("numpy") == "numpy"
    assert resolve_engine("auto") in ("numpy", "torch-cuda")
    with pytest.raises(ValueError):
        resolve_engine("gpu")


class TestWriter:
    def test_runs_in_order_off_the_calling_thread(self):
        w, seen = Writer(), []
        for i in range(50):
            w.put(lambda i=i: seen.append((i, threading.current_thread().name)), i)
        w.flush()
        assert [i for i, _ in seen] == list(range(50))
        assert {name for _, name in seen} == {"bench-writer"}

    def test_an_error_goes_to_the_rows_own_write(self):
        w, got = Writer(), []

        def boom():
            raise OSError("disk full")

        w.put(boom, "k")
        w.put(lambda: got.append(w.take_error("k")), ("row", "k"))
        w.flush()  # taken: nothing left to raise
        assert got == ["OSError: disk full"]
        w.put(boom, "other")
        with pytest.raises(OSError):
            w.flush()


def test_row_stored_after_its_images(tmp_path, monkeypatch):
    """A row reaches the store only once its PNG and NPY are on disk; a row
    whose images failed is stored as failed."""
    import bench.recorder as recorder
    from bench.config import BenchConfig, SceneCase
    from volgi.scene import CameraSpec, Scene, VolumeSpec

    rec = recorder.Recorder(BenchConfig(out=tmp_path, progress=False))
    scene = Scene(name="t", volume=VolumeSpec(source="sphere", resolution=(4, 4, 4)),
                  camera=CameraSpec(width=4, height=4))
    case = SceneCase("t", scene, "h")
    img = np.ones((4, 4, 3), np.float32)
    seen = []
    inner = rec.store.add
    monkeypatch.setattr(rec.store, "add", lambda row, write=True: seen.append(
        (tmp_path / row["npy"]).exists() if "npy" in row else None) or inner(row, write))
    row = {"key": "a", "status": "ok"}
    rec.save(case, "a", img, row, 1.0)
    rec.add(row)
    rec.flush()
    monkeypatch.setattr(recorder, "save_png", lambda *a, **k: (_ for _ in ()).throw(
        OSError("no space")))
    bad = {"key": "b", "status": "ok"}
    rec.save(case, "b", img, bad, 1.0)
    rec.add(bad)
    rec.flush()
    assert seen == [True, False]
    assert rec.store.get("a")["status"] == "ok"
    assert rec.store.get("b")["status"] == "failed" and "no space" in rec.store.get("b")["reason"]
    np.testing.assert_array_equal(np.load(tmp_path / row["npy"]), img)
    rec.store.close()


def test_references_go_ahead_while_the_engine_starts(fake_bench, tmp_path, monkeypatch):
    """While the metrics engine starts, the next scene's path-traced reference
    renders (into the cache) instead of waiting; in its own turn its row is
    made as a render of this run (not a cache hit) and timed again alone
    (``timing_spp``). With no engine to start nothing goes ahead."""
    import dataclasses as dc

    import bench.runner as runner
    from bench import scoring
    from bench.runner import Bench, BenchConfig

    gate, calls, seen = threading.Event(), [], set()
    inner = runner.reference_render

    def recorded(scene, medium, method, spp, *a, **kw):
        """The stand-in reference, with the real cache's marks: a rate per
        sample on a path trace, ``cache: hit`` on a second read."""
        key, refresh = (scene.name, method), bool(kw.get("refresh"))
        calls.append((*key, refresh))
        if key == ("tiny2", "pathtrace"):
            gate.set()           # the engine's start may end once the ahead render is in
        img, std, info = inner(scene, medium, method, spp, *a, **kw)
        info = dict(info, **({"time_per_spp": 0.01} if method == "pathtrace" else {}))
        if key in seen and not refresh:
            info["cache"] = "hit"
        seen.add(key)
        return img, std, info
    monkeypatch.setattr(runner, "reference_render", recorded)
    start = scoring._start_torch_engine
    monkeypatch.setattr(scoring, "_start_torch_engine", lambda dev: (gate.wait(10), start(dev)))
    scenes = [_tiny_scene(), dc.replace(_tiny_scene(), name="tiny2")]
    cfg = BenchConfig(out=tmp_path, scenes=scenes, methods=("fake_fast",), backends=("numpy",),
                      sweep={"slices": (8,)}, repeat=1, ref_spp=64, peers=(), progress=False,
                      metrics_engine="torch-cpu")
    Bench(cfg).run()
    first = [c for c in calls if not c[2]]
    assert first[:2] == [("tiny", "raymarch_single", False), ("tiny2", "pathtrace", False)]
    rows = json.loads((tmp_path / "results.json").read_text())["rows"]
    ref = next(r for r in rows if r["scene"] == "tiny2" and r["method"] == "pathtrace"
               and r["role"] == "reference")
    assert ref["status"] == "ok" and ref["cached"] is False and ref["timing_spp"] == 32
    assert ("tiny2", "pathtrace", True) in calls      # the alone retime, after the start
    alone = next(r for r in rows if r["scene"] == "tiny" and r["method"] == "pathtrace"
                 and r["role"] == "reference")
    assert "timing_spp" not in alone and alone["time_per_spp"] == 0.01   # its own rate

    calls.clear()
    Bench(dc.replace(cfg, out=tmp_path / "again", metrics_engine="numpy")).run()
    first = [c for c in calls if not c[2]]
    assert first[:2] == [("tiny", "raymarch_single", False), ("tiny", "pathtrace", False)]
