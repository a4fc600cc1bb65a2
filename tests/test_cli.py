"""The ``volgi`` command line: outputs, one-line errors, nothing half-written."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from volgi_cli.main import main

SCENE = """
[volume]
source = "sphere"
resolution = 12

[medium]
density_scale = 3.0
albedo = 0.8

[light]
direction = [0.5, -1.0, 0.0]

[camera]
width = 16
height = 12

[render]
method = "shadowed"
slices = 16
light_buffer = 16
"""


@pytest.fixture
def scene_file(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(SCENE)
    return p


def test_render_npy_is_linear_float32(scene_file, tmp_path):
    out = tmp_path / "img.npy"
    assert main(["render", str(scene_file), "-q", "-o", str(out)]) == 0
    img = np.load(out)
    assert img.dtype == np.float32 and img.shape == (12, 16, 3) and img.max() > 0


def test_render_png_and_overrides(scene_file, tmp_path):
    out = tmp_path / "img.png"
    assert main(["render", str(scene_file), "--method", "multiple", "--width", "8",
                 "--height", "8", "--slices", "8", "-q", "-o", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.glob(".*tmp"))


@pytest.mark.parametrize("edit, words", [
    (("density_scale = 3.0", "density_scale = -1.0"), ["s.toml", "medium.density_scale"]),
    (("albedo = 0.8", "albedoo = 0.8"), ["s.toml", "medium.albedoo", "albedo"]),
    (('source = "sphere"', 'source = "missing.npy"'), ["volume.source"]),
])
def test_bad_scene_is_one_line_exit_2_and_writes_nothing(scene_file, tmp_path, capsys, edit, words):
    scene_file.write_text(SCENE.replace(*edit))
    out = tmp_path / "never.png"
    assert main(["render", str(scene_file), "-q", "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("volgi: error:")
    for w in words:
        assert w in err
    assert not out.exists() and not list(tmp_path.glob("*.png"))


def test_bad_output_suffix_and_unknown_scene(scene_file, tmp_path, capsys):
    assert main(["render", str(scene_file), "-o", str(tmp_path / "x.jpg")]) == 2
    assert main(["render", "no_such_scene", "-o", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert "--output" in err and "no_such_scene" in err and "Traceback" not in err


def test_scenes_lists_builtins(capsys):
    assert main(["scenes"]) == 0
    out = capsys.readouterr().out
    for name in ("cloud", "wax_back", "wax_front", "head", "frog", "slab", "sphere"):
        assert name in out


def test_console_script_help_and_no_traceback(tmp_path):
    r = subprocess.run([sys.executable, "-m", "volgi_cli", "render", "--help"],
                       capture_output=True, text=True)
    assert r.returncode == 0 and "--method" in r.stdout and "--backend" in r.stdout
    r = subprocess.run([sys.executable, "-m", "volgi_cli", "render", "nope", "-o",
                        str(tmp_path / "a.png")], capture_output=True, text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr


def test_reference_command_caches_a_ground_truth(scene_file, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("VOLGI_CACHE", str(tmp_path / "cache"))   # the user cache (issue 28)
    args = ["reference", str(scene_file), "--spp", "4", "--width", "8", "--height", "8"]
    assert main(args) == 0
    first = capsys.readouterr().out
    assert "cache miss" in first and ".npz" in first
    assert main(args) == 0
    assert "cache hit" in capsys.readouterr().out
    assert list((tmp_path / "cache" / "reference").glob("*.npz"))
    assert not (tmp_path / ".cache").exists()   # never in the directory one stands in


@pytest.mark.parametrize("flags, name", [
    (["--width", "100000", "--height", "100000"], "--width"),
    (["--slices", "1000000000"], "--slices"),
    (["--light-buffer", "100000"], "--light-buffer"),
])
def test_flags_past_the_limits_refused_naming_the_flag(flags, name, tmp_path, capsys):
    """Sizes from the command line get the scene file's limits and memory
    estimate before anything is allocated (issue 11, item 5)."""
    assert main(["render", "cloud", *flags, "-o", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err.strip()
    assert name in err and "\n" not in err and not (tmp_path / "x.png").exists()


HEAVY = ("torch", "warp", "colour")
START_UP = """
import contextlib, io, sys
from volgi_cli.main import main
for argv in (["--help"], ["scenes"], ["render", "--help"]):
    with contextlib.redirect_stdout(io.StringIO()):
        try:
            main(argv)
        except SystemExit:
            pass
