"""Tests of the bench: metrics against known values, the Pareto front and the
convergence fit on hand-made data, the store's round trip and resume, and a tiny
end-to-end run through the method registry with a fake fast method.

Expected values come from definitions (identical images: zero error, SSIM 1,
PSNR infinite, CIEDE2000 0), from closed forms (``err = c n^-2`` has order 2)
or from hand-made sets whose front is evident.
"""
from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from measure import metrics as bm
from bench.store import ResultStore, row_key, to_csv


def _image(h=24, w=20, seed=0):
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:h, 0:w]
    base = np.stack([x / w, y / h, 0.5 + 0.0 * x], axis=-1)
    return (base * 2.0 + 0.1 * rng.random((h, w, 3))).astype(np.float32)  # (H, W, 3)


class TestMetrics:
    def test_identical(self):
        img = _image()
        m = bm.all_metrics(img, img.copy())
        assert m["rel_l2"] == 0.0
        assert m["rmse"] == 0.0
        assert m["psnr"] == math.inf
        assert m["ssim"] == pytest.approx(1.0)
        assert m["de_mean"] == pytest.approx(0.0, abs=1e-9)
        assert m["de_p95"] == pytest.approx(0.0, abs=1e-9)
        assert m["noise_rel_l2"] is None

    def test_known_values(self):
        ref = np.ones((8, 8, 3))
        test = np.full((8, 8, 3), 1.1)
        assert bm.rel_l2(ref, test) == pytest.approx(0.1)
        assert bm.rmse(ref, test) == pytest.approx(0.1)
        # PSNR = 10 log10(peak^2 / mse) with the reference's max (1) as peak
        assert bm.psnr(ref, test) == pytest.approx(20.0)

    def test_black_reference(self):
        z = np.zeros((4, 4, 3))
        assert bm.rel_l2(z, z) == 0.0
        assert bm.rel_l2(z, z + 0.5) == pytest.approx(np.linalg.norm(z + 0.5))

    def test_delta_e_changes_with_colour(self):
        ref = _image()
        test = ref.copy()
        test[..., 0] *= 0.5
        de = bm.delta_e_2000(ref, test, bm.exposure_for(ref))
        assert de.shape == ref.shape[:2]
        assert de.mean() > 1.0

    def test_noise_rel_l2(self):
        ref = np.ones((4, 4, 3))
        assert bm.noise_rel_l2(ref, np.full((4, 4, 3), 0.02)) == pytest.approx(0.02)

    def test_rejects_non_finite(self):
        bad = _image()
        bad[0, 0, 0] = np.nan
        with pytest.raises(ValueError):
            bm.rel_l2(_image(), bad)

    def test_tiny_image_ssim(self):
        img = np.ones((2, 2, 3))
        assert bm.ssim(img, img) == 1.0


class TestPareto:
    def test_hand_made(self):
        #         0    1    2    3    4     5
        times = [1.0, 2.0, 3.0, 2.0, 0.5, 4.0]
        errs = [0.3, 0.1, 0.05, 0.2, 0.9, 0.05]
        # 3 is beaten by 1 (same time, less error); 5 by 2 (slower, same error)
        assert bm.pareto_front(times, errs) == [4, 0, 1, 2]

    def test_non_finite_left_out(self):
        assert bm.pareto_front([1, 2, math.inf], [1, math.nan, 0]) == [0]


class TestConvergenceOrder:
    def test_second_order(self):
        n = np.array([16, 32, 64, 128, 256])
        assert bm.convergence_order(n, 3.0 * n ** -2.0) == pytest.approx(2.0)

    def test_degenerate(self):
        assert math.isnan(bm.convergence_order([64, 64], [0.1, 0.2]))

    def test_pathtrace_time_to_error(self):
        # 10 % error at 16 spp in 2 s: 1 % needs 100x the samples, 200 s
        assert bm.pathtrace_time_to_error(0.01, 0.1, 16, 2.0) == pytest.approx(200.0)


