"""Scene files: every built-in loads; each validation rule raises one line that
names the file and the key; volume files are checked for content."""
from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest

from volgi.registry import METHODS
from volgi.scene_io import SceneError, load_scene, scene_from_dict
from volgi.scenes import builtin_scenes, scene_path
from volgi.volumes import load_volume

BASE = {
    "volume": {"source": "sphere", "resolution": 8},
    "medium": {"density_scale": 2.0, "albedo": 0.9, "phase": {"type": "hg", "g": 0.5}},
    "light": {"direction": [0.0, -2.0, 0.0], "irradiance": 1.0},
    "camera": {"type": "perspective", "position": [0.0, 0.0, 4.0], "target": [0, 0, 0],
               "up": [0, 1, 0], "fov": 40, "width": 16, "height": 8},
    "render": {"method": "shadowed", "slices": 8},
}


def _with(**changes) -> dict:
    """BASE with ``section.key = value`` changes (None deletes the key)."""
    d = copy.deepcopy(BASE)
    for dotted, value in changes.items():
        section, key = dotted.split("__")
        d.setdefault(section, {})
        if value is None:
            d[section].pop(key, None)
        else:
            d[section][key] = value
    return d


def _error(d: dict, path="scenes/x.toml") -> str:
    with pytest.raises(SceneError) as info:
        scene_from_dict(d, path)
    msg = str(info.value)
    assert "\n" not in msg
    return msg


