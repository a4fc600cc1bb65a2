"""The orbit study (:mod:`bench.orbit`): its geometry against closed forms, its
flicker against images whose changes are known, and a tiny run (3 frames of
16x16) through the harness, with a renderer that caches per light standing in
for one that reuses view-independent work."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from bench import orbit
from bench import study as bs
from volgi.scene_io import load_scene
from volgi.scenes import builtin_scenes


def _angle(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    c = np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b))
    return math.degrees(math.acos(np.clip(c, -1.0, 1.0)))


@pytest.mark.parametrize("name", ["cloud", "slab"])
def test_the_orbit_turns_the_camera_and_light_by_their_steps(name):
    """The camera keeps its distance to the target and turns ``camera_step``
    about its up axis each frame; the light turns ``light_step`` (slab's light
    runs along the up axis, so it turns about the camera's right axis)."""
    sc = load_scene(builtin_scenes()[name])
    frames = orbit.orbit_scenes(sc, 4, 6.0, 1.0)
    assert frames[0].camera == sc.camera and frames[0].light == sc.light
    off = [np.subtract(f.camera.position, f.camera.target) for f in frames]
    up = np.asarray(sc.camera.up, float)
    for a, b, f in zip(off, off[1:], frames[1:]):
        assert np.linalg.norm(b) == pytest.approx(np.linalg.norm(a), rel=1e-12)
        # the turn is about up: the component along it stays, the rest turns 6 degrees
        assert np.dot(a, up) == pytest.approx(np.dot(b, up), abs=1e-12)
        pa, pb = a - np.dot(a, up) * up, b - np.dot(b, up) * up
        assert _angle(pa, pb) == pytest.approx(6.0, abs=1e-9)
        assert np.linalg.norm(f.light.direction) == pytest.approx(1.0, abs=1e-12)
    for f0, f1 in zip(frames, frames[1:]):
        assert _angle(f0.light.direction, f1.light.direction) > 0.0
    still = orbit.orbit_scenes(sc, 3, 6.0, 0.0)
    assert all(f.light == sc.light for f in still)


def test_the_light_turns_one_degree_about_up_when_it_is_not_along_up():
    sc = load_scene(builtin_scenes()["cloud"])       # light (1, -1, 0) / sqrt 2
    f = orbit.frame_scene(sc, 1, 0.0, 1.0)
    d0, d1 = np.asarray(sc.light.direction), np.asarray(f.light.direction)
    assert d1[1] == pytest.approx(d0[1], abs=1e-12)  # the height along up is kept
    assert _angle(d0[[0, 2]], d1[[0, 2]]) == pytest.approx(1.0, abs=1e-9)


def test_flicker_is_zero_when_the_method_changes_as_the_reference_and_one_when_still():
    rng = np.random.default_rng(0)
    refs = [rng.random((4, 4, 3)) for _ in range(3)]
    bias = 0.3
    same, _ = orbit.flicker(refs, [r + bias for r in refs], [None] * 3)
    frozen, floors = orbit.flicker(refs, [refs[0]] * 3, [None] * 3)
    assert same == pytest.approx([0.0, 0.0], abs=1e-12)   # a constant bias does not flicker
    assert frozen[0] == pytest.approx(1.0)                 # no change where the light changed
    assert floors == [None, None]
    se = [np.full((4, 4, 3), 0.01)] * 3
    _, floors = orbit.flicker(refs, refs, se)
    d = refs[1] - refs[0]                                  # sqrt(2) * 0.01 a pixel over ||d||
    assert floors[0] == pytest.approx(math.sqrt(2) * 0.01 * math.sqrt(d.size)
                                      / np.linalg.norm(d))


def test_reused_reads_the_infos_cache_flags():
    assert orbit.reused({"cached": True, "solve": {"photon_pass": "cached"}, "x": 1}) \
        == ["cached", "solve.photon_pass"]
    assert orbit.reused({"cached": False, "photon_pass": "built", "method": "cached_not"}) == []


def test_the_methods_come_from_the_registry():
    from volgi.registry import METHODS
    ms = orbit.orbit_methods("warp-cpu")
    assert "pathtrace_oidn" in ms and "multiple" in ms
    assert not any(METHODS[m].is_ground_truth for m in ms)


def test_a_tiny_orbit_through_the_harness(tmp_path, monkeypatch):
    """3 frames of 16x16 on cloud for two methods; the renderer is wrapped so
    that a render under a light seen before says ``cached`` (as a method whose
    grid is keyed on light and medium does): the still orbit reuses it on
    every frame after the first, the moving one only on its first frame (the
    still orbit's light), and the warm-up (the reversed light) hands the orbit
    nothing."""
    real, seen = orbit.render, set()

    def caching_render(scene, method, *a, **k):
        res = real(scene, method, *a, **k)
        key = (method, scene.light.direction)
        res.info["cached"] = key in seen
        seen.add(key)
        return res

    monkeypatch.setattr(orbit, "render", caching_render)
    monkeypatch.setattr(orbit, "DEFAULT_CACHE_DIR", tmp_path / "refs")
    monkeypatch.setattr(orbit.references, "__defaults__", (tmp_path / "refs",))
    out = tmp_path / "out"
    argv = ["--out", str(out), "--backend", "warp-cpu", "--scenes", "cloud", "--frames", "3",
            "--size", "16", "--ref-spp", "16", "--slices", "16", "--light-buffer", "16",
            "--methods", "shadowed,pathtrace_oidn", "--rival-spp", "1"]
    assert bs.main(orbit.STUDY, argv) == 0
    rows = {(r["orbit"], r["method"]): r for r in
            json.loads((out / "orbit.json").read_text())["rows"]}
    assert set(rows) == {(o, m) for o in orbit.ORBITS for m in ("shadowed", "pathtrace_oidn")}
    for (o, m), r in rows.items():
        assert r["frames"] == 3 and len(r["frame_rel_l2"]) == 3 and len(r["frame_flicker"]) == 2
        assert r["total_s"] == pytest.approx(sum(r["frame_s"]))
        assert r["per_frame_s"] == pytest.approx(r["total_s"] / 3)
        assert all(math.isfinite(x) and x > 0 for x in r["frame_rel_l2"] + r["frame_flicker"])
        # the moving orbit's first frame is under the still orbit's light, rendered before
        assert r["reused_at"] == ([1, 2] if o == "still" else [0]), (o, m)
    assert rows[("moving", "shadowed")]["light_step"] == 1.0
    assert rows[("still", "shadowed")]["light_step"] == 0.0
    assert len(list((tmp_path / "refs").glob("cloud-pathtrace-*.npz"))) == 5   # 3 + 2 new lights


def test_bad_flags_are_one_line(capsys):
    assert bs.main(orbit.STUDY, ["--list", "--scenes", "nowhere"]) == 2
    assert "--scenes: no built-in scene nowhere" in capsys.readouterr().err
    assert bs.main(orbit.STUDY, ["--list", "--backend", "warp-cpu", "--methods", "pathtrace"]) == 2
    assert "--methods: pathtrace not among" in capsys.readouterr().err


def test_options_parse_and_bad_ones_are_one_line(capsys):
    assert bs.parse_options(["photon_grid:refresh=0.25", "photon_grid:lobe=false",
                                "photon_grid:photons=4096"]) == \
        {"photon_grid": {"refresh": 0.25, "lobe": False, "photons": 4096}}
    assert bs.main(orbit.STUDY, ["--list", "--backend", "warp-cpu", "--option", "refresh=1"]) == 2
    assert "--option: expected METHOD:KEY=VALUE" in capsys.readouterr().err
    assert bs.main(orbit.STUDY, ["--list", "--backend", "warp-cpu", "--option", "nope:a=1"]) == 2
    assert "--option: nope is not an orbit method" in capsys.readouterr().err


def test_the_photon_grid_refreshes_a_subset_under_the_moving_light(tmp_path, monkeypatch):
    """photon_grid with refresh 1/2 (4 frames, a real render): the still orbit
    builds its grid on frame 0 and reuses it on frames 1-3; the moving orbit
    (the light differs every frame, so nothing can be ``cached``) builds on
    frame 0 and re-traces one of its two photon subsets on each of frames 1-3
    (``refreshed``: Elek's scheme). The warm-up's light is forgotten before
    either, so neither frame 0 blends it in."""
    monkeypatch.setattr(orbit, "DEFAULT_CACHE_DIR", tmp_path / "refs")
    monkeypatch.setattr(orbit.references, "__defaults__", (tmp_path / "refs",))
    out = tmp_path / "out"
    argv = ["--out", str(out), "--backend", "warp-cpu", "--scenes", "sphere", "--frames", "4",
            "--size", "12", "--ref-spp", "4", "--slices", "16", "--light-buffer", "16",
            "--methods", "photon_grid", "--option", "photon_grid:refresh=0.5",
            "--option", "photon_grid:photons=2048"]
    assert bs.main(orbit.STUDY, argv) == 0
    rows = {r["orbit"]: r for r in json.loads((out / "orbit.json").read_text())["rows"]}
    assert rows["still"]["reused_at"] == [1, 2, 3]
    assert rows["moving"]["reused_at"] == [1, 2, 3]
    assert rows["moving"]["reused_keys"] == ["photon_pass"]
    assert rows["moving"]["options"] == {"refresh": 0.5, "photons": 2048}