class TestStore:
    def test_round_trip_and_resume(self, tmp_path):
        st = ResultStore(tmp_path)
        k1 = row_key("s", "m", "numpy", {"slices": 64}, "abc")
        k2 = row_key("s", "m", "numpy", {"slices": 128}, "abc")
        st.add({"key": k1, "scene": "s", "status": "ok", "ref_psnr": math.inf,
                "settings": {"slices": 64}, "time_median": 0.5})
        st.add({"key": k2, "scene": "s", "status": "failed", "reason": "boom"})
        again = ResultStore(tmp_path)
        assert again.done(k1) and not again.done(k2)
        assert again.get(k1)["ref_psnr"] == math.inf
        assert again.get(k1)["settings"] == {"slices": 64}
        json.loads((tmp_path / "results.json").read_text())  # strict JSON: no Infinity
        csv_text = (tmp_path / "results.csv").read_text()
        assert csv_text.splitlines()[0].startswith("scene,")
        assert "slices=64" in csv_text and "inf" in csv_text
        assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
        assert not ResultStore(tmp_path, resume=False).rows

    def test_journal_replayed_after_crash(self, tmp_path):
        st = ResultStore(tmp_path)
        st.add({"key": "a", "status": "ok"})        # first add: files written
        st.add({"key": "b", "status": "ok"})        # journalled only (within the interval)
        with open(st.journal_path, "a") as f:
            f.write('{"key": "c", "sta')             # a line cut short by a crash
        again = ResultStore(tmp_path)
        assert again.done("a") and again.done("b") and again.get("c") is None
        again.write()
        assert not again.journal_path.exists()
        assert {r["key"] for r in json.loads(st.json_path.read_text())["rows"]} == {"a", "b"}

    def test_key_depends_on_scene_hash(self):
        assert row_key("s", "m", "b", {}, "h1") != row_key("s", "m", "b", {}, "h2")

    def test_csv_empty(self):
        assert to_csv([]).startswith("scene,")


class TestImageIO:
    def test_srgb8_and_files(self, tmp_path):
        from volgi.imageio import save_npy, save_png, to_srgb8
        img = np.full((3, 4, 3), 0.5, np.float32)
        assert to_srgb8(img)[0, 0, 0] == 188  # sRGB(0.5) = 0.7354
        assert to_srgb8(img * 10)[0, 0, 0] == 255
        assert to_srgb8(np.full((1, 1, 3), np.nan))[0, 0, 0] == 0
        p = save_png(tmp_path / "a" / "x.png", img)
        import matplotlib.image as mpimg
        assert mpimg.imread(p).shape[:2] == (3, 4)
        q = save_npy(tmp_path / "x.npy", img)
        np.testing.assert_array_equal(np.load(q), img)

    def test_srgb_encoding_is_colours(self):
        """The hand-written sRGB curve against colour-science's, over [0, 1]
        densely, both sides of the break point and the ends."""
        import colour

        from volgi.imageio import SRGB_BREAK, srgb_encode
        lin = np.concatenate([np.linspace(0.0, 1.0, 20001), np.geomspace(1e-9, 1.0, 2001),
                              SRGB_BREAK * np.array([0.999999, 1.0, 1.000001])])
        np.testing.assert_allclose(srgb_encode(lin), colour.cctf_encoding(lin, function="sRGB"),
                                   rtol=0, atol=1e-7)

    def test_png_pixels_are_the_srgb8_values(self, tmp_path):
        """The PNG holds exactly the 8-bit sRGB values (read back by matplotlib)."""
        import matplotlib.image as mpimg

        from volgi.imageio import save_png, to_srgb8
        img = np.random.default_rng(3).uniform(0, 1.2, (5, 7, 3)).astype(np.float32)
        got = np.round(mpimg.imread(save_png(tmp_path / "y.png", img))[..., :3] * 255)
        np.testing.assert_array_equal(got.astype(np.uint8), to_srgb8(img))


