"""Volumes: procedural built-ins and files, on the spec's box.

:func:`load_volume` turns a scene's ``[volume]`` into a :class:`volgi.medium.Volume`:
a ``(z, y, x)`` float32 scalar field on an axis-aligned box centred at the origin
whose longest side spans [-1, 1] by default, the others following voxel counts x
spacing (``docs/ALGORITHM.md`` section 2); ``[volume] size`` overrides the extent.

Procedural built-ins are functions of ``resolution`` (``(x, y, z)`` voxel counts,
or one int) and ``seed`` returning ``(z, y, x)`` float32 arrays. They are defined
on normalised coordinates ``u`` in [-1, 1] per axis (voxel centres), so a shape
fills the same fraction of the box at any resolution, and they are deterministic.

========  ==============================================================
cloud     fBm value noise carved by a soft cumulus envelope, 0..1
wax_block rounded box, density 1 inside, one-voxel soft edge
head_phantom  3-D Shepp-Logan-style ellipsoids with a skin layer: air 0,
          skin 0.25, brain 0.3, ventricles 0.15, lesions 0.4, bone 1
slab      density 1 in the whole box (make it thin with ``size``)
sphere    ball of density 1, radius 0.8 of the half box
empty     all zeros
voxel     one voxel of density 1 (shape ``(1, 1, 1)``; resolution ignored)
frog      pyvista's bundled ``frog_tissues.vti``: integer tissue labels
========  ==============================================================
"""
from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Optional

import numpy as np

from .limits import BYTES_PER_VOXEL, refuse_memory
from .procedural import (BUILTIN_VOLUMES, PROCEDURAL, cloud, empty, fbm, head_phantom,  # noqa: F401
                         slab, sphere, value_noise, voxel, wax_block)
from .medium import Volume, check_extinction
from .scene import Scene
from .errors import SceneError

#: files pyvista (VTK) reads
VTK_SUFFIXES = (".vti", ".vtk", ".nrrd", ".nhdr", ".mha", ".mhd")
#: sparse grids: ``.vdb`` by OpenVDB's Python bindings, ``.nvdb`` by Warp's ``wp.Volume``
#: (:mod:`volgi.vdb`)
VDB_SUFFIXES = (".vdb", ".nvdb")
#: file suffixes a ``[volume] source`` may name (``.npy`` by NumPy)
VOLUME_SUFFIXES = (".npy",) + VTK_SUFFIXES + VDB_SUFFIXES
#: files that hold several named arrays or grids, one picked by ``[volume] array``
NAMED_ARRAY_SUFFIXES = VTK_SUFFIXES + VDB_SUFFIXES




def frog_path() -> Path:
    """pyvista's bundled ``frog_tissues.vti`` (ships with the package; never
    downloaded)."""
    import pyvista.examples
    return Path(os.path.dirname(pyvista.examples.__file__)) / "frog_tissues.vti"


# ---------------------------------------------------------------------------
# files


class _VolumeFileError(Exception):
    pass


def npy_header(path: Path) -> Optional[tuple[tuple[int, ...], np.dtype]]:
    """Shape and dtype of a ``.npy`` file from its header alone (None when the
    header cannot be read this way; :func:`numpy.load` then says why)."""
    try:
        with open(path, "rb") as f:
            version = np.lib.format.read_magic(f)
            read = {(1, 0): np.lib.format.read_array_header_1_0,
                    (2, 0): np.lib.format.read_array_header_2_0}.get(version)
            if read is None:
                return None
            shape, _, dtype = read(f)
    except (OSError, ValueError):
        return None
    return tuple(int(n) for n in shape), np.dtype(dtype)


def _check_npy_memory(path: Path, downsample: int, where: str) -> None:
    """Refuse a ``.npy`` volume too large to load, before reading it: the file's
    array as stored plus the medium made of the downsampled voxels."""
    header = npy_header(path)
    if header is None:
        return
    shape, dtype = header
    count = math.prod(shape)
    needed = count * dtype.itemsize + count // max(downsample, 1) ** 3 * BYTES_PER_VOXEL
    refuse_memory(where, "volume.source", f"{path} holds {' x '.join(map(str, shape))} "
                  f"voxels of {dtype}, which", needed)


def _read_npy(path: Path) -> tuple[np.ndarray, tuple[float, float, float]]:
    try:
        a = np.load(path, allow_pickle=False)
    except Exception as exc:  # noqa: BLE001 - any reader failure is a scene error
        raise _VolumeFileError(f"cannot read {path} ({type(exc).__name__}: {exc})") from None
    if not isinstance(a, np.ndarray):
        raise _VolumeFileError(f"expected one array in {path}, got an archive")
    return a, (1.0, 1.0, 1.0)


def _read_vtk(path: Path, array: Optional[str]) -> tuple[np.ndarray, tuple[float, float, float]]:
    import pyvista as pv
    try:
        mesh = pv.read(str(path))
    except Exception as exc:  # noqa: BLE001
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise _VolumeFileError(f"cannot read {path} ({msg})") from None
    return image_data_scalars(mesh, array, str(path))


