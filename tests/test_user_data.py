"""A user's own volumes: a CT in Hounsfield units, OpenVDB and NanoVDB grids.

The files are not written by volgi: the CT is written by pynrrd (an independent
NRRD writer) and read back by VTK; the NanoVDB grids are the ones that ship
inside the warp-lang wheel; the ``.vdb`` is a level-set sphere that OpenVDB
makes and writes itself (``createLevelSetSphere`` in the system Python that has
Debian's ``python3-openvdb``). Expected values come from those files' own
definitions: a level set is negative inside, and the sphere's inside fills
``(4/3) pi r^3`` of the box.
"""
from __future__ import annotations

import importlib.util
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest

from volgi.errors import SceneError
from volgi.scene_io import load_scene, scene_from_dict
from volgi.transfer_functions import CT_HOUNSFIELD, prepare_medium
from volgi.vdb import openvdb_python
from volgi.volumes import head_phantom, load_volume

WARP_ASSETS = Path(importlib.util.find_spec("warp").origin).parent
TORUS = WARP_ASSETS / "tests" / "assets" / "torus.nvdb"
GRID = WARP_ASSETS / "tests" / "assets" / "test_grid.nvdb"
VEC_GRID = WARP_ASSETS / "tests" / "assets" / "test_vec_grid.nvdb"

#: the phantom's tissue values -> Hounsfield units (air, ventricles, skin, brain,
#: lesions, bone)
PHANTOM_S = [0.0, 0.15, 0.25, 0.3, 0.4, 1.0]
PHANTOM_HU = [-1000, 10, 40, 30, 60, 1200]


@pytest.fixture(scope="module")
def ct_file(tmp_path_factory) -> Path:
    """A CT head in int16 Hounsfield units (minimum -1000), 0.9 x 0.9 x 1.2 mm
    voxels, written by pynrrd."""
    nrrd = pytest.importorskip("nrrd")
    p = head_phantom((40, 44, 36))                          # (x, y, z) voxels -> (z, y, x)
    ct = np.interp(p, PHANTOM_S, PHANTOM_HU).astype(np.int16)
    path = tmp_path_factory.mktemp("ct") / "head_ct.nrrd"
    nrrd.write(str(path), ct.transpose(2, 1, 0), {"spacings": [0.9, 0.9, 1.2]})  # (x, y, z)
    return path


def _ct_scene(path: Path, **transfer) -> dict:
    return {"volume": {"source": str(path)}, "transfer": transfer,
            "camera": {"width": 16, "height": 16}, "render": {"slices": 24,
                                                               "light_buffer": 16}}


def test_hounsfield_ct_without_a_map_is_refused_naming_the_preset(ct_file):
    scene = scene_from_dict(_ct_scene(ct_file))
    with pytest.raises(SceneError) as e:
        load_volume(scene)
    msg = str(e.value)
    assert "\n" not in msg and str(ct_file) in msg and "volume.source" in msg
    assert "minimum -1000" in msg and "[transfer] density map or preset" in msg


def test_hounsfield_ct_with_the_preset(ct_file):
    """VTK reads the file's spacing; the preset maps air to 0 and bone to 1."""
    scene = scene_from_dict(_ct_scene(ct_file, preset="ct_hounsfield"))
    assert scene.transfer.preset == "ct_hounsfield"
    assert scene.medium.density_scale == CT_HOUNSFIELD.density_scale
    vol = load_volume(scene)
    assert vol.scalar.min() == -1000 and vol.scalar.max() == 1200
    extent = np.subtract(vol.box_max, vol.box_min)
    np.testing.assert_allclose(extent, np.array([40 * 0.9, 44 * 0.9, 36 * 1.2]) * 2 / (36 * 1.2))
    med = prepare_medium(scene, vol)
    dens = med.sigma_t / scene.medium.density_scale
    assert dens[vol.scalar == -1000].max() == 0.0                 # air is empty
    np.testing.assert_allclose(dens[vol.scalar == 1200], 1.0)     # bone is full density
    soft = (vol.scalar >= 20) & (vol.scalar <= 80)
    assert 0 < dens[soft].min() and dens[soft].max() <= 0.01      # soft tissue a haze
    assert med.albedo is not None                                 # pink tissue, ivory bone


def test_a_file_density_map_overrides_the_preset_and_medium_its_scale(ct_file):
    d = _ct_scene(ct_file, preset="ct_hounsfield", density=[[-1000, 0], [0, 0.5]])
    d["medium"] = {"density_scale": 3.0}
    scene = scene_from_dict(d)
    assert scene.transfer.density == ((-1000, 0), (0, 0.5))
    assert scene.transfer.albedo == CT_HOUNSFIELD.albedo and scene.medium.density_scale == 3.0