# --- end to end through the registry --------------------------------------------
@pytest.fixture
def fake_bench(monkeypatch):
    """Register ``fake_fast`` in METHODS and replace the renderer, the medium
    preparation and the references with cheap closed-form stand-ins."""
    from volgi import render as vm
    from volgi.features import plan_features
    from volgi.registry import MethodInfo

    import bench.runner as runner
    from bench import presets

    truth = _image(16, 16)

    def fake_render(scene, method=None, backend="numpy", *, medium=None, features=None, **kw):
        method = method or scene.render.method
        if method not in vm.METHODS:
            raise vm.MethodError(method)
        if backend != "numpy":
            raise vm.MethodError(f"fake_fast runs on numpy, not {backend}")
        n = scene.render.slices
        f = features or plan_features(scene, "shadowed", medium)
        img = truth * (1.0 + 1.0 / n ** 2)  # rel L2 = n^-2: order 2
        return vm.RenderResult(img.astype(np.float32), f, info={"seconds": 1e-4})

    def fake_reference(scene, medium, method, spp, max_depth, cache_dir, refresh=False):
        std = np.full_like(truth, 0.01) if method == "pathtrace" else None
        return truth.copy(), std, {"seconds": 0.01 * spp}

    class Medium:
        sigma_t = np.ones((8, 8, 8), np.float32)
        albedo = None
        emission = None

    monkeypatch.setitem(vm.METHODS, "fake_fast",
                        MethodInfo("fake_fast", "test stand-in", "slicer", lit=True,
                                   light_pass=True, indirect=False, reference="raymarch_single",
                                   entry={"cpu": "tests:unused"}, sweep=("slices",)))
    monkeypatch.setattr(vm, "render", fake_render)
    monkeypatch.setattr(runner, "reference_render", fake_reference)
    monkeypatch.setattr(runner, "prepare_medium", lambda scene, **kw: Medium())
    monkeypatch.setitem(presets.PRIMARY_REFERENCE, "fake_fast", "raymarch_single")
    monkeypatch.setitem(presets.SWEEP_METHODS, "slices", presets.MODES + ("fake_fast",))
    return truth


def _tiny_scene():
    from volgi.scene import CameraSpec, Scene, VolumeSpec
    return Scene(name="tiny", volume=VolumeSpec(source="sphere", resolution=(8, 8, 8)),
                 camera=CameraSpec(width=16, height=16))


def test_end_to_end(fake_bench, tmp_path, monkeypatch):
    from bench.runner import Bench, BenchConfig

    cfg = BenchConfig(out=tmp_path, scenes=[_tiny_scene()], methods=("fake_fast",),
                      backends=("numpy", "torch-cuda"), sweep={"slices": (8, 16, 32)},
                      repeat=2, ref_spp=4, peers=(), progress=False)
    summary = Bench(cfg).run()
    assert summary["total_s"] > 0 and 0 <= summary["overhead_pct"] <= 100
    data = json.loads((tmp_path / "results.json").read_text())
    rows = {r["key"]: r for r in data["rows"]}
    ok = [r for r in rows.values() if r["status"] == "ok" and r["role"] == "mode"]
    assert sorted(r["settings"]["slices"] for r in ok) == [8, 16, 32]
    r8 = next(r for r in ok if r["settings"]["slices"] == 8)
    assert r8["ref_rel_l2"] == pytest.approx(1 / 64, rel=1e-4)
    assert r8["pt_noise_rel_l2"] > 0 and r8["ref_noise_rel_l2"] is None
    assert r8["repeats"] == 2 and r8["time_min"] <= r8["time_median"] <= r8["time_max"]
    assert r8["git_commit"] and r8["versions"]["numpy"] and r8["device"]
    # the backend without CUDA is skipped with a reason, not failed
    cuda = [r for r in rows.values() if r["backend"] == "torch-cuda"]
    assert cuda and all(r["status"] == "skipped" and r["reason"] for r in cuda)
    assert any(r["role"] == "full_features" and r["status"] == "ok" for r in rows.values())
    assert (tmp_path / "results.csv").read_text().count("\n") == len(rows) + 1
    assert list((tmp_path / "images" / "tiny").glob("*.png"))
    assert (tmp_path / "contact_tiny.png").exists()
    assert (tmp_path / "err_time_tiny.png").exists()
    assert (tmp_path / "err_slices_tiny.png").exists()
    report = (tmp_path / "report.md").read_text()
    assert "## tiny" in report and "Time to reach an error" in report
    assert "| fake_fast/numpy | raymarch_single | 8, 16, 32 |" in report
    assert "2.00" in report  # the fitted order

    # resume: nothing finished is rendered again
    calls = []
    from volgi import render as vm
    inner = vm.render
    monkeypatch.setattr(vm, "render", lambda *a, **k: calls.append(a) or inner(*a, **k))
    Bench(cfg).run()
    assert calls == []
    rows2 = json.loads((tmp_path / "results.json").read_text())["rows"]
    assert {r["key"] for r in rows2} == set(rows)


