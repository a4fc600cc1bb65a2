"""The Python API (``volgi.api``, ``docs/API.md``): every example of the page
runs, ``import volgi`` is enough to render, and the backends are found through
their entry points, which point down the import test's floors.

Expected values: the page's examples check themselves (one against the closed
form of a homogeneous emitting cube); the rest are the registry's own defaults
and the CLI's behaviour they must match.
"""
from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

import volgi
from volgi.registry import BACKENDS, default_backend

from .test_import_direction import FLOORS

ROOT = Path(__file__).resolve().parents[1]
API_PAGE = ROOT / "docs" / "API.md"


def _blocks(page: Path) -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", page.read_text(encoding="utf-8"),
                      flags=re.S | re.M)


def test_the_page_has_examples():
    assert len(_blocks(API_PAGE)) >= 8


def test_every_example_of_the_api_page_runs(tmp_path, monkeypatch, capsys):
    """In order, in one namespace, in an empty folder, as the page says."""
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "api_page"}
    for i, code in enumerate(_blocks(API_PAGE)):
        try:
            exec(compile(code, f"{API_PAGE.name}[block {i}]", "exec"), namespace)
        except Exception as exc:   # noqa: BLE001 - name the block that failed
            raise AssertionError(f"docs/API.md block {i} failed: {exc!r}\n{code}") from exc
    out = capsys.readouterr().out
    assert (tmp_path / "cloud.png").is_file() and (tmp_path / "head_ct.png").is_file()
    # the printed errors are the one-line messages the page shows
    assert "medium.albedo: expected 3 numbers in [0, 1]" in out
    assert "got minimum -1000" in out and "sphere.vdb: file does not exist" in out
    assert "did you mean 'cloud'?" in out and "did you mean 'sphere'" not in out


FRESH = """
import sys
import volgi
before = sorted(m for m in ("torch", "warp", "colour", "cpu_reference", "gpu_warp", "measure")
                if m in sys.modules)
{body}
print("BEFORE", " ".join(before) or "none")
"""


