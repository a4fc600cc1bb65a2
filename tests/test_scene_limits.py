"""Extremes refused at load (issue 11): counts, sizes, directions and file
troubles, each in one line naming the file and the key."""
from __future__ import annotations

import math

import numpy as np
import pytest

from volgi.scene_io import SceneError, load_scene, scene_from_dict
from volgi.volumes import load_volume

from .test_scene_io import BASE, _error, _with, _write

# ---- issue 11: extremes refused at load, in one line naming the file and the key
#
# Physical expectation or refusal: a count past what the backends can count
# (int32) or a size past what the machine can hold is refused before anything
# is allocated, naming the key; a direction of any scale is a direction.


@pytest.mark.parametrize("changes, key, fragment", [
    ({"render__max_depth": 2 ** 40}, "render.max_depth", "<= 2147483647"),
    ({"render__max_depth": 2 ** 31}, "render.max_depth", "int32"),
    ({"render__max_depth": 2 ** 32 + 64}, "render.max_depth", "got 4294967360"),
    ({"render__spp": 2 ** 31}, "render.spp", "<= 2147483647"),
    ({"render__seed": 2 ** 40}, "render.seed", "<= 2147483647"),
    ({"render__taps": 10 ** 9}, "render.taps", "<= 256"),
    ({"render__slices": 10 ** 9}, "render.slices", "<= 65536"),
    ({"render__slices": 1e23}, "render.slices", "got 1e+23 (a float in TOML)"),
    ({"render__slices": 64.0}, "render.slices", "(a float in TOML; write 64)"),
    ({"render__light_buffer": 100000}, "render.light_buffer", "<= 46340"),
    ({"render__step": 1e-9}, "render.step", "at most 65536 samples along the box diagonal"),
    ({"camera__width": 2 ** 31}, "camera.width", "<= 2147483647"),
    ({"medium__density_scale": 1e39}, "medium.density_scale", "<= 3.4028235e+38"),
    ({"medium__emission": 1e39}, "medium.emission", "<= 1e+30"),
    ({"light__irradiance": [1e39, 1, 1]}, "light.irradiance", "<= 1e+30"),
    ({"light__ambient": 1e31}, "light.ambient", "<= 1e+30"),
    ({"render__background": 1e39}, "render.background", "<= 1e+30"),
    ({"medium__extinction": [1e39, 1, 1]}, "medium.extinction", "<= 3.4028235e+38"),
])
def test_limit_refused_at_load(changes, key, fragment):
    msg = _error(_with(**changes))
    assert msg.startswith(f"scenes/x.toml: {key}: "), msg
    assert fragment in msg, msg


@pytest.mark.parametrize("changes", [
    {"render__max_depth": 2 ** 31 - 1}, {"render__taps": 256}, {"render__slices": 65536},
    {"render__step": 1e-4}, {"render__seed": 2 ** 31 - 1}, {"light__irradiance": 1e30}])
def test_limit_itself_is_accepted(changes):
    scene_from_dict(_with(**changes))


def test_huge_values_refused_without_a_warning():
    """density_scale = 1e39 used to print a RuntimeWarning (float32 overflow in
    a cast) before its message: it is refused before any array is made."""
    import warnings
    for changes in ({"medium__density_scale": 1e39}, {"medium__emission": 1e39},
                    {"light__irradiance": 1e39}):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            _error(_with(**changes))


def test_density_scale_times_density_past_float32_refused(tmp_path):
    """Each value fits, their product does not: prepare_medium refuses it
    naming medium.density_scale, with no RuntimeWarning."""
    import warnings
    from volgi.transfer_functions import prepare_medium
    d = _with(medium__density_scale=1e38)
    d["transfer"] = {"density": [[0.0, 0.0], [1.0, 10.0]]}
    scene = scene_from_dict(d, "scenes/x.toml")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(SceneError) as info:
            prepare_medium(scene)
    msg = str(info.value)
    assert msg.startswith(f"{scene.path}: medium.density_scale: density_scale x density "
                          "reaches 1e+39"), msg


def test_volume_resolution_refused_with_a_memory_estimate():
    msg = _error(_with(volume__resolution=100000))
    assert msg.startswith("scenes/x.toml: volume.resolution: 100000^3 voxels need at least "
                          "1.6e+16 bytes"), msg
    assert "the limit is" in msg and "this machine's memory" in msg


def test_image_far_too_large_refused_naming_the_key():
    msg = _error(_with(camera__width=100000, camera__height=100000))
    assert msg.startswith("scenes/x.toml: camera.width: 100000 x 100000 pixels "), msg


def test_check_memory_estimate_and_names():
    """The estimate is the documented bytes per element; a key can be named by
    the CLI flag that set it."""
    from volgi.limits import (BYTES_PER_PIXEL, BYTES_PER_SLICE, BYTES_PER_TEXEL,
                              BYTES_PER_VOXEL, check_memory)
    s = scene_from_dict(_with(camera__width=16, camera__height=8, render__slices=8,
                              render__light_buffer=128), "scenes/x.toml")
    total = check_memory(s)
    assert total == (8 ** 3 * BYTES_PER_VOXEL + 16 * 8 * BYTES_PER_PIXEL
                     + 128 ** 2 * BYTES_PER_TEXEL + 8 * BYTES_PER_SLICE)
    with pytest.raises(SceneError) as info:
        check_memory(s, limit_bytes=1000, names={"render.light_buffer": "--light-buffer"})
    assert str(info.value) == (f"{s.path}: --light-buffer: 128 x 128 texels need at least "
                               "5.2e+05 bytes (5.4e+05 in all); the limit is 1e+03 bytes")
    assert check_memory(s, "emission_absorption") < total   # no light buffer to hold


