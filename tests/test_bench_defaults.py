"""The bench on its defaults answers the budget question (issue 28).

- the default configuration: every mode and the rival, each method's cost knob
  swept (from the registry), no peers unless named, a reference converged to a
  third of the smallest budget it resolves;
- :func:`measure.reference_cache.converged_reference`: pooling chunks gives the
  one-shot mean and standard error (closed form on synthetic samples), it stops
  at its target floor, reports progress with the time left, and caches in the
  user cache directory, never the working directory;
- a real tiny default run (Warp's CPU device): the reference reaches its floor,
  the rival records its spp, the report opens with the recommendation.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest


def _args(argv):
    from bench import cli
    parser = argparse.ArgumentParser()
    cli.add_parser(parser.add_subparsers())
    return parser.parse_args(["bench"] + list(argv))


def _tiny_scene(size=12):
    from volgi.scene import CameraSpec, Scene, VolumeSpec
    return Scene(name="tiny", volume=VolumeSpec(source="sphere", resolution=(8, 8, 8)),
                 camera=CameraSpec(width=size, height=size))


# --- the default configuration -----------------------------------------------------
def test_defaults_sweep_each_cost_knob_and_name_no_peer():
    from bench import cli, presets
    from volgi.registry import METHODS

    cfg = cli.config_from_args(_args(["my.toml"]))
    assert cfg.preset == "default" and cfg.scenes == ["my.toml"]
    assert set(cfg.methods) == set(presets.MODES + presets.RIVALS)
    assert cfg.peers == () and cfg.backends == ("warp",)
    # the cost knob of every method is the first key its registry entry sweeps
    for m in cfg.methods:
        knob = METHODS[m].sweep[0]
        assert knob == ("spp" if m in presets.RIVALS else "slices")
        assert len(cfg.sweep[knob]) >= 3
    # the reference: a third of the smallest budget it resolves, capped in samples
    assert 0.99 * presets.RESOLVED_TARGET / 3 <= cfg.ref_error <= presets.RESOLVED_TARGET / 3
    assert cfg.ref_spp == presets.DEFAULT_REF_MAX_SPP
    # peers and fixed counts only when asked for
    assert cli.config_from_args(_args(["my.toml", "--peers", "vtk"])).peers == ("vtk",)
    fixed = cli.config_from_args(_args(["my.toml", "--spp", "4096"]))
    assert fixed.ref_error is None and fixed.ref_spp == 4096
    both = cli.config_from_args(_args(["my.toml", "--spp", "1000", "--ref-error", "0.01"]))
    assert both.ref_error == 0.01 and both.ref_spp == 1000
    assert cli.config_from_args(_args(["--quick"])).ref_error is None


def test_default_matrix_sweeps_slices_and_spp():
    from bench import cli, presets
    from bench.config import SceneCase
    from bench.matrix import build_runs

    cfg = cli.config_from_args(_args(["tiny"]))
    cfg.backends = ("warp-cpu",)
    runs = build_runs([SceneCase("tiny", _tiny_scene(), "h")], cfg)
    for m in presets.MODES:
        assert sorted(r.settings_dict["slices"] for r in runs if r.method == m) == \
            list(presets.KNOB_VALUES["slices"]), m
    for m in presets.RIVALS:
        assert sorted(r.settings_dict["spp"] for r in runs if r.method == m) == \
            list(presets.KNOB_VALUES["spp"])
    assert {r.role for r in runs} == {"mode", "rival"}   # no peer, no full-pipeline twin


# --- the reference cache -----------------------------------------------------------
def test_cache_lives_in_the_user_cache_directory(monkeypatch, tmp_path):
    from measure import reference_cache as rc

    monkeypatch.setenv("VOLGI_CACHE", str(tmp_path / "mine"))
    assert rc.default_cache_dir() == tmp_path / "mine" / "reference"
    monkeypatch.delenv("VOLGI_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert rc.default_cache_dir() == tmp_path / "xdg" / "volgi" / "reference"
    monkeypatch.delenv("XDG_CACHE_HOME")
    d = rc.default_cache_dir()
    assert d.is_absolute() and d == Path.home() / ".cache" / "volgi" / "reference"


def test_pooled_chunks_equal_one_pass():
    """Chunks' means and standard errors, pooled, give the mean and standard error
    of all the samples at once (the path tracer's own estimators)."""
    from measure.reference_cache import _Pool

    rng = np.random.default_rng(3)
    x = rng.exponential(size=(200, 4, 5, 3))                 # samples x (H, W, 3)

    def estimate(s):
        n = len(s)
        return s.mean(0), np.sqrt(s.var(0, ddof=1) / n)

    pool = _Pool()
    for a, b in ((0, 16), (16, 48), (48, 200)):
        m, se = estimate(x[a:b])
        pool.add(m, se, b - a, 0.0)
    mean, se = pool.mean_std()
    m_all, se_all = estimate(x)
    np.testing.assert_allclose(mean, m_all, rtol=1e-6)
    np.testing.assert_allclose(se, se_all, rtol=1e-5)


def test_chunk_seeds_avoid_the_rows_seeds():
    from measure.reference_cache import chunk_seed
    seeds = {chunk_seed(0, s, c) for s in (0, 1) for c in range(200)}
    assert len(seeds) == 400 and not seeds & {1, 2}


def test_converged_reference_reaches_its_floor_with_progress(monkeypatch, tmp_path):
    """A real path tracer on a 12x12 sphere: it stops once its noise floor is under
    the target, says where it stands after each chunk (the time left once a
    compiled chunk has run), and is read back from the user cache."""
    pytest.importorskip("warp")
    import measure  # noqa: F401 - registers the backends
    from measure.metrics import noise_rel_l2
    from measure.reference_cache import converged_reference

    monkeypatch.setenv("VOLGI_CACHE", str(tmp_path))
    scene = _tiny_scene().with_render(max_depth=4)
    seen = []
    ref = converged_reference(scene, 0.08, max_spp=4096, backend="warp-cpu", progress=seen.append)
    floor = noise_rel_l2(ref.image, ref.std_error)
    assert ref.info["reached"] and ref.info["target_noise"] == 0.08 and floor <= 0.08
    assert ref.info["spp"] > 16 and ref.info["time_per_spp"] > 0
    assert [p.spp for p in seen] == sorted(p.spp for p in seen) and seen[-1].spp == ref.info["spp"]
    assert seen[0].seconds_left is None and all(p.seconds_left is not None for p in seen[2:])
    assert "noise floor" in seen[-1].line() and "left" in seen[-1].line()
    assert Path(ref.info["cache_path"]).parent == tmp_path / "reference"
    again = converged_reference(scene, 0.08, max_spp=4096, backend="warp-cpu")
    assert again.info["cache"] == "hit" and np.array_equal(again.image, ref.image)


# --- a real tiny default run ---------------------------------------------------------
def test_a_tiny_default_run_answers(tmp_path, monkeypatch, capsys):
    """``volgi bench`` through its CLI on a 12x12 slab: the reference converges to
    its floor, the rival records its spp, no peer runs, the report opens with the
    recommendation and the command prints it."""
    pytest.importorskip("pyoidn")
    from bench import cli

    monkeypatch.setenv("VOLGI_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "out"
    assert cli.main(["bench", "slab", "--size", "12x12", "--volume-res", "8",
                     "--methods", "shadowed", "pathtrace_oidn", "--backends", "warp-cpu",
                     "--sweep", "slices=8,16", "spp=1,4", "--repeat", "1", "--ref-error", "0.1",
                     "--spp", "2048", "--max-depth", "4", "--no-progress", "--no-features-check",
                     "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "bench: slab: For a budget of 1 % / 5 % / 10 % / 20 %" in printed
    rows = json.loads((out / "results.json").read_text())["rows"]
    pt = next(r for r in rows if r["method"] == "pathtrace" and r["role"] == "reference")
    assert pt["noise_rel_l2"] <= 0.1 and pt["spp"] > 16 and pt["time_per_spp"] > 0
    assert pt["settings"] == {"max_spp": 2048, "target_noise": 0.1, "max_depth": 4}
    rivals = [r for r in rows if r["role"] == "rival"]
    assert rivals and all(r["spp"] == r["settings"]["spp"] for r in rivals)
    assert not [r for r in rows if r["role"] == "peer"]
    report = (out / "report.md").read_text()
    first = [line for line in report.splitlines() if line.startswith("## ")][0]
    assert first == "## Which method for a budget"
    assert "For a budget of 1 % / 5 % / 10 % / 20 %" in report
    assert "? spp" not in report and "quick bench" not in report


def test_a_rival_row_names_its_spp_on_the_contact_sheet():
    from bench import contact
    row = {"role": "rival", "method": "pathtrace_oidn", "backend": "warp-cpu", "settings": {},
           "spp": 64}
    assert contact._title(row).endswith("64 spp")
    assert contact.rival_spp({**row, "settings": {"spp": 8}}) == 8


def test_verify_says_what_it_traces_and_shows_progress(tmp_path, monkeypatch, capsys):
    """``volgi render --max-error E --verify``: first what it will trace (pixels,
    the floor, the cap), then a line per chunk with the time left, on stderr;
    the reference goes to the user cache (here ``$VOLGI_CACHE``)."""
    pytest.importorskip("warp")
    from volgi_cli.main import main as volgi_main

    monkeypatch.setenv("VOLGI_CACHE", str(tmp_path / "cache"))
    monkeypatch.chdir(tmp_path)
    assert volgi_main(["render", "slab", "--max-error", "0.5", "--width", "16", "--height", "16",
                       "--verify", "-o", str(tmp_path / "slab.npy")]) == 0
    cap = capsys.readouterr()
    err = [line for line in cap.err.splitlines() if line.startswith("verify:")]
    assert err[0].startswith("verify: tracing pathtrace at 16x16 (256 pixels) until its noise "
                             "floor is 0.125") and "at most 16384 spp" in err[0]
    assert len(err) >= 2 and all("spp, noise floor" in line and "left" in line
                                 for line in err[1:])
    assert "verified: relative L2 " in cap.out
    assert list((tmp_path / "cache" / "reference").glob("*.npz"))
    assert not (tmp_path / ".cache").exists()       # nothing in the directory one stands in
