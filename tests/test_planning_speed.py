"""What makes planning fast on the CPU must not change what it answers.

Three things shorten a plan on the 2-core CPU (issue 29): the pilot truth's
chunks traced on two threads, the candidates' first frames rendered on a
thread beside the truth, and pyoidn imported without Torch for a CPU denoise.
Each is checked here against the plain way of doing the same thing.
"""
from __future__ import annotations

import dataclasses
import subprocess
import sys
import textwrap
import threading

import numpy as np
import pytest

import measure  # noqa: F401  (registers the backends)
import volgi.pilots as vp
from bench.planner_pilots_eval import blob_scene
from volgi.medium import GridMedium
from volgi.pilot_truth import TRUTH_MAX_DEPTH, TRUTH_SEED, TruthPool
from volgi.pilots import plan_with_pilots
from volgi.render import resident_renderer


def _fresh(medium: GridMedium) -> GridMedium:
    return dataclasses.replace(medium, sigma_t=medium.sigma_t.copy())


def _pooled(rd, sc, chunks):
    """The pool of ``(spp, seed)`` chunks rendered one after another (the plain way)."""
    total, var, n = 0.0, 0.0, 0
    for spp, seed in chunks:
        r = rd.render("pathtrace", scene=sc, spp=spp, max_depth=TRUTH_MAX_DEPTH, seed=seed)
        total = total + spp * np.asarray(r.image, np.float64)
        var = var + (spp * np.asarray(r.std_error, np.float64)) ** 2
        n += spp
    return total / n, np.sqrt(var) / n


def test_a_truth_traced_on_threads_is_the_same_pool_as_its_chunks_in_turn():
    """Two workers: the first chunk alone, the next split in two at seeds of
    their own; the pool equals those chunks rendered in turn, bit for bit, and
    two runs give the same pool (the threads' timing does not enter)."""
    sc, med = blob_scene("side", size=16, n=16)
    rd = resident_renderer(sc, med, "warp-cpu")
    a = TruthPool(rd, sc, max_spp=1024, workers=2).truth((16, 16), 1e-9)
    b = TruthPool(rd, sc, max_spp=1024, workers=2).truth((16, 16), 1e-9)
    assert a.spp == 1024
    step = 1009
    image, std = _pooled(rd, sc.with_camera(width=16, height=16),
                         [(256, TRUTH_SEED), (384, TRUTH_SEED + step),
                          (384, TRUTH_SEED + 2 * step)])
    np.testing.assert_array_equal(a.image, image)
    np.testing.assert_array_equal(a.std_error, std)
    np.testing.assert_array_equal(a.image, b.image)


def test_one_worker_traces_one_chunk_at_a_time():
    sc, med = blob_scene("side", size=16, n=16)
    rd = resident_renderer(sc, med, "warp-cpu")
    t = TruthPool(rd, sc, max_spp=1024, workers=1).truth((16, 16), 1e-9)
    image, _ = _pooled(rd, sc.with_camera(width=16, height=16),
                       [(256, TRUTH_SEED), (768, TRUTH_SEED + 1009)])
    np.testing.assert_array_equal(t.image, image)


def test_the_warm_thread_loads_the_candidates_and_changes_no_answer(monkeypatch):
    """The plan with the first frames rendered beside the truth pilots the same
    plans to the same errors as the plan without (the warm frames are untimed
    and outside the pool); light-state methods are not warmed (their first
    frame is a light solve the timed pilot does again)."""
    sc, med = blob_scene("side", size=24, n=16)
    methods = ("shadowed", "multiple", "photon_grid", "pathtrace", "pathtrace_oidn")
    monkeypatch.setattr(vp, "_WARM", set())
    monkeypatch.setattr(vp, "BOUND", float("inf"))    # every candidate piloted, whatever the times
    warmed = []
    real = vp._Pilots._warm
    monkeypatch.setattr(vp._Pilots, "_warm",
                        lambda self, plans, size: (warmed.extend(p.method for p in plans),
                                                   real(self, plans, size)))
    # the check's choices follow measured times, which the warm thread changes: pilots only
    with_warm = plan_with_pilots(sc, med, 0.3, methods=methods, cache=False, check=False)
    assert with_warm.warmed >= 1 and "pathtrace" not in warmed    # the truth's own: not rendered
    assert set(warmed) <= {"shadowed", "multiple", "pathtrace_oidn", "photon_grid"}
    monkeypatch.setattr(vp, "_WARM", set())
    monkeypatch.setattr(vp._Pilots, "start_warm", lambda self, ests, size: None)
    without = plan_with_pilots(sc, _fresh(med), 0.3, methods=methods, cache=False, check=False)
    assert without.warmed == 0
    got = {e.plan.label: e.measured for e in with_warm.estimates if e.rendered}
    ref = {e.plan.label: e.measured for e in without.estimates if e.rendered}
    assert got and got.keys() == ref.keys()
    for k in got:
        assert got[k] == pytest.approx(ref[k], rel=1e-6), k