def _write(tmp_path: Path, text: str, name="s.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


# ---------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(builtin_scenes()))
def test_builtin_scene_loads(name):
    scene = load_scene(scene_path(name))
    assert scene.name == name
    assert scene.render.method in METHODS
    assert scene.description
    assert math.isclose(math.hypot(*scene.light.direction), 1.0)


def test_builtin_scenes_present():
    assert {"cloud", "wax_back", "wax_front", "head", "frog", "slab", "sphere"} <= set(
        builtin_scenes())


def test_builtin_lighting_conventions():
    """'Lit from behind' means the light travels towards the camera."""
    def dot_view_light(name):
        s = load_scene(scene_path(name))
        d_v = np.subtract(s.camera.target, s.camera.position)
        return float(np.dot(d_v, s.light.direction))
    assert dot_view_light("wax_back") < 0
    assert dot_view_light("wax_front") > 0
    cloud = load_scene(scene_path("cloud"))
    np.testing.assert_allclose(cloud.light.direction, np.array([1, -1, 0]) / math.sqrt(2))


def test_base_scene_normalised():
    s = scene_from_dict(BASE, "scenes/x.toml")
    assert s.light.direction == (0.0, -1.0, 0.0)
    assert s.medium.albedo == (0.9, 0.9, 0.9)
    assert s.light.irradiance == (1.0, 1.0, 1.0)
    assert s.volume.resolution == (8, 8, 8)
    assert s.name == "x"


def test_scene_path_unknown_suggests():
    with pytest.raises(SceneError, match="did you mean 'cloud'"):
        scene_path("clowd")


# ---- validation rules: one line naming the file and the key ---------------

@pytest.mark.parametrize("changes, key, fragment", [
    ({"medium__density_scale": -1.0}, "medium.density_scale", ">= 0"),
    ({"medium__density_scale": "a"}, "medium.density_scale", "a number"),
    ({"medium__albedo": [1.2, 0, 0]}, "medium.albedo", "expected 3 numbers in [0, 1]"),
    ({"medium__albedo": [0.5, 0.5]}, "medium.albedo", "3 numbers"),
    ({"medium__albedo": True}, "medium.albedo", "3 numbers"),
    ({"medium__extinction": [1, 0, 1]}, "medium.extinction", "> 0"),
    ({"medium__phase": {"type": "hg", "g": 1.0}}, "medium.phase.g", "(-1, 1)"),
    ({"medium__phase": {"type": "hg", "g": -1.5}}, "medium.phase.g", "(-1, 1)"),
    ({"medium__phase": {"type": "mie_hazy", "g": 0.5}}, "medium.phase.g", "not used"),
    ({"medium__phase": {"type": "gauss"}}, "medium.phase.type", "unknown value"),
    ({"medium__phase": {"g": 0.2}}, "medium.phase.type", "missing"),
    ({"medium__phase": {"type": "mix", "weight": 0.5, "a": {"type": "hg", "g": 0.9}}},
     "medium.phase.b", "missing"),
    ({"medium__phase": {"type": "mix", "weight": 0.5, "a": {"type": "hg", "g": 0.9},
                        "b": {"type": "hg", "g": 2}}}, "medium.phase.b.g", "(-1, 1)"),
    ({"medium__phase": {"type": "mix", "weight": 1.5, "a": "isotropic", "b": "mie_hazy"}},
     "medium.phase.weight", "[0, 1]"),
    ({"medium__indirect": "transport"}, "medium.transport_colour", "required"),
    ({"medium__indirect": "scatter"}, "medium.indirect", "unknown value"),
    ({"medium__emission": [-1, 0, 0]}, "medium.emission", ">= 0"),
    ({"light__direction": [0, 0, 0]}, "light.direction", "non-zero"),
    ({"light__direction": [0, 1]}, "light.direction", "3 numbers"),
    ({"light__irradiance": [1, -1, 1]}, "light.irradiance", ">= 0"),
    ({"light__type": "point"}, "light.type", "unknown value"),
    ({"camera__position": [0, 0, 0]}, "camera.target", "different from camera.position"),
    ({"camera__up": [0, 0, 2]}, "camera.up", "not parallel"),
    ({"camera__up": [0, 0, 0]}, "camera.up", "non-zero"),
    ({"camera__fov": 180}, "camera.fov", "(0, 180)"),
    ({"camera__fov": 0}, "camera.fov", "(0, 180)"),
    ({"camera__width": 0}, "camera.width", ">= 1"),
    ({"camera__height": 2.5}, "camera.height", "an integer"),
    ({"camera__type": "fisheye"}, "camera.type", "unknown value"),
    ({"camera__extent": 2.0}, "camera.extent", "orthographic"),
    ({"render__slices": 0}, "render.slices", ">= 1"),
    ({"render__light_buffer": 0}, "render.light_buffer", ">= 4"),
    ({"render__taps": 0}, "render.taps", ">= 1"),
    ({"render__cone_angle": 90}, "render.cone_angle", "[0, 90)"),
    ({"render__method": "multipel"}, "render.method", "did you mean 'multiple'"),
    ({"render__jitter": "random"}, "render.jitter", "unknown value"),
    ({"render__blur": "both"}, "render.blur", "unknown value"),
    ({"render__surface_shading": 1.5}, "render.surface_shading", "[0, 1]"),
    ({"render__background": [0, 0, -1]}, "render.background", ">= 0"),
    ({"render__precision": "float64"}, "render.precision", "unknown value"),
    ({"render__sampler": "nearest"}, "render.sampler", "unknown value"),
    ({"render__spp": 0}, "render.spp", ">= 1"),
    ({"render__step": -0.1}, "render.step", ">= 0"),
    ({"volume__resolution": 0}, "volume.resolution", "an integer >= 1"),
    ({"volume__resolution": [8, 8]}, "volume.resolution", "3 integers"),
    ({"volume__size": [2, 0, 2]}, "volume.size", "> 0"),
    ({"volume__source": "spere"}, "volume.source", "did you mean 'sphere'"),
    ({"volume__source": 3}, "volume.source", "a string"),
    ({"volume__downsample": 2}, "volume.downsample", "only for file"),
    ({"volume__array": "density"}, "volume.array", "only for VTK"),
])
def test_validation_rule(changes, key, fragment):
    msg = _error(_with(**changes))
    assert msg.startswith(f"scenes/x.toml: {key}: "), msg
    assert fragment in msg, msg


def test_error_message_shape():
    msg = _error(_with(medium__albedo=[1.2, 0, 0]))
    assert msg == "scenes/x.toml: medium.albedo: expected 3 numbers in [0, 1], got [1.2, 0, 0]"


def test_cone_angle_and_ortho_extent():
    d = _with(camera__type="orthographic", camera__fov=None, camera__extent=3.0)
    assert scene_from_dict(d).camera.extent == 3.0
    msg = _error(_with(camera__type="orthographic", camera__fov=None, camera__extent=0))
    assert "camera.extent" in msg


def test_missing_volume_section():
    d = copy.deepcopy(BASE)
    del d["volume"]
    assert _error(d).startswith("scenes/x.toml: volume: ")


def test_unknown_section_did_you_mean():
    d = copy.deepcopy(BASE)
    d["mediun"] = {}
    msg = _error(d)
    assert msg.startswith("scenes/x.toml: mediun: unknown section")
    assert "did you mean 'medium'" in msg


def test_unknown_key_did_you_mean():
    msg = _error(_with(medium__albdo=0.5))
    assert msg.startswith("scenes/x.toml: medium.albdo: unknown key")
    assert "did you mean 'albedo'" in msg
    msg = _error(_with(medium__phase={"type": "hg", "gg": 0.5}))
    assert "medium.phase.gg" in msg and "did you mean 'g'" in msg


def test_transfer_validation():
    d = _with()
    d["transfer"] = {"density": [[0.5, 1.0], [0.2, 0.0]]}
    assert "transfer.density: expected control points sorted by s" in _error(d)
    d["transfer"] = {"albedo": [[0.0, 1.2, 0.0, 0.0]]}
    assert "transfer.albedo[0]" in _error(d)
    d["transfer"] = {"density": [[0.0]]}
    assert "transfer.density[0]" in _error(d)
    d["transfer"] = {"labels": {"x": {"density": 1.0}}}
    assert "transfer.labels.x" in _error(d)
    d["transfer"] = {"labels": {"3": {"density": -1.0}}}
    assert "transfer.labels.3.density" in _error(d)
    d["transfer"] = {"labels": {"3": {"albedo": [2, 0, 0]}}}
    assert "transfer.labels.3.albedo" in _error(d)
    d["transfer"] = {"labels": {"3": {"densty": 1.0}}}
    assert "did you mean 'density'" in _error(d)
    d["transfer"] = {"labels": {"1": {}}, "density": [[0, 0], [1, 1]]}
    assert "transfer.density" in _error(d)


def test_labels_parsed_as_ints():
    d = _with()
    d["transfer"] = {"labels": {"3": {"density": 0.5, "albedo": [0.1, 0.2, 0.3]}, "1": {}}}
    s = scene_from_dict(d)
    assert list(s.transfer.labels) == [1, 3]
    assert s.transfer.labels[3] == (0.5, (0.1, 0.2, 0.3), (0.0, 0.0, 0.0))
    assert s.transfer.labels[1][1] == s.medium.albedo


def test_transport_and_mix_phase():
    d = _with(medium__indirect="transport", medium__transport_colour=[0.9, 0.5, 0.3],
              medium__phase={"type": "mix", "weight": 0.7, "a": {"type": "hg", "g": 0.8},
                             "b": "mie_murky"})
    s = scene_from_dict(d)
    assert s.medium.transport_colour == (0.9, 0.5, 0.3)
    assert s.medium.phase.type == "mix" and s.medium.phase.a.g == 0.8
    assert s.medium.phase.b.type == "mie_murky"


# ---- TOML files and paths --------------------------------------------------


def test_invalid_toml(tmp_path):
    p = _write(tmp_path, "[volume\nsource = 1")
    with pytest.raises(SceneError, match=r"invalid TOML") as info:
        load_scene(p)
    assert str(p) in str(info.value) and "\n" not in str(info.value)


def test_missing_scene_file(tmp_path):
    with pytest.raises(SceneError, match="does not exist"):
        load_scene(tmp_path / "nope.toml")


def test_error_names_toml_file(tmp_path):
    p = _write(tmp_path, '[volume]\nsource = "sphere"\n[medium]\nalbedo = [1.2, 0, 0]\n')
    with pytest.raises(SceneError) as info:
        load_scene(p)
    assert str(info.value).startswith(f"{p}: medium.albedo: expected 3 numbers in [0, 1]")


def test_relative_volume_path(tmp_path, monkeypatch):
    (tmp_path / "data").mkdir()
    np.save(tmp_path / "data" / "v.npy", np.ones((2, 3, 4), dtype=np.float32))
    p = _write(tmp_path, '[volume]\nsource = "data/v.npy"\n')
    monkeypatch.chdir("/")
    s = load_scene(p)
    assert s.volume.path == (tmp_path / "data" / "v.npy").resolve()
    v = load_volume(s)
    assert v.scalar.shape == (2, 3, 4)


def test_missing_volume_file(tmp_path):
    p = _write(tmp_path, '[volume]\nsource = "missing.npy"\n')
    with pytest.raises(SceneError) as info:
        load_scene(p)
    msg = str(info.value)
    assert msg.startswith(f"{p}: volume.source: ") and "missing.npy" in msg
    assert "does not exist" in msg


@pytest.mark.parametrize("array, fragment", [
    (np.ones((4, 4), dtype=np.float32), "3-D"),
    (np.full((2, 2, 2), np.nan, dtype=np.float32), "NaN"),
    (np.array([[[1.0, np.inf]]], dtype=np.float64), "inf"),
    (-np.ones((2, 2, 2)), "non-negative"),
    (np.zeros((0, 2, 2)), "non-empty"),
])
def test_bad_volume_content(tmp_path, array, fragment):
    np.save(tmp_path / "bad.npy", array)
    p = _write(tmp_path, '[volume]\nsource = "bad.npy"\n')
    s = load_scene(p)  # the content is only read by load_volume
    with pytest.raises(SceneError) as info:
        load_volume(s)
    msg = str(info.value)
    assert msg.startswith(f"{p}: volume.source: "), msg
    assert "bad.npy" in msg and fragment in msg and "\n" not in msg


def test_unreadable_volume_file(tmp_path):
    (tmp_path / "junk.npy").write_bytes(b"not a numpy file")
    p = _write(tmp_path, '[volume]\nsource = "junk.npy"\n')
    with pytest.raises(SceneError, match=r"volume\.source: cannot read"):
        load_volume(load_scene(p))


def test_vti_volume_file(tmp_path):
    """A VTK image keeps its spacing: 4 x 2 x 2 points at spacing (1, 1, 2)."""
    pv = pytest.importorskip("pyvista")
    grid = pv.ImageData(dimensions=(4, 2, 2), spacing=(1.0, 1.0, 2.0))
    values = np.arange(16, dtype=np.float32)
    grid.point_data["density"] = values
    grid.point_data["other"] = values * 2
    grid.set_active_scalars("density")
    grid.save(tmp_path / "v.vti")
    p = _write(tmp_path, '[volume]\nsource = "v.vti"\narray = "other"\n')
    v = load_volume(load_scene(p))
    assert v.scalar.shape == (2, 2, 4)
    np.testing.assert_array_equal(v.scalar[1, 0, :], 2 * values[8:12])  # x fastest
    np.testing.assert_allclose(v.box_max, (1.0, 0.5, 1.0))  # extents 4, 2, 4 -> longest 2
    p2 = _write(tmp_path, '[volume]\nsource = "v.vti"\narray = "nope"\n', "s2.toml")
    with pytest.raises(SceneError, match="no array 'nope'"):
        load_volume(load_scene(p2))


# ---- the schema: one table validates the files and writes the reference page


ROOT = Path(__file__).resolve().parents[1]


def test_scene_format_page_is_current():
    """docs/SCENE_FORMAT.md is what the schema generates: regenerate it with
    ``python -m volgi.scene_schema`` after changing the table or a default."""
    from volgi.scene_schema import REFERENCE_PAGE, format_reference
    assert REFERENCE_PAGE == ROOT / "docs" / "SCENE_FORMAT.md"
    committed = REFERENCE_PAGE.read_text(encoding="utf-8")
    assert committed == format_reference(), (
        "docs/SCENE_FORMAT.md is stale: run .venv/bin/python -m volgi.scene_schema")


def test_scene_schema_command_writes_and_checks_the_page(tmp_path):
    import subprocess
    import sys
    from volgi.scene_schema import format_reference
    out = tmp_path / "page.md"
    run = lambda *a: subprocess.run([sys.executable, "-m", "volgi.scene_schema", *a],  # noqa: E731
                                    cwd=ROOT, capture_output=True, text=True)
    assert run("--output", str(out)).returncode == 0
    assert out.read_text(encoding="utf-8") == format_reference()
    assert [p.name for p in tmp_path.iterdir()] == ["page.md"]   # no temporary file left
    assert run("--check", "--output", str(out)).returncode == 0
    out.write_text("stale\n")
    assert run("--check", "--output", str(out)).returncode == 1


def test_schema_names_every_dataclass_field():
    """Every field a scene file can set has a key in the table, and every key
    of a section is a field of that section's dataclass."""
    import dataclasses
    from volgi.scene_schema import SECTION_TYPES, keys_in
    internal = {"": {"volume", "medium", "light", "camera", "render", "transfer", "path"},
                "volume": {"path"}}
    for section, cls in SECTION_TYPES.items():
        fields = {f.name for f in dataclasses.fields(cls)} - internal.get(section, set())
        names = set(keys_in(section)) - ({"volume", "transfer", "medium", "light", "camera",
                                          "render"} if section == "" else set())
        assert names == fields, section


def test_defaults_come_from_the_dataclasses():
    from volgi.scene import CameraSpec, LightSpec, MediumSpec, RenderSpec, TransferSpec
    s = scene_from_dict({"volume": {"source": "sphere"}})
    assert s.render == RenderSpec() and s.camera == CameraSpec() and s.light == LightSpec()
    assert s.medium == MediumSpec() and s.transfer == TransferSpec()
    mix = scene_from_dict(_with(medium__phase={"type": "mix", "a": "isotropic", "b": "mie_hazy"}))
    from volgi.scene import PhaseSpec
    assert mix.medium.phase.weight == PhaseSpec().weight == 0.5


def test_unknown_key_lists_come_from_the_schema():
    from volgi.scene_schema import keys_in
    for section in ("volume", "medium", "light", "camera", "render"):
        for name in keys_in(section):
            msg = _error(_with(**{f"{section}__{name}x": 1}))
            assert f"{section}.{name}x: unknown key" in msg, msg


def test_head_ships_without_surface_shading_and_its_shaded_variant_loads():
    """Issue 28: the built-in head's rings come with surface_shading; the shaded
    look is an example file beside the built-ins, not one of them."""
    from volgi.scenes import scenes_dir
    head = load_scene(builtin_scenes()["head"])
    shaded = load_scene(scenes_dir() / "variants" / "head_shaded.toml")
    assert head.render.surface_shading == 0.0 and shaded.render.surface_shading == 0.5
    assert "head_shaded" not in builtin_scenes() and shaded.name == "head_shaded"
    assert shaded.volume == head.volume and shaded.transfer == head.transfer