def image_data_scalars(mesh, array: Optional[str] = None, origin: str = "the image data"
                       ) -> tuple[np.ndarray, tuple[float, float, float]]:
    """The ``(z, y, x)`` scalar array and the ``(x, y, z)`` spacing of a pyvista
    ``ImageData`` (a file read by VTK, or one built in memory).

    ``array`` names a point or cell array (default: the active scalars, or the
    only array); ``origin`` is what messages call the data.
    """
    import pyvista as pv
    if not isinstance(mesh, pv.ImageData):
        raise _VolumeFileError(f"expected image data (a uniform grid) in {origin}, "
                               f"got {type(mesh).__name__}")
    point_names = list(mesh.point_data.keys())
    cell_names = list(mesh.cell_data.keys())
    if array is None:
        if mesh.active_scalars_name:
            array = mesh.active_scalars_name
        elif len(point_names) + len(cell_names) == 1:
            array = (point_names + cell_names)[0]
        else:
            raise _VolumeFileError(f"{origin} holds arrays {point_names + cell_names}; "
                                   "set volume.array to one of them")
    dims = tuple(int(d) for d in mesh.dimensions)  # (nx, ny, nz) points
    if array in point_names:
        data, counts = mesh.point_data[array], dims
    elif array in cell_names:
        data, counts = mesh.cell_data[array], tuple(max(d - 1, 1) for d in dims)
    else:
        raise _VolumeFileError(f"{origin} has no array {array!r} (it holds "
                               f"{point_names + cell_names})")
    data = np.asarray(data)
    if data.ndim != 1:
        raise _VolumeFileError(f"expected a scalar array {array!r} in {origin}, got "
                               f"{data.shape[-1]} components")
    nx, ny, nz = counts
    scalar = data.reshape(nz, ny, nx)  # VTK order: x fastest -> (z, y, x)
    return scalar, tuple(float(s) for s in mesh.spacing)  # type: ignore