def test_the_warm_thread_stops_between_methods_when_told():
    """Told to stop, it renders nothing more; not told, the same plan renders
    (the control: the plan is one it can render)."""
    sc, med = blob_scene("side", size=16, n=16)
    plan = dataclasses.make_dataclass("P", ["method", "settings", "scene_changes"])(
        "shadowed", (("slices", 16),), lambda: {"slices": 16})
    run = vp._Pilots(sc, med, "warp-cpu", None, None, None, None)
    run.stop_warm.set()
    run._warm([plan], (8, 8))
    assert run.warmed == 0
    run.stop_warm.clear()
    run._warm([plan], (8, 8))
    assert run.warmed == 1


def test_the_hidden_torch_is_hidden_from_one_thread_only():
    from gpu_warp.denoise import _TorchHidden
    hidden = _TorchHidden()
    with pytest.raises(ModuleNotFoundError):
        hidden.find_spec("torch.nn")
    seen = []
    t = threading.Thread(target=lambda: seen.append(hidden.find_spec("torch")))
    t.start()
    t.join()
    assert seen == [None] and hidden.find_spec("numpy") is None


def test_a_cpu_denoise_without_torch_equals_one_with_it(tmp_path):
    """In a fresh process (no CUDA device for Warp here or in CI), pyoidn comes
    without Torch and denoises the same bytes as a process that loaded Torch first."""
    pytest.importorskip("pyoidn")
    pytest.importorskip("torch")
    script = textwrap.dedent("""
        import sys
        import numpy as np
        if sys.argv[1] == "torch":
            import torch  # noqa: F401
        import warp as wp
        wp.config.quiet = True
        if wp.is_cuda_available():
            print("cuda"); sys.exit(0)
        from gpu_warp.denoise import oidn_denoise
        rng = np.random.default_rng(3)
        noisy = rng.gamma(2.0, 0.5, (24, 24, 3)).astype(np.float32)
        out = oidn_denoise(noisy)
        np.save(sys.argv[2], out)
        print("torch" in sys.modules)
    """)
    runs = {}
    for mode in ("plain", "torch"):
        path = tmp_path / f"{mode}.npy"
        done = subprocess.run([sys.executable, "-c", script, mode, str(path)],
                              capture_output=True, text=True, check=True)
        last = done.stdout.strip().splitlines()[-1]
        if last == "cuda":
            pytest.skip("Warp sees a CUDA device: pyoidn keeps its Torch support there")
        runs[mode] = (last, np.load(path))
    assert runs["plain"][0] == "False" and runs["torch"][0] == "True"
    np.testing.assert_array_equal(runs["plain"][1], runs["torch"][1])


def test_a_plan_that_raises_leaves_no_warm_thread_behind(monkeypatch):
    """The truth raising while the warm thread renders: the thread is stopped
    and joined before the error reaches the caller (no frame renders behind a
    later plan)."""
    sc, med = blob_scene("side", size=24, n=16)
    monkeypatch.setattr(vp, "_WARM", set())

    def boom(*args, **kw):
        raise RuntimeError("the truth failed")
    monkeypatch.setattr(TruthPool, "truth", boom)
    with pytest.raises(RuntimeError, match="the truth failed"):
        plan_with_pilots(sc, med, 0.3, methods=("shadowed", "multiple", "pathtrace"),
                         cache=False)
    assert not [t for t in threading.enumerate() if t.name == "volgi-pilot-warm"]


def test_a_light_state_methods_light_is_timed_after_its_kernels_load(monkeypatch):
    """A light-state method new to the process: an untimed first frame (its
    kernels load), then the light forgotten, then the fresh and the repeat
    frames whose difference is the light's time (the load left out)."""
    sc, med = blob_scene("side", size=24, n=16)
    monkeypatch.setattr(vp, "_WARM", set())
    seen = []
    frame = vp._Pilots.frame

    def counted(self, plan, size, count=True):
        seen.append(("frame", plan.method))
        return frame(self, plan, size, count)
    monkeypatch.setattr(vp._Pilots, "frame", counted)
    run = vp._Pilots(sc, med, "warp-cpu", None, None, None, None)
    forget = run.rd.forget_light
    monkeypatch.setattr(run.rd, "forget_light",
                        lambda method=None: (seen.append(("forget", method)), forget(method)))
    plan = dataclasses.make_dataclass("P", ["method", "settings", "scene_changes"])(
        "photon_grid", (("slices", 32),), lambda: {"slices": 32})
    run.timed_frame(plan, (12, 12))
    assert seen == [("frame", "photon_grid"), ("forget", "photon_grid"),
                    ("frame", "photon_grid"), ("frame", "photon_grid")]
    seen.clear()
    run.timed_frame(plan, (12, 12))        # the light's time is kept: one frame
    assert seen == [("frame", "photon_grid")]