def _fresh(body: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", FRESH.format(body=body)], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def test_import_volgi_loads_no_backend_and_renders(tmp_path):
    """``import volgi`` imports no backend, Torch, Warp or colour-science; the
    first render loads its family through the entry point (issue 28: the first
    call used to fail with "the cpu family is not loaded")."""
    r = _fresh("image = volgi.render('slab', method='single', backend='numpy', width=8, "
               "height=8)\n"
               "from volgi.render import render\n"
               "res = render(volgi.load_scene(volgi.builtin_scenes()['slab'])"
               ".with_camera(width=8, height=8))\n"
               "print('SHAPE', image.shape, res.info['backend'])", tmp_path)
    assert r.returncode == 0, r.stderr
    assert "BEFORE none" in r.stdout and "SHAPE (8, 8, 3) numpy" in r.stdout


def test_default_backend_is_the_clis_and_the_probe_is_quiet(tmp_path):
    """``warp`` for a method with Warp kernels, reported as the device that
    ran; Warp's native no-CUDA-driver line is not printed."""
    r = _fresh("res = volgi.render_result('slab', method='shadowed', width=8, height=8)\n"
               "print('RAN', res.info['backend'])", tmp_path)
    assert r.returncode == 0, r.stderr
    assert default_backend("shadowed") == "warp"
    assert re.search(r"RAN warp-(cpu|cuda)", r.stdout), r.stdout
    assert "Could not find or load the NVIDIA CUDA driver" not in r.stderr


def test_entry_points_name_backend_rooms():
    """Each ``volgi.backends`` entry point of ``pyproject.toml`` names a room on
    the backends' floor of ``tests/test_import_direction.py`` (an arrow down
    from the core), registers the family it is named for, and is what the
    installed metadata holds."""
    from importlib.metadata import entry_points
    from volgi.registry import family_runner
    table = tomllib.loads((ROOT / "pyproject.toml").read_text())
    eps = table["project"]["entry-points"]["volgi.backends"]
    assert set(eps) == {b.family for b in BACKENDS.values()}
    for family, package in eps.items():
        assert FLOORS[package.split(".")[0]] == FLOORS["cpu_reference"] > FLOORS["volgi"]
        assert family_runner(family).family == family
    installed = {ep.name: ep.value for ep in entry_points(group="volgi.backends")}
    assert installed == eps, "reinstall: pip install -e ."


def test_render_is_the_module_and_the_function():
    """``from volgi import render as vm`` (the bench's spelling) still gives the
    module; calling it is the one-call API."""
    from volgi import render as vm
    assert vm.render.__module__ == "volgi.render" and vm.METHODS is volgi.METHODS
    image = volgi.render("slab", method="single", backend="numpy", width=6, height=6)
    assert image.shape == (6, 6, 3)
    np.testing.assert_array_equal(
        image, volgi.render_result("slab", method="single", backend="numpy", width=6,
                                   height=6).image)


def test_array_volume_matches_the_same_array_from_a_file(tmp_path):
    """An array with spacing is the ``.npy`` scene with ``size`` (same box)."""
    rng = np.random.default_rng(3)
    a = rng.random((10, 12, 8)).astype(np.float32)            # (z, y, x)
    spacing = (1.0, 0.5, 2.0)
    size = np.array([8 * 1.0, 12 * 0.5, 10 * 2.0])
    size = list(size * 2 / size.max())
    np.save(tmp_path / "v.npy", a)
    kw = dict(method="shadowed", backend="numpy", width=12, height=12)
    settings = {"medium": {"density_scale": 4.0}}
    mem = volgi.render(a, spacing=spacing, settings=settings, **kw)
    disk = volgi.render(tmp_path / "v.npy", settings={**settings, "volume": {"size": size}},
                        **kw)
    np.testing.assert_allclose(mem, disk, rtol=1e-6, atol=1e-7)


def test_array_downsample_averages_blocks():
    a = np.arange(8 * 8 * 8, dtype=np.float32).reshape(8, 8, 8)
    p = volgi.prepare(a, settings={"volume": {"downsample": 2}})
    assert p.medium.sigma_t.shape == (4, 4, 4) and p.scene.volume.resolution == (4, 4, 4)
    np.testing.assert_allclose(p.medium.sigma_t[0, 0, 0], a[:2, :2, :2].mean())


def test_array_scene_names_change_with_the_content():
    a = np.zeros((4, 4, 4), np.float32)
    b = a.copy()
    b[1, 1, 1] = 1
    assert volgi.scene_of(a).volume.source != volgi.scene_of(b).volume.source


@pytest.mark.parametrize("call, words", [
    (lambda: volgi.prepare("cloud", spacing=2.0), "spacing: only for a volume in memory"),
    (lambda: volgi.prepare(object()), "source: expected a scene name"),
    (lambda: volgi.prepare(np.zeros((4, 4))), "<array>: volume.source: expected a 3-D"),
    (lambda: volgi.prepare(np.zeros((4, 4, 4)), settings={"volume": {"source": "x.npy"}}),
     "<array>: volume.source: not for an in-memory volume"),
    (lambda: volgi.prepare(-np.ones((4, 4, 4))), "got minimum -1"),
    (lambda: volgi.prepare("cloud", width=0), "width: expected a positive integer"),
    (lambda: volgi.prepare("cloud", method="nope"), "method: expected one of"),
    (lambda: volgi.prepare("cloud", settings={"medium": {"albdo": 1}}), "did you mean"),
    (lambda: volgi.prepare("sphere.xyz"), "expected a built-in scene"),
    (lambda: volgi.prepare(np.zeros((4, 4, 4)), spacing=(1, 2)), "<array>: spacing: expected"),
    (lambda: volgi.prepare(np.zeros((4, 4, 4)), spacing=-1), "voxel spacing of 3 finite"),
    (lambda: volgi.prepare(np.zeros((4, 4, 4)), settings={"volume": {"downsample": 0}}),
     "volume.downsample: expected an integer >= 1"),
    (lambda: volgi.prepare(np.zeros((4, 4, 4), dtype=object)), "expected real numbers"),
])
def test_errors_are_one_line(call, words):
    with pytest.raises((volgi.SceneError, volgi.MethodError)) as e:
        call()
    assert words in str(e.value) and "\n" not in str(e.value)