def test_cli_parses_and_runs(fake_bench, tmp_path, monkeypatch):
    import argparse

    from bench import cases, cli

    monkeypatch.setattr(cases, "resolve_scene", lambda item: _tiny_scene())
    parser = argparse.ArgumentParser()
    cli.add_parser(parser.add_subparsers(dest="cmd"))
    args = parser.parse_args(["bench", "tiny", "--methods", "fake_fast", "--backends", "numpy",
                              "--sweep", "slices=8,16", "--repeat", "1", "--out", str(tmp_path),
                              "--peers", "none", "--no-progress", "--no-plots", "--spp", "4"])
    cfg = cli.config_from_args(args)
    assert cfg.sweep == {"slices": ("8", "16")} and cfg.repeat == 1 and cfg.peers == ()
    assert args.func(args) == 0
    assert (tmp_path / "report.md").exists()


def test_sweep_points_and_relevance():
    from bench.matrix import applies, coerce_settings, sweep_points
    pts = sweep_points({"slices": (32, 64), "taps": (1, 4)})
    assert len(pts) == 4
    axes = sweep_points({"slices": (32, 64), "taps": (1, 4, 8)}, "axes")
    assert axes == [{"slices": 32, "taps": 1}, {"slices": 64, "taps": 1},
                    {"slices": 32, "taps": 4}, {"slices": 32, "taps": 8}]
    assert not applies("taps", "shadowed", "numpy") and applies("taps", "multiple", "numpy")
    assert not applies("sampler", "shadowed", "numpy")
    assert coerce_settings({"slices": "64", "precision": "float16"}) == \
        {"slices": 64, "precision": "float16"}
    with pytest.raises(ValueError):
        coerce_settings({"nope": 1})
    with pytest.raises(ValueError):
        coerce_settings({"sampler": "bilinear"})


def test_gpu_rows_scored_on_worker_thread(fake_bench, tmp_path, monkeypatch):
    """Rows of GPU backends are scored while the next run goes on; every row
    still ends up scored and stored."""
    import bench.runner as runner

    monkeypatch.setattr(runner, "GPU_BACKENDS", ("numpy",))
    monkeypatch.setattr(runner, "backend_unavailable", lambda b: None)
    cfg = runner.BenchConfig(out=tmp_path, scenes=[_tiny_scene()], methods=("fake_fast",),
                             backends=("numpy", "nope"), sweep={"slices": (8, 16, 32, 64)},
                             repeat=1, ref_spp=4, peers=(), progress=False, plots=False)
    runner.Bench(cfg).run()
    rows = json.loads((tmp_path / "results.json").read_text())["rows"]
    modes = [r for r in rows if r["role"] == "mode"]
    ok = [r for r in modes if r["backend"] == "numpy"]
    assert len(ok) == 4 and all(r["status"] == "ok" and r["ref_rel_l2"] > 0 for r in ok)
    assert all(r["status"] == "skipped" for r in modes if r["backend"] == "nope")