def test_forgetting_one_methods_light_keeps_the_others():
    """``Renderer.forget_light(method)`` drops that method's light state alone
    (a pilot timing ``photon_grid``'s photon pass no longer throws away
    ``diffusion``'s solve, which its next setting then paid again and counted
    twice); ``forget_light()`` drops them all."""
    from volgi.render import Renderer
    sc, med = blob_scene("side", size=16, n=16)
    rd = Renderer(sc, "warp-cpu", medium=med)
    assert rd.render("diffusion").info["diffusion"]["cached"] is False
    assert rd.render("photon_grid").info["photon_pass"] != "cached"
    rd.forget_light("photon_grid")
    assert rd.render("diffusion").info["diffusion"]["cached"] is True
    assert rd.render("photon_grid").info["photon_pass"] != "cached"
    rd.forget_light()
    assert rd.render("diffusion").info["diffusion"]["cached"] is False


def test_a_light_state_method_warms_on_a_small_copy_and_leaves_the_scene_alone(monkeypatch):
    """The warm frame of ``diffusion`` renders a copy of the medium at most 8
    voxels a side with the same fields, on a renderer of its own: the scene's
    medium gets no renderer and no light state from it."""
    import volgi.pilot_warm as pw
    from volgi.pilot_warm import SIDE, tiny_medium, warm_light_state
    shapes = []
    real = pw.Renderer
    monkeypatch.setattr(pw, "Renderer", lambda sc, backend, medium: (
        shapes.append(medium.sigma_t.shape), real(sc, backend, medium=medium))[1])
    sc, med = blob_scene("side", size=16, n=32)
    t = tiny_medium(med)
    assert max(t.sigma_t.shape) <= SIDE and t.sigma_t.shape == med.sigma_t[::4, ::4, ::4].shape
    assert (t.albedo is None) == (med.albedo is None) and t.box_min == med.box_min
    plan = dataclasses.make_dataclass("P", ["method", "settings", "scene_changes"])(
        "diffusion", (("slices", 16),), lambda: {"slices": 16})
    warm_light_state(sc, med, "warp-cpu", plan, (8, 8))
    assert shapes and max(shapes[0]) <= SIDE
    assert "_volgi_renderers" not in med.__dict__


def test_the_kept_store_holds_a_byte_budget_least_recently_used_out_first():
    """``ResidentState.kept``: at most ``capacity`` objects and ``max_bytes`` of
    them by ``size``; a hit makes an object the most recent; the newest is kept
    whatever its size."""
    from types import SimpleNamespace
    from volgi.resident import ResidentState
    _, med = blob_scene("side", size=8, n=8)
    st = ResidentState(med, "cpu")
    made = []

    def get(k, nbytes=40):
        return st.kept("r", (k,), lambda: (made.append(k), SimpleNamespace(n=nbytes))[1], 10,
                       max_bytes=100, size=lambda o: o.n)
    get("a"), get("b"), get("a"), get("c")      # c evicts the least recent: b
    assert list(st.stores["r"]) == [("a",), ("c",)] and made == ["a", "b", "c"]
    get("big", 500)
    assert list(st.stores["r"]) == [("big",)]
    for k in "defghijklmn":
        st.kept("s", (k,), lambda: k, 10)
    assert len(st.stores["s"]) == 10 and ("d",) not in st.stores["s"]


def test_a_repeat_plan_builds_no_slicer_renderer():
    """The pilots' slicer renderers (one per method and setting) are kept for
    the next plan of the same medium: it builds none of them again and replays
    them (on CUDA, graphs), where 8 kept had been cycled out by 25-34 settings."""
    sc, med = blob_scene("side", size=24, n=16)
    methods = ("shadowed", "multiple", "octaves", "single", "pathtrace_oidn")
    plan_with_pilots(sc, med, 0.3, methods=methods, cache=False, check=False)
    st = resident_renderer(sc, med, "warp-cpu").state
    built, first = st.builds["renderer"], set(st.stores["renderer"])
    assert built > 8 and len(first) == built
    plan_with_pilots(sc, med, 0.3, methods=methods, cache=False, check=False)
    again = set(st.stores["renderer"])        # (the bound may pilot a setting more)
    assert first <= again and st.builds["renderer"] - built == len(again - first)