def test_check_limits_after_overrides():
    """What the CLI's flags change is checked by the same rules."""
    from volgi.scene_io import check_limits
    s = scene_from_dict(BASE, "scenes/x.toml")
    check_limits(s)
    with pytest.raises(SceneError, match=r"^\S+/scenes/x.toml: --slices: expected an integer "
                                         r">= 1 and <= 65536"):
        check_limits(s.with_render(slices=10 ** 9), names={"render.slices": "--slices"})
    with pytest.raises(SceneError, match=r"^cli: camera.width: "):
        check_limits(s.with_camera(width=100000, height=100000), where="cli")
    with pytest.raises(SceneError, match=r"camera.width: "):
        check_limits(s.with_camera(width=100000, height=100000))
    with pytest.raises(SceneError, match=r"render.step: expected a step >= "):
        check_limits(s.with_render(step=1e-9))


@pytest.mark.parametrize("direction, unit", [
    ([1e200, 1e200, 0.0], (2 ** -0.5, 2 ** -0.5, 0.0)),
    ([1e-300, 0.0, 0.0], (1.0, 0.0, 0.0)),
    ([0.0, -2.0, 0.0], (0.0, -1.0, 0.0)),
    ([1.7e308, -1.7e308, 1.7e308], (3 ** -0.5, -3 ** -0.5, 3 ** -0.5)),
])
def test_light_direction_of_any_scale_normalised(direction, unit):
    """A direction has no length: [1e200, 1e200, 0] used to overflow the norm
    and render black; it is the unit vector (1, 1, 0) / sqrt(2)."""
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        s = scene_from_dict(_with(light__direction=direction))
    np.testing.assert_allclose(s.light.direction, unit, rtol=1e-15)
    assert math.isclose(math.hypot(*s.light.direction), 1.0, rel_tol=1e-15)


def test_camera_up_of_any_scale():
    scene_from_dict(_with(camera__up=[0.0, 1e300, 0.0]))
    assert "not parallel" in _error(_with(camera__up=[0.0, 0.0, 1e300]))


def test_invalid_utf8_names_the_file_and_place(tmp_path):
    p = tmp_path / "s.toml"
    p.write_bytes(b'[volume]\nsource = "sph\xffere"\n')
    with pytest.raises(SceneError) as info:
        load_scene(p)
    assert str(info.value) == (f"{p}: invalid UTF-8 at line 2, column 14 (byte 0xff); "
                               "scene files are UTF-8 text")


@pytest.mark.parametrize("text", ['[volume]\nsource = "a\\u0000.npy"\n', None])
def test_nul_in_volume_source(tmp_path, text):
    if text is None:     # as a dict: a NUL a TOML file cannot even hold unescaped
        msg = _error({"volume": {"source": "a\x00.npy"}})
        assert msg.startswith("scenes/x.toml: volume.source: expected a file path without "
                              "NUL characters"), msg
        return
    p = _write(tmp_path, text)
    with pytest.raises(SceneError) as info:
        load_scene(p)
    assert str(info.value).startswith(f"{p}: volume.source: expected a file path without NUL")


def test_volume_path_that_is_a_directory(tmp_path):
    (tmp_path / "d.npy").mkdir()
    p = _write(tmp_path, '[volume]\nsource = "d.npy"\n')
    with pytest.raises(SceneError) as info:
        load_scene(p)
    msg = str(info.value)
    assert msg.startswith(f"{p}: volume.source: volume file ") and "is a directory" in msg


def test_volume_path_in_a_symlink_loop(tmp_path):
    (tmp_path / "a.npy").symlink_to(tmp_path / "b.npy")
    (tmp_path / "b.npy").symlink_to(tmp_path / "a.npy")
    p = _write(tmp_path, '[volume]\nsource = "a.npy"\n')
    with pytest.raises(SceneError) as info:
        load_scene(p)
    msg = str(info.value)
    assert msg.startswith(f"{p}: volume.source: volume file 'a.npy' cannot be resolved"), msg
    assert "loop" in msg.lower() and "\n" not in msg


def test_huge_npy_refused_from_its_header(tmp_path):
    """A .npy whose header promises 100000^3 float32 voxels is refused with the
    estimate before numpy reads (or allocates) anything."""
    with open(tmp_path / "big.npy", "wb") as f:
        np.lib.format.write_array_header_1_0(
            f, {"descr": "<f4", "fortran_order": False, "shape": (100000, 100000, 100000)})
    p = _write(tmp_path, '[volume]\nsource = "big.npy"\n')
    with pytest.raises(SceneError) as info:
        load_volume(load_scene(p))
    msg = str(info.value)
    assert msg.startswith(f"{p}: volume.source: ") and "100000 x 100000 x 100000 voxels" in msg
    assert "need at least 2e+16 bytes" in msg, msg