def test_killed_invocation_keeps_its_timing(fake_bench, tmp_path, monkeypatch):
    """A run cut off mid-way (here: the renderer raises SystemExit on the third
    mode call, as a lease's time limit would stop it) leaves its wall and render
    times in ``timing_running``; the next invocation files them under
    ``timing_history`` marked interrupted, and the report lists both."""
    from bench.runner import Bench, BenchConfig
    from volgi import render as vm

    cfg = BenchConfig(out=tmp_path, scenes=[_tiny_scene()], methods=("fake_fast",),
                      backends=("numpy",), sweep={"slices": (8, 16, 32)}, repeat=1,
                      ref_spp=4, peers=(), progress=False, plots=False, command="first")
    inner, calls = vm.render, []

    def dying(*a, **k):
        calls.append(1)
        if len(calls) > 4:  # warm-up + 1 repeat per run: the third run dies
            raise SystemExit(124)
        return inner(*a, **k)

    monkeypatch.setattr(vm, "render", dying)
    with pytest.raises(SystemExit):
        Bench(cfg).run()
    meta = json.loads((tmp_path / "results.json").read_text())["meta"]
    assert meta["timing_running"]["command"] == "first"
    assert meta["timing_running"]["render_s"] > 0
    monkeypatch.setattr(vm, "render", inner)
    Bench(dataclasses.replace(cfg, command="second")).run()
    meta = json.loads((tmp_path / "results.json").read_text())["meta"]
    hist = meta["timing_history"]
    assert [h["command"] for h in hist] == ["first", "second"]
    assert hist[0]["interrupted"] and not hist[1].get("interrupted")
    assert "timing_running" not in meta
    report = (tmp_path / "report.md").read_text()
    assert "Over the 2 invocations" in report and "killed at its time limit" in report


def test_cli_none_lists():
    import argparse

    from bench import cli
    parser = argparse.ArgumentParser()
    cli.add_parser(parser.add_subparsers(dest="cmd"))
    args = parser.parse_args(["bench", "--full", "--methods", "none", "--backends", "none",
                              "--peers", "vtk"])
    cfg = cli.config_from_args(args)
    assert cfg.methods == () and cfg.backends == () and cfg.peers == ("vtk",)
    cfg = cli.config_from_args(parser.parse_args(["bench", "--full"]))
    assert cfg.methods and cfg.backends


def test_cached_volume_round_trip(tmp_path, monkeypatch):
    """A file volume is decoded once: the second call reads the cache (the
    loader is not called again) and gives the same voxels and box; a
    procedural volume is not cached."""
    from bench import cases
    from volgi import volumes
    from volgi.scene import Scene, VolumeSpec

    rng = np.random.default_rng(3)
    np.save(tmp_path / "vol.npy", rng.random((5, 6, 7)).astype(np.float32))
    scene = Scene(name="f", volume=VolumeSpec(source="file", path=tmp_path / "vol.npy"))
    first = cases.cached_volume(scene, tmp_path / "cache")
    assert len(list((tmp_path / "cache").glob("volume-vol-*.npz"))) == 1
    monkeypatch.setattr(volumes, "load_volume", lambda s: pytest.fail("decoded again"))
    again = cases.cached_volume(scene, tmp_path / "cache")
    np.testing.assert_array_equal(again.scalar, first.scalar)
    assert again.box_min == first.box_min and again.box_max == first.box_max
    assert again.is_labels is False and again.scalar.dtype == np.float32
    proc = Scene(name="p", volume=VolumeSpec(source="sphere", resolution=(8, 8, 8)))
    assert cases.cached_volume(proc, tmp_path / "cache") is None
    med = cases.prepare_medium(scene, cache_dir=tmp_path / "cache")
    assert med.sigma_t.shape == (5, 6, 7)