print(" ".join(m for m in {heavy!r} if m in sys.modules) or "none")
"""


def test_starting_the_cli_loads_no_heavy_library():
    """``volgi --help``, ``volgi scenes`` and ``volgi render --help`` import neither
    Torch nor Warp nor colour-science (a fresh interpreter: this one has them)."""
    r = subprocess.run([sys.executable, "-c", START_UP.format(heavy=HEAVY)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split()[-1] == "none", f"loaded at start-up: {r.stdout.strip()}"


def test_render_defaults_to_the_fastest_backend_and_says_which(scene_file, tmp_path, capsys):
    from volgi.registry import METHODS, default_backend
    for name, info in METHODS.items():   # Warp wherever the method has kernels
        assert default_backend(name) == ("warp" if "warp" in info.entry else "numpy")
    assert main(["render", str(scene_file), "-o", str(tmp_path / "d.npy")]) == 0
    out = capsys.readouterr().out
    assert "shadowed on warp-cpu" in out or "shadowed on warp-cuda" in out


# --- issue 28: the smaller things a user notices --------------------------------


def test_version(capsys):
    from importlib.metadata import version
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.strip() == f"volgi {version('volgi')}"


def test_scenes_has_column_headers(capsys):
    assert main(["scenes"]) == 0
    head, *rows = capsys.readouterr().out.splitlines()
    assert head.split() == ["SCENE", "METHOD", "VOLUME", "SIZE", "FILE"]
    assert all(len(r.split()) == 5 for r in rows)


@pytest.mark.parametrize("value", ["-1", "0", "nan", "inf", "bright"])
def test_exposure_must_be_positive_or_auto(value, scene_file, tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        main(["render", str(scene_file), "--exposure", value, "-o", str(tmp_path / "x.png")])
    assert e.value.code == 2 and "expected a number > 0 or 'auto'" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()


def test_auto_exposure_maps_the_995th_percentile_to_white(scene_file, tmp_path, capsys):
    """The bench's display exposure (``measure.metrics.exposure_for``) applied to
    the image written beside it as .npy."""
    from measure.metrics import exposure_for
    assert main(["render", str(scene_file), "--backend", "numpy", "-o",
                 str(tmp_path / "x.npy")]) == 0
    expected = exposure_for(np.load(tmp_path / "x.npy"))
    assert main(["render", str(scene_file), "--backend", "numpy", "--exposure", "auto", "-o",
                 str(tmp_path / "x.png")]) == 0
    out = capsys.readouterr().out
    assert f"exposure auto {expected:.4g}" in out


def test_set_changes_a_scene_key_and_is_checked(scene_file, tmp_path, capsys):
    args = ["render", str(scene_file), "--backend", "numpy", "-o"]
    assert main(args + [str(tmp_path / "a.npy")]) == 0
    assert main(args + [str(tmp_path / "b.npy"), "--set", "medium.density_scale=0"]) == 0
    a, b = np.load(tmp_path / "a.npy"), np.load(tmp_path / "b.npy")
    assert a.max() > 0 and b.max() == 0           # an empty medium shows the black background
    capsys.readouterr()
    assert main(args + [str(tmp_path / "c.npy"), "--set", "medium.albdo=0.5"]) == 2
    err = capsys.readouterr().err.strip()
    assert "medium.albdo" in err and "did you mean 'albedo'" in err and "\n" not in err


def test_a_volume_file_renders_with_the_default_scene(tmp_path, capsys):
    """``volgi render v.npy``; negative values need a map, and say so."""
    a = np.zeros((8, 8, 8), np.float32)
    a[2:6, 2:6, 2:6] = 2.0
    np.save(tmp_path / "v.npy", a - 1.0)
    args = ["render", str(tmp_path / "v.npy"), "--width", "8", "--height", "8", "-o"]
    assert main(args + [str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert "got minimum -1" in err and "[transfer] density map or preset" in err
    assert main(args + [str(tmp_path / "x.png"), "--set", "transfer.density=[[-1, 0], [1, 4]]"]) \
        == 0
    assert "v.npy: shadowed on warp-" in capsys.readouterr().out


def test_unknown_file_gets_no_builtin_suggestion(tmp_path, capsys):
    assert main(["render", "sphere.vdb", "-o", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "volgi: error: sphere.vdb: file does not exist"


def test_reference_options_have_help(capsys):
    with pytest.raises(SystemExit):
        main(["reference", "--help"])
    out = " ".join(capsys.readouterr().out.split())     # argparse wraps lines
    for words in ("samples per pixel", "noise (rms std error / mean)", "exact single",
                  "image width"):
        assert words in out, words


@pytest.mark.parametrize("method", ["pathtrace", "pathtrace_oidn"])
def test_summary_names_the_device_for_the_path_tracers(method, scene_file, tmp_path, capsys):
    """The README's promise, ``... on warp-cpu``, for the methods whose own
    info says ``warp``."""
    if method == "pathtrace_oidn":
        pytest.importorskip("pyoidn")
    assert main(["render", str(scene_file), "--method", method, "--spp", "2", "-o",
                 str(tmp_path / "x.npy")]) == 0
    out = capsys.readouterr().out
    assert f"{method} on warp-cpu" in out or f"{method} on warp-cuda" in out


@pytest.mark.parametrize("command", [["render", "slab", "--backend", "warp-cpu", "--width", "8",
                                      "--height", "8", "-o", "x.png"],
                                     ["reference", "slab", "--spp", "1", "--width", "4",
                                      "--height", "4"]])
def test_no_cuda_driver_warning_on_a_cpu_command(command, tmp_path, monkeypatch):
    """Warp's native "Could not find or load the NVIDIA CUDA driver" line, printed
    on every start of a machine without CUDA, is dropped (issue 28)."""
    monkeypatch.setenv("VOLGI_CACHE", str(tmp_path / "cache"))
    r = subprocess.run([sys.executable, "-m", "volgi_cli", *command], cwd=tmp_path,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "CUDA driver" not in r.stderr and "CUDA driver" not in r.stdout


def test_reference_and_plan_take_set(capsys):
    for cmd in ("reference", "plan"):
        with pytest.raises(SystemExit):
            main([cmd, "--help"])
        assert "--set SECTION.KEY=VALUE" in capsys.readouterr().out