@pytest.mark.parametrize("bad, key", [({"preset": "ct"}, "transfer.preset"),
                                      ({"preset": "ct_hounsfield", "labels": {"1": {}}},
                                       "transfer.preset")])
def test_bad_preset_is_one_line(ct_file, bad, key):
    with pytest.raises(SceneError) as e:
        scene_from_dict(_ct_scene(ct_file, **bad))
    assert key in str(e.value) and "\n" not in str(e.value)


def test_negative_raw_values_must_still_be_finite(tmp_path):
    a = np.full((4, 4, 4), -5.0, np.float32)
    a[1, 1, 1] = np.nan
    np.save(tmp_path / "v.npy", a)
    scene = scene_from_dict({"volume": {"source": str(tmp_path / "v.npy")},
                             "transfer": {"density": [[-5, 1], [0, 0]]}}, tmp_path / "s.toml")
    with pytest.raises(SceneError, match=r"s\.toml: volume\.source: expected finite values .* "
                                         r"1 NaN or inf voxel$"):
        load_volume(scene)


@pytest.mark.parametrize("source, words", [
    ("sphere.vdb", "does not exist"),          # a file that is not there: no did-you-mean
    ("sphere.xyz", "a file ending in"),
])
def test_unknown_file_is_not_a_misspelt_builtin(tmp_path, source, words):
    with pytest.raises(SceneError) as e:
        scene_from_dict({"volume": {"source": source}}, tmp_path / "s.toml")
    msg = str(e.value)
    assert words in msg and "did you mean" not in msg and "volume.source" in msg


def test_misspelt_builtin_name_still_gets_a_suggestion():
    with pytest.raises(SceneError, match="did you mean 'sphere'"):
        scene_from_dict({"volume": {"source": "spher"}})


# --- NanoVDB, the grids shipped in the warp-lang wheel -----------------------


def test_nvdb_level_set_torus():
    """Warp's torus is a level set: negative inside (the transfer map's side
    of the surface), positive outside, voxel size 0.1."""
    scene = scene_from_dict({"volume": {"source": str(TORUS)},
                             "transfer": {"density": [[-0.05, 1.0], [0.05, 0.0]]}})
    vol = load_volume(scene)
    assert vol.scalar.min() < 0 < vol.scalar.max()
    nz, ny, nx = vol.scalar.shape
    np.testing.assert_allclose(np.subtract(vol.box_max, vol.box_min),
                               np.array([nx, ny, nz]) * 2.0 / max(nx, ny, nz))
    # a torus about y: thinner in y than across
    assert ny < nx and ny < nz
    med = prepare_medium(scene, vol)
    assert 0 < (med.sigma_t > 0.5).mean() < 0.5


def test_nvdb_grid_picked_and_refused_by_type():
    a = load_volume(scene_from_dict({"volume": {"source": str(GRID)},
                                     "transfer": {"density": [[-1000, 0], [1000, 1]]}}))
    assert a.scalar.shape == (32, 32, 32) and a.scalar.min() == -1000
    with pytest.raises(SceneError, match=r"volume\.source: expected a scalar grid .* got type Vec3f$"):
        load_volume(scene_from_dict({"volume": {"source": str(VEC_GRID)}}))
    with pytest.raises(SceneError, match=r"has no grid 'density'"):
        load_volume(scene_from_dict({"volume": {"source": str(TORUS), "array": "density"},
                                     "transfer": {"density": [[0, 1]]}}))


# --- OpenVDB, a grid OpenVDB writes itself ------------------------------------

needs_openvdb = pytest.mark.skipif(openvdb_python() is None,
                                   reason="no Python with OpenVDB's bindings (python3-openvdb)")


@pytest.fixture(scope="module")
def vdb_sphere(tmp_path_factory) -> Path:
    """A level-set sphere of radius 1, voxel 0.05, narrow band 3 voxels, and
    a vector grid beside it, made and written by OpenVDB."""
    path = tmp_path_factory.mktemp("vdb") / "sphere.vdb"
    script = ("import pyopenvdb as vdb; g = vdb.createLevelSetSphere(radius=1.0, "
              "voxelSize=0.05, halfWidth=3.0); g.name = 'surface'; v = vdb.Vec3SGrid(); "
              "v.name = 'velocity'; vdb.write(%r, grids=[g, v])" % str(path))
    subprocess.run([openvdb_python(), "-c", script], check=True)
    return path


@needs_openvdb
def test_vdb_level_set_sphere(vdb_sphere):
    scene = scene_from_dict({"volume": {"source": str(vdb_sphere)},
                             "transfer": {"density": [[-0.025, 1.0], [0.025, 0.0]]}})
    vol = load_volume(scene)
    assert vol.scalar.shape == (45, 45, 45)                 # active box: |i| <= 22 (r + band)
    assert vol.scalar.min() == pytest.approx(-0.15) and vol.scalar.max() == pytest.approx(0.15)
    inside = (vol.scalar < 0).mean()
    exact = 4 / 3 * math.pi * 1.0 ** 3 / (45 * 0.05) ** 3    # ball over the box's volume
    assert inside == pytest.approx(exact, rel=0.02)