def test_merge_adds_peer_rows(fake_bench, tmp_path):
    """Rows of a second folder join the first: new keys are added, a finished
    row replaces a skipped one, a skipped row never replaces a finished one; the
    first folder's meta stays and the report names the merged run."""
    from bench import merge
    from bench.runner import Bench, BenchConfig
    from bench.store import ResultStore

    a, b = tmp_path / "a", tmp_path / "b"
    base = dict(scenes=[_tiny_scene()], methods=("fake_fast",), backends=("numpy",),
                repeat=1, ref_spp=4, peers=(), progress=False, plots=False)
    Bench(BenchConfig(out=a, sweep={"slices": (8, 16)}, command="gpu", **base)).run()
    Bench(BenchConfig(out=b, sweep={"slices": (16, 32)}, command="cpu", **base)).run()
    sa, sb = ResultStore(a), ResultStore(b)
    skipped = next(k for k, r in sb.rows.items() if r["settings"].get("slices") == 16)
    sb.rows[skipped] = {**sb.rows[skipped], "status": "skipped", "reason": "test"}
    sb.write()
    counts = merge.merge(a, [b])
    rows = ResultStore(a).rows
    assert counts["added"] >= 1 and counts["kept"] >= 1
    assert set(sa.rows) | set(sb.rows) == set(rows)
    assert rows[skipped]["status"] == "ok"
    meta = ResultStore(a).meta
    assert meta["config"]["command"] == "gpu"
    assert meta["merged"][0]["invocations"][0]["command"] == "cpu"
    assert "`cpu`" in (a / "report.md").read_text()
    assert merge.main([str(tmp_path / "nope"), str(b)]) == 2
    # roles: only the peer rows of a source (none here) are taken
    c = tmp_path / "c"
    Bench(BenchConfig(out=c, sweep={"slices": (64,)}, command="c", **base)).run()
    assert merge.merge(a, [c], roles=("peer",)) == {"added": 0, "replaced": 0, "kept": 0}


def test_time_render_stops_at_max_s():
    """``max_s`` ends the repeats once the timed calls took that long (here each
    call takes >= 20 ms: 10 asked, 0.05 s allowed -> 3 made, 2 where a loaded
    machine oversleeps); without it every
    repeat is made."""
    import time as _time

    from measure.timing import time_render

    def slow():
        _time.sleep(0.02)
        return 1

    assert 2 <= len(time_render(slow, 10, "numpy", max_s=0.05).times) <= 3
    assert len(time_render(lambda: 1, 4, "numpy").times) == 4
    assert len(time_render(slow, 3, "numpy", max_s=0.0).times) == 1


def test_primary_pathtrace_scored_once(fake_bench, tmp_path, monkeypatch):
    """A mode whose primary reference is pathtrace (``multiple``) gets the same
    ``ref_*`` and ``pt_*`` metrics, computed once."""
    from measure import metrics as bm
    from bench import presets
    from bench.runner import Bench, BenchConfig

    monkeypatch.setitem(presets.PRIMARY_REFERENCE, "fake_fast", "pathtrace")
    calls = []
    inner = bm.Reference.metrics
    monkeypatch.setattr(bm.Reference, "metrics",
                        lambda self, *a, **k: calls.append(k["prefix"]) or inner(self, *a, **k))
    cfg = BenchConfig(out=tmp_path, scenes=[_tiny_scene()], methods=("fake_fast",),
                      backends=("numpy",), sweep={"slices": (8,)}, repeat=1, ref_spp=4,
                      peers=(), progress=False, plots=False, features_check=False,
                      metrics_engine="numpy")
    Bench(cfg).run()
    rows = json.loads((tmp_path / "results.json").read_text())["rows"]
    mode = next(r for r in rows if r["role"] == "mode")
    assert mode["ref_name"] == "pathtrace" and mode["ref_rel_l2"] == mode["pt_rel_l2"]
    assert mode["ref_de_mean"] == mode["pt_de_mean"] and mode["pt_noise_rel_l2"] > 0
    assert calls and calls == ["ref_"] * len(calls), calls  # every pt_ was copied


@pytest.mark.parametrize("bad", ["-1", "nan", "inf", "x"])
def test_cli_max_repeat_s_rejects(bad):
    import argparse

    from bench import cli
    parser = argparse.ArgumentParser()
    cli.add_parser(parser.add_subparsers(dest="cmd"))
    with pytest.raises(SystemExit):
        parser.parse_args(["bench", "--max-repeat-s", bad])
    assert parser.parse_args(["bench", "--max-repeat-s", "2.5"]).max_repeat_s == 2.5