def _downsample(a: np.ndarray, spacing, n: int, labels: bool):
    """Every n-th voxel (labels) or n^3 block means (densities); ``(z, y, x)``."""
    if n <= 1:
        return a, spacing
    nz, ny, nx = a.shape
    fz, fy, fx = (min(n, c) for c in (nz, ny, nx))
    a = a[: nz // fz * fz, : ny // fy * fy, : nx // fx * fx]
    if labels:
        a = a[fz // 2::fz, fy // 2::fy, fx // 2::fx]
    else:
        a = a.reshape(nz // fz, fz, ny // fy, fy, nx // fx, fx).mean(axis=(1, 3, 5))
    return np.ascontiguousarray(a), (spacing[0] * fx, spacing[1] * fy, spacing[2] * fz)


def _box(counts_xyz, spacing, size) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Box corners centred at the origin: ``size`` or longest side 2."""
    if size is None:
        extent = np.asarray(counts_xyz, dtype=np.float64) * np.asarray(spacing, dtype=np.float64)
        extent = extent * (2.0 / extent.max())
    else:
        extent = np.asarray(size, dtype=np.float64)
    half = 0.5 * extent
    return tuple(float(v) for v in -half), tuple(float(v) for v in half)


def _is_label_source(scene: Scene) -> bool:
    return scene.volume.source == "frog" or scene.transfer.labels is not None


def _maps_raw_values(scene: Scene) -> bool:
    """Whether the scene's ``[transfer]`` maps every raw value to a density
    (a piecewise-linear density map, clamped at its ends, whose densities the
    schema holds >= 0): the raw values may then be negative (Hounsfield units)."""
    return scene.transfer.density is not None and scene.transfer.labels is None


def _read_file(path: Path, vs, where: str) -> tuple[np.ndarray, tuple[float, float, float]]:
    """The raw ``(z, y, x)`` array and ``(x, y, z)`` spacing of a volume file."""
    suffix = path.suffix.lower()
    if suffix == ".npy":
        _check_npy_memory(path, vs.downsample, where)
        return _read_npy(path)
    if suffix in VDB_SUFFIXES:
        from . import vdb
        try:
            read = vdb.read_vdb if suffix == ".vdb" else vdb.read_nvdb
            return read(path, vs.array)
        except vdb.VdbError as exc:
            raise _VolumeFileError(str(exc)) from None
    return _read_vtk(path, vs.array)


def volume_from_array(scalar, spacing, scene: Scene, origin: str, key: str = "volume.source"
                      ) -> Volume:
    """Check a raw ``(z, y, x)`` array and put it on the scene's box.

    Parameters
    ----------
    scalar : array_like
        Real numbers, ``(z, y, x)``; cast to float32.
    spacing : 3 floats
        Voxel size ``(x, y, z)`` in the file's units (only the ratios matter
        unless ``volume.size`` is given: the box's longest side is 2).
    scene : Scene
        Its ``[transfer]`` says whether negative values are allowed (a density
        map) and whether they are labels; ``volume.downsample`` and
        ``volume.size`` apply.
    origin : str
        What messages call the data (a file name, "the array").

    Raises
    ------
    SceneError
        One line naming the scene, ``key`` and what was expected.
    """
    vs = scene.volume
    where = str(scene.path) if scene.path is not None else "<scene>"
    labels = _is_label_source(scene)

    def fail(msg: str) -> SceneError:
        return SceneError(f"{where}: {key}: {msg}")

    scalar = np.asarray(scalar)
    if scalar.ndim != 3:
        raise fail(f"expected a 3-D (z, y, x) array in {origin}, got shape {scalar.shape}")
    if min(scalar.shape) == 0:
        raise fail(f"expected a non-empty 3-D array in {origin}, got shape {scalar.shape}")
    if not (np.issubdtype(scalar.dtype, np.number) or scalar.dtype == np.bool_) \
            or np.iscomplexobj(scalar):
        raise fail(f"expected real numbers in {origin}, got dtype {scalar.dtype}")
    spacing = tuple(float(c) for c in spacing)
    if len(spacing) != 3 or not all(np.isfinite(c) and c > 0 for c in spacing):
        raise fail(f"expected a voxel spacing of 3 finite numbers > 0 for {origin}, "
                   f"got {spacing}")
    scalar, spacing = _downsample(scalar, spacing, vs.downsample, labels)
    scalar = np.ascontiguousarray(scalar, dtype=np.float32)
    return _on_box(scalar, spacing, scene, origin, key)


def _on_box(scalar: np.ndarray, spacing, scene: Scene, origin: str, key: str) -> Volume:
    """The value checks, then the box: densities must be finite and >= 0
    unless a density map takes them there (then only finite); labels integers."""
    vs = scene.volume
    where = str(scene.path) if scene.path is not None else "<scene>"
    labels = _is_label_source(scene)
    if _maps_raw_values(scene):
        if scalar.size and not np.isfinite(scalar).all():
            bad = int((~np.isfinite(scalar)).sum())
            raise SceneError(f"{where}: {key}: expected finite values in {origin}, got {bad} "
                             f"NaN or inf voxel{'s' if bad > 1 else ''}")
    else:
        hint = ("" if labels else " (negative raw values, such as Hounsfield units, need a "
                "[transfer] density map or preset that takes them to densities >= 0)")
        try:
            check_extinction(scalar, f"{where}: {key}", f"densities in {origin}", SceneError)
        except SceneError as exc:
            msg = str(exc)
            raise SceneError(msg + hint if "negative voxel" in msg else msg) from None
    if labels and not np.array_equal(scalar, np.rint(scalar)):
        raise SceneError(f"{where}: {key}: expected integer labels in {origin} "
                         "(a label table is given)")
    nz, ny, nx = scalar.shape
    box_min, box_max = _box((nx, ny, nz), spacing, vs.size)
    return Volume(scalar=scalar, box_min=box_min, box_max=box_max,  # type: ignore[arg-type]
                  is_labels=labels)


def load_volume(scene: Scene) -> Volume:
    """Make the scene's volume.

    Parameters
    ----------
    scene : Scene
        Its ``volume`` names a procedural source (generated at
        ``volume.resolution`` with ``volume.seed``), ``frog``, or a file
        (``.npy`` holding ``(z, y, x)`` values; ``.vti``, ``.vtk``, ``.nrrd``,
        ``.mha`` read by pyvista, using the file's spacing; ``.vdb`` read by
        OpenVDB and ``.nvdb`` by Warp, using the grid's voxel size).

    Returns
    -------
    Volume
        ``scalar`` ``(z, y, x)`` float32; box centred at the origin, longest side
        2 by default (others by voxel count x spacing) or ``volume.size``.
        ``is_labels`` for ``frog`` and whenever the scene has a label table.

    Raises
    ------
    SceneError
        The file cannot be read, or its content is not a 3-D array of finite
        values, non-negative unless a ``[transfer]`` density map takes them to
        densities (integers for labels); the message names the scene file,
        ``volume.source`` and the volume file.
    """
    vs = scene.volume
    where = str(scene.path) if scene.path is not None else "<scene>"

    def fail(msg: str) -> SceneError:
        return SceneError(f"{where}: volume.source: {msg}")

    if vs.source in PROCEDURAL:
        scalar = PROCEDURAL[vs.source](vs.resolution, vs.seed)  # (z, y, x) float32
        return _on_box(scalar, (1.0, 1.0, 1.0), scene, f"procedural {vs.source!r}",
                       "volume.source")
    path = frog_path() if vs.source == "frog" else vs.path
    if path is None:
        raise fail(f"unknown volume {vs.source!r}")
    try:
        scalar, spacing = _read_file(path, vs, where)
    except _VolumeFileError as exc:
        raise fail(str(exc)) from None
    return volume_from_array(scalar, spacing, scene, str(path))
