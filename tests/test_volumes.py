"""Volumes: shapes and dtypes of the built-ins, the box conventions of
docs/ALGORITHM.md section 2 (centred, longest side 2, size override, spacing),
determinism, and the bundled frog as labels."""
from __future__ import annotations

import time

import numpy as np
import pytest

from volgi.scene_io import scene_from_dict
from volgi.volumes import BUILTIN_VOLUMES, PROCEDURAL, fbm, frog_path, load_volume


def _scene(**volume):
    return scene_from_dict({"volume": volume})


@pytest.mark.parametrize("name", sorted(PROCEDURAL))
def test_procedural_shape_dtype_range(name):
    a = PROCEDURAL[name]((12, 10, 8), 0)
    expected = (1, 1, 1) if name == "voxel" else (8, 10, 12)  # (z, y, x)
    assert a.shape == expected
    assert a.dtype == np.float32
    assert np.isfinite(a).all() and a.min() >= 0.0 and a.max() <= 1.0


@pytest.mark.parametrize("name", sorted(PROCEDURAL))
def test_procedural_deterministic(name):
    np.testing.assert_array_equal(PROCEDURAL[name](16, 3), PROCEDURAL[name](16, 3))


def test_cloud_seed_changes_it():
    assert not np.array_equal(PROCEDURAL["cloud"](16, 0), PROCEDURAL["cloud"](16, 1))


def test_fbm_resolution_independent():
    """The noise lattice lives in box coordinates: a 2x finer grid averaged back
    down is close to the coarse one."""
    coarse = fbm(16, seed=4, octaves=2)
    fine = fbm(32, seed=4, octaves=2).reshape(16, 2, 16, 2, 16, 2).mean(axis=(1, 3, 5))
    assert np.abs(coarse - fine).max() < 0.05


def test_values():
    assert PROCEDURAL["slab"](4, 0).min() == 1.0
    assert PROCEDURAL["empty"](4, 0).max() == 0.0
    s = PROCEDURAL["sphere"](32, 0)
    assert s[16, 16, 16] == 1.0 and s[0, 0, 0] == 0.0
    # volume of the ball ~ (4/3) pi 0.8^3 of the 2^3 box
    np.testing.assert_allclose(s.mean(), 4 / 3 * np.pi * 0.8 ** 3 / 8, rtol=0.03)
    h = PROCEDURAL["head_phantom"](48, 0)
    assert h.max() == pytest.approx(1.0, abs=1e-6)  # bone
    w = PROCEDURAL["wax_block"](32, 0)
    assert w[16, 16, 16] == 1.0 and w[0, 0, 0] == 0.0


def test_cloud_fast():
    t0 = time.perf_counter()
    PROCEDURAL["cloud"](128, 0)
    assert time.perf_counter() - t0 < 5.0  # generous on a loaded CI machine


def test_default_box_cubic():
    v = load_volume(_scene(source="sphere", resolution=8))
    assert v.box_min == (-1.0, -1.0, -1.0) and v.box_max == (1.0, 1.0, 1.0)
    assert v.voxel_size == (0.25, 0.25, 0.25)


def test_default_box_non_cubic_counts():
    """Longest side spans [-1, 1]; the others follow the voxel counts."""
    v = load_volume(_scene(source="slab", resolution=[16, 4, 8]))
    assert v.scalar.shape == (8, 4, 16)
    np.testing.assert_allclose(v.box_min, (-1.0, -0.25, -0.5))
    np.testing.assert_allclose(v.box_max, (1.0, 0.25, 0.5))
    np.testing.assert_allclose(v.voxel_size, (0.125, 0.125, 0.125))


def test_size_override():
    v = load_volume(_scene(source="slab", resolution=[8, 2, 8], size=[2.0, 0.2, 3.0]))
    np.testing.assert_allclose(v.box_min, (-1.0, -0.1, -1.5))
    np.testing.assert_allclose(v.box_max, (1.0, 0.1, 1.5))
    np.testing.assert_allclose(v.voxel_size, (0.25, 0.1, 0.375))


def test_npy_spacing_and_downsample(tmp_path):
    a = np.arange(4 * 6 * 8, dtype=np.float32).reshape(4, 6, 8)  # (z, y, x)
    np.save(tmp_path / "a.npy", a)
    d = {"volume": {"source": str(tmp_path / "a.npy"), "downsample": 2}}
    v = load_volume(scene_from_dict(d))
    assert v.scalar.shape == (2, 3, 4)
    np.testing.assert_allclose(v.scalar[0, 0, 0], a[:2, :2, :2].mean())
    np.testing.assert_allclose(v.box_max, (1.0, 0.75, 0.5))


def test_voxel_volume():
    v = load_volume(_scene(source="voxel"))
    assert v.scalar.shape == (1, 1, 1) and v.scalar[0, 0, 0] == 1.0
    assert v.box_max == (1.0, 1.0, 1.0)


def _vti_header(path):
    """Extent, spacing and the label range from a ``.vti`` file's own XML
    header (its first kilobytes, read as text: no VTK involved)."""
    import re
    head = path.read_bytes()[:4096].decode("latin-1")
    ext = [int(v) for v in re.search(r'WholeExtent="([^"]+)"', head).group(1).split()]
    spacing = [float(v) for v in re.search(r'Spacing="([^"]+)"', head).group(1).split()]
    lo = float(re.search(r'RangeMin="([^"]+)"', head).group(1))
    hi = float(re.search(r'RangeMax="([^"]+)"', head).group(1))
    counts = [ext[1] - ext[0] + 1, ext[3] - ext[2] + 1, ext[5] - ext[4] + 1]   # (x, y, z)
    return counts, spacing, lo, hi


def test_frog_labels():
    """Expected values from the file's header: the full-resolution labels span
    exactly its ``RangeMin..RangeMax``; downsampled by 8, the labels are every
    8th voxel of those (``volgi.volumes._downsample``: offset 4, counts
    ``n // 8``), the box's longest side is 2 and its aspect is the header's
    extent x spacing."""
    assert "frog" in BUILTIN_VOLUMES
    (nx, ny, nz), spacing, lo, hi = _vti_header(frog_path())
    full = load_volume(_scene(source="frog", downsample=1))
    assert full.is_labels and full.scalar.shape == (nz, ny, nx)
    assert full.scalar.min() == lo and full.scalar.max() == hi
    v = load_volume(_scene(source="frog", downsample=8))
    assert v.is_labels
    assert v.scalar.dtype == np.float32 and v.scalar.ndim == 3
    assert v.scalar.shape == (nz // 8, ny // 8, nx // 8)
    np.testing.assert_array_equal(
        v.scalar, full.scalar[4:nz // 8 * 8:8, 4:ny // 8 * 8:8, 4:nx // 8 * 8:8])
    extent = np.array([nx // 8 * 8 * spacing[0], ny // 8 * 8 * spacing[1],
                       nz // 8 * 8 * spacing[2]])
    np.testing.assert_allclose(np.subtract(v.box_max, v.box_min), 2.0 * extent / extent.max(),
                               rtol=1e-12)


def test_labels_must_be_integers(tmp_path):
    np.save(tmp_path / "l.npy", np.full((2, 2, 2), 1.5, dtype=np.float32))
    d = {"volume": {"source": str(tmp_path / "l.npy")},
         "transfer": {"labels": {"1": {"density": 1.0}}}}
    from volgi.scene_io import SceneError
    with pytest.raises(SceneError, match="integer labels"):
        load_volume(scene_from_dict(d))
