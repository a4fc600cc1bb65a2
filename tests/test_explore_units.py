"""The explorer's parts without a browser: merged path-tracer batches, the
page's settings and the scenes it may read."""
from __future__ import annotations

import math

import numpy as np
import pytest

from volgi.scenes import builtin_scenes
from volgi_explore.accumulate import Accumulator
from volgi_explore.errors import error_line
from volgi_explore.settings import (SceneBook, build_scene, light_angles, orbit_angles,
                                    parse_settings)

BASE = dict(scene="sphere", method="shadowed", backend="numpy", size=32)


def test_batches_merge_to_the_pooled_mean_and_standard_error():
    """Closed form: batches of 3, 4 and 5 samples merged equal the mean and the
    standard error (ddof 1) of all 12 samples at once."""
    rng = np.random.default_rng(7)
    x = rng.gamma(2.0, 0.5, size=(12, 2, 3, 3))
    acc = Accumulator()
    for part in np.split(x, [3, 7]):
        acc.add(part.mean(0), part.std(0, ddof=1) / math.sqrt(len(part)), len(part))
    assert acc.n == 12
    np.testing.assert_allclose(acc.image, x.mean(0), rtol=1e-6)
    np.testing.assert_allclose(acc.std_error, x.std(0, ddof=1) / math.sqrt(12), rtol=1e-5)
    expected = np.linalg.norm(x.std(0, ddof=1) / math.sqrt(12)) / np.linalg.norm(x.mean(0))
    assert acc.noise == pytest.approx(expected, rel=1e-5)


def test_one_sample_has_no_standard_error():
    acc = Accumulator()
    acc.add(np.ones((1, 1, 3)), None, 1)
    assert acc.std_error is None and acc.noise == math.inf


@pytest.mark.parametrize("name", list(builtin_scenes()))
def test_the_scenes_own_light_and_view_round_trip_through_the_angles(name):
    book = SceneBook()
    base = book.load(name)
    az, el = light_angles(base)
    oaz, oel = orbit_angles(base)
    s = build_scene(parse_settings(dict(BASE, scene=name, light=dict(azimuth=az, elevation=el),
                                        orbit=dict(azimuth=oaz, elevation=oel))), base)
    np.testing.assert_allclose(s.light.direction, base.light.direction, atol=1e-12)
    np.testing.assert_allclose(s.camera.position, base.camera.position, atol=1e-9)


def test_knobs_apply_only_where_the_method_sweeps_them():
    st = parse_settings(dict(BASE, method="emission_absorption", slices=24, light_buffer=64,
                             taps=3, spp=9))
    assert dict(st.knobs) == {"slices": 24}      # its registry entry sweeps slices alone
    s = build_scene(st, SceneBook().load("sphere"))
    assert (s.render.slices, s.camera.width, s.render.light_buffer) == (24, 32, 128)


@pytest.mark.parametrize("raw, key", [
    (dict(BASE, method="nope"), "method: expected one of"),
    (dict(BASE, backend="gpu"), "backend: expected one of"),
    (dict(BASE, size="big"), "size: expected a positive integer"),
    (dict(BASE, size=0), "size: expected a positive integer"),
    (dict(BASE, slices=float("nan")), "slices: expected a positive integer"),
    (dict(BASE, light=dict(azimuth=0, elevation=91)), "light.elevation"),
    (dict(BASE, orbit=dict(azimuth=0)), "orbit: expected {azimuth, elevation}"),
    (dict(BASE, exposure=-1), "exposure: expected a positive number"),
    (dict(BASE, scene=""), "scene: expected"),
])
def test_bad_settings_are_one_line_errors(raw, key):
    with pytest.raises(ValueError) as e:
        parse_settings(raw)
    line = error_line(e.value)
    assert key in line and line.startswith("volgi: error: ") and "\n" not in line


def test_an_impossible_setting_is_refused_before_rendering():
    st = parse_settings(dict(BASE, slices=2 ** 40))
    with pytest.raises(ValueError, match="slices"):
        build_scene(st, SceneBook().load("sphere"))


def test_only_builtins_and_named_toml_files_are_read(tmp_path):
    secret = tmp_path / "secret.txt"
    secret.write_text("not a scene")
    book = SceneBook()
    with pytest.raises(ValueError, match="ending in .toml"):
        book.load(str(secret))
    assert book.named == []
    missing = tmp_path / "missing.toml"
    with pytest.raises(ValueError, match="does not exist"):
        book.load(str(missing))


def test_pareto_points_of_a_bench_folder():
    """The committed quick bench: along the front the error falls as the time
    grows, and every point off it is dominated by a point on it."""
    from pathlib import Path

    from bench.report_html import load_rows, pareto_points

    rows = load_rows(Path(__file__).resolve().parents[1] / "bench" / "results" / "cpu_quick")
    pts = pareto_points(rows, "cloud")
    front = sorted((p for p in pts if p["front"]), key=lambda p: p["time_ms"])
    assert len(pts) > 10 and len(front) >= 2
    assert all(a["rel_l2"] > b["rel_l2"] for a, b in zip(front, front[1:]))
    for p in pts:
        if not p["front"]:
            assert any(f["time_ms"] <= p["time_ms"] and f["rel_l2"] <= p["rel_l2"] for f in front)