@needs_openvdb
def test_vdb_grids_by_name(vdb_sphere):
    with pytest.raises(SceneError, match=r"expected a scalar grid 'velocity'"):
        load_volume(scene_from_dict({"volume": {"source": str(vdb_sphere),
                                                "array": "velocity"}}))
    with pytest.raises(SceneError, match=r"has no grid 'density' \(it holds \['surface', "
                                         r"'velocity'\]\)"):
        load_volume(scene_from_dict({"volume": {"source": str(vdb_sphere),
                                                "array": "density"}}))


# --- every method, on each of the three -------------------------------------

LIGHT = {"direction": [0.5, -0.7, -1.0], "irradiance": 3.0}
LEVEL_SET = {"density": [[-0.05, 1.0], [0.05, 0.0]]}
SMALL = dict(width=12, height=12, slices=16, light_buffer=16, spp=2)


@pytest.fixture(scope="module")
def prepared(request, ct_file):
    import volgi
    kind = request.param
    if kind == "ct":
        return volgi.prepare(ct_file, settings={"transfer": {"preset": "ct_hounsfield"},
                                                "light": LIGHT}, **SMALL)
    if kind == "nvdb":
        return volgi.prepare(TORUS, settings={"transfer": LEVEL_SET, "light": LIGHT,
                                              "medium": {"density_scale": 4.0}}, **SMALL)
    if openvdb_python() is None:
        pytest.skip("no Python with OpenVDB's bindings (python3-openvdb)")
    return volgi.prepare(request.getfixturevalue("vdb_sphere"), settings={"transfer": LEVEL_SET, "light": LIGHT,
                                        "medium": {"density_scale": 3.0}}, **SMALL)


@pytest.mark.parametrize("prepared", ["ct", "vdb", "nvdb"], indirect=True)
@pytest.mark.parametrize("method", list(__import__("volgi").METHODS))
def test_every_method_renders_each_users_volume(prepared, method):
    """On its default backend (Warp where it has kernels): a finite image with
    light in it (issue 28's goal: each renders in every method)."""
    import volgi
    if method == "pathtrace_oidn":
        pytest.importorskip("pyoidn")
    image = volgi.render(prepared, method=method)
    assert image.shape == (12, 12, 3) and np.isfinite(image).all() and image.max() > 0


@needs_openvdb
def test_vdb_unnamed_fog_grid(tmp_path):
    """A grid without a name (OpenVDB reads single grids by name only) is
    read by its place in the file: a fog box of value 0.5 filled by OpenVDB,
    its voxel size 0.25 the spacing."""
    path = tmp_path / "fog.vdb"
    script = ("import pyopenvdb as vdb; g = vdb.FloatGrid(); g.fill((0, 0, 0), (5, 3, 1), 0.5); "
              "g.transform = vdb.createLinearTransform(voxelSize=0.25); "
              "vdb.write(%r, grids=[g])" % str(path))
    subprocess.run([openvdb_python(), "-c", script], check=True)
    vol = load_volume(scene_from_dict({"volume": {"source": str(path)}}))
    np.testing.assert_array_equal(vol.scalar, np.full((2, 4, 6), 0.5, np.float32))  # (z, y, x)
    np.testing.assert_allclose(np.subtract(vol.box_max, vol.box_min), [2.0, 4 / 3, 2 / 3])


def test_scene_path_suggests_no_builtin_for_a_volume_file_name():
    """``volgi bench sphere.vdb`` (the bench resolves scenes by name or .toml)."""
    from volgi.scenes import scene_path
    with pytest.raises(SceneError) as e:
        scene_path("sphere.vdb")
    assert "did you mean" not in str(e.value)
    with pytest.raises(SceneError, match="did you mean 'sphere'"):
        scene_path("sphre")


def test_vdb_without_openvdb_says_what_to_install(tmp_path, monkeypatch):
    """A Python without the bindings (this venv's) is passed over; with none
    left the error names the Debian package and the variable."""
    import sys
    from volgi import vdb
    monkeypatch.setattr(vdb, "OPENVDB_PYTHONS", ())
    monkeypatch.setenv(vdb.OPENVDB_ENV, sys.executable)
    (tmp_path / "a.vdb").write_bytes(b"not read")
    with pytest.raises(SceneError) as e:
        load_volume(scene_from_dict({"volume": {"source": str(tmp_path / "a.vdb")}}))
    msg = str(e.value)
    assert "apt-get install python3-openvdb" in msg and vdb.OPENVDB_ENV in msg
    assert "\n" not in msg and "volume.source" in msg
