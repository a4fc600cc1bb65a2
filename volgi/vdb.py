"""Sparse volumes: OpenVDB (``.vdb``) and NanoVDB (``.nvdb``) files as dense arrays.

Both readers return the grid's values over the bounding box of its active
voxels as a ``(z, y, x)`` float32 array (inactive voxels inside the box hold the
grid's background, or the value of the tile they lie in: the inside of a level
set is negative, its outside positive) and the grid's voxel size ``(x, y, z)``.
A file with several grids is read by name (``[volume] array``); without one
the grid called ``density`` is read, else the file's only scalar grid.

- ``.vdb``: OpenVDB's own Python bindings, ``pyopenvdb`` (Debian's
  ``python3-openvdb``; ``openvdb`` from OpenVDB 11 on). Debian builds them for
  the system Python against the system NumPy 1.x, whose C API NumPy 2 does not
  load (the grid-to-array copy crashes the process), so the grid is read in a
  child process of a Python that imports them (``VOLGI_OPENVDB_PYTHON``, else
  ``/usr/bin/python3``, else ``python3`` on the path) and handed over as a
  ``.npy`` file.
- ``.nvdb``: Warp's ``wp.Volume.load_from_nvdb`` on Warp's CPU device, read
  out by one kernel that looks up every voxel of the box
  (``wp.volume_lookup_f`` / ``_i``). Warp starts through the registry's
  ``warp`` family (:func:`volgi.registry.family_runner`), with the backends'
  own settings.
"""
from __future__ import annotations

import functools
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Optional

import numpy as np

from .limits import BYTES_PER_VOXEL, physical_memory_bytes

#: where the child process looks for OpenVDB's bindings, in order (the
#: environment variable first)
OPENVDB_PYTHONS = ("/usr/bin/python3", "python3")
OPENVDB_ENV = "VOLGI_OPENVDB_PYTHON"
#: what to install when no Python imports them
OPENVDB_HINT = ("reading .vdb needs OpenVDB's Python bindings: on Debian or Ubuntu "
                "`apt-get install python3-openvdb` (make setup does), or set "
                f"{OPENVDB_ENV} to a Python that imports pyopenvdb")
SCALAR_TYPES = ("float", "double", "int32", "int64", "bool", "half", "int16", "uint32",
                "uint8")


class VdbError(Exception):
    """A sparse-grid file that cannot be read; one line naming the file."""


def _dense_bytes(counts) -> int:
    """What the dense float32 array and the medium made of it take."""
    n = int(np.prod([int(c) for c in counts], dtype=np.float64))
    return n * (4 + BYTES_PER_VOXEL)


def _check_dense(path: Path, counts) -> None:
    limit = physical_memory_bytes()
    need = _dense_bytes(counts)
    if need > limit:
        raise VdbError(f"{path}: the active bounding box {' x '.join(map(str, counts))} "
                       f"needs {need:.2g} bytes dense, more than this machine's {limit:.2g}; "
                       "use volume.downsample on a smaller grid")


def _pick(path: Path, grids: list[dict], name: Optional[str]) -> dict:
    """The grid ``name``, else ``density``, else the only scalar grid."""
    names = [g["name"] for g in grids]
    if not grids:
        raise VdbError(f"{path} holds no grids")
    if name is not None:
        match = [g for g in grids if g["name"] == name]
        if not match:
            raise VdbError(f"{path} has no grid {name!r} (it holds {names})")
        grid = match[0]
    else:
        scalar = [g for g in grids if g["type"].lower() in SCALAR_TYPES]
        dens = [g for g in scalar if g["name"] == "density"]
        if dens:
            grid = dens[0]
        elif len(scalar) == 1 or len(grids) == 1:
            grid = (scalar or grids)[0]
        else:
            raise VdbError(f"{path} holds grids {names}; set volume.array to one of them")
    if grid["type"].lower() not in SCALAR_TYPES:
        raise VdbError(f"expected a scalar grid {grid['name']!r} in {path}, got type "
                       f"{grid['type']}")
    return grid


# ---------------------------------------------------------------------------
# OpenVDB, in a child process

#: run by the Python that has OpenVDB's bindings: ``argv = [path, grid index or
#: "", out.npy or ""]``; prints one JSON line (the grids, or an error). A grid is
#: read by name, or with every grid of the file where it has none (OpenVDB reads
#: single grids by name only)
_CHILD = r"""
import json, sys
try:
    import pyopenvdb as vdb
except ImportError:
    try:
        import openvdb as vdb
    except ImportError as exc:
        print(json.dumps({"missing": str(exc)})); sys.exit(0)
path, want, out = sys.argv[1], sys.argv[2], sys.argv[3] or None
try:
    grids = vdb.readAllGridMetadata(path)
except Exception as exc:
    print(json.dumps({"error": str(exc).splitlines()[0] if str(exc) else type(exc).__name__}))
    sys.exit(0)
info = [{"name": g.name, "type": g.valueTypeName, "class": g.gridClass} for g in grids]
if out is None:
    print(json.dumps({"grids": info})); sys.exit(0)
import numpy as np
index = int(want)
name = info[index]["name"]
g = vdb.read(path, name) if name else vdb.readAll(path)[0][index]
lo, hi = g.evalActiveVoxelBoundingBox()
counts = [max(h - l + 1, 0) for l, h in zip(lo, hi)]
if min(counts) <= 0:
    print(json.dumps({"error": "grid %r has no active voxels" % name})); sys.exit(0)
dtype = {"double": np.float64, "int32": np.int32, "int64": np.int64, "bool": np.bool_}.get(
    g.valueTypeName, np.float32)
a = np.empty(counts, dtype=dtype)                    # (x, y, z), as OpenVDB indexes
g.copyToArray(a, ijk=lo)
np.save(out, np.ascontiguousarray(a.transpose(2, 1, 0), dtype=np.float32))  # (z, y, x)
print(json.dumps({"voxel_size": list(g.transform.voxelSize()), "lo": list(lo),
                  "counts": counts, "background": float(g.background)}))
"""


def openvdb_python() -> Optional[str]:
    """The first interpreter of :data:`OPENVDB_ENV` and :data:`OPENVDB_PYTHONS`
    that imports OpenVDB's bindings, or None (looked up once per setting)."""
    return _find_openvdb_python(os.environ.get(OPENVDB_ENV) or None, tuple(OPENVDB_PYTHONS))


@functools.lru_cache(maxsize=8)
def _find_openvdb_python(env: Optional[str], candidates: tuple) -> Optional[str]:
    for cand in ([env] if env else []) + list(candidates):
        exe = shutil.which(cand)
        if exe is None:
            continue
        r = subprocess.run([exe, "-c", "import importlib.util as u, sys; sys.exit(0 if "
                            "u.find_spec('pyopenvdb') or u.find_spec('openvdb') else 1)"],
                           capture_output=True, env=_child_env())
        if r.returncode == 0:
            return exe
    return None


def _child_env() -> dict:
    """The child's environment: without this process's virtual environment
    and Python paths, which would hand it NumPy 2."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV", "PYTHONSTARTUP")}
    return env


def _run_child(exe: str, path: Path, grid: Optional[str], out: Optional[str]) -> dict:
    r = subprocess.run([exe, "-c", _CHILD, str(path), grid or "", out or ""],
                       capture_output=True, text=True, env=_child_env())
    line = r.stdout.strip().splitlines()[-1] if r.stdout.strip() else ""
    try:
        reply = json.loads(line)
    except ValueError:
        err = (r.stderr.strip().splitlines() or ["no output"])[-1]
        raise VdbError(f"cannot read {path} (OpenVDB reader exited {r.returncode}: {err})"
                       ) from None
    if "missing" in reply:
        raise VdbError(OPENVDB_HINT)
    if "error" in reply:
        raise VdbError(f"cannot read {path} ({reply['error']})")
    return reply


def vdb_grids(path: Path) -> list[dict]:
    """The grids of a ``.vdb`` file: ``name``, ``type``, ``class``."""
    exe = openvdb_python()
    if exe is None:
        raise VdbError(OPENVDB_HINT)
    return _run_child(exe, path, None, None)["grids"]


def read_vdb(path: Path, grid: Optional[str] = None
             ) -> tuple[np.ndarray, tuple[float, float, float]]:
    """A ``.vdb`` grid as a dense ``(z, y, x)`` float32 array and its voxel size.

    Raises
    ------
    VdbError
        No OpenVDB bindings, an unreadable file, no such grid, a vector grid.
    """
    exe = openvdb_python()
    if exe is None:
        raise VdbError(OPENVDB_HINT)
    grids = _run_child(exe, path, None, None)["grids"]
    index = grids.index(_pick(path, grids, grid))
    with tempfile.TemporaryDirectory(prefix="volgi-vdb-") as tmp:
        out = str(Path(tmp) / "grid.npy")
        reply = _run_child(exe, path, str(index), out)
        _check_dense(path, reply["counts"])
        a = np.load(out)                                          # (z, y, x) float32
    return a, tuple(float(v) for v in reply["voxel_size"])       # type: ignore[return-value]


# ---------------------------------------------------------------------------
# NanoVDB, through Warp

_KERNELS: dict = {}


def _lookup_kernels(wp) -> dict:
    """The two read-out kernels (float and integer grids), made once."""
    if _KERNELS:
        return _KERNELS

    @wp.kernel
    def dense_f(volume: wp.uint64, lo: wp.vec3i, out: wp.array3d(dtype=wp.float32)):
        i, j, k = wp.tid()
        out[k, j, i] = wp.volume_lookup_f(volume, lo[0] + i, lo[1] + j, lo[2] + k)

    @wp.kernel
    def dense_i(volume: wp.uint64, lo: wp.vec3i, out: wp.array3d(dtype=wp.float32)):
        i, j, k = wp.tid()
        out[k, j, i] = wp.float32(wp.volume_lookup_i(volume, lo[0] + i, lo[1] + j, lo[2] + k))

    _KERNELS.update(float=dense_f, int32=dense_i)
    return _KERNELS


def _warp():
    """Warp, started as the backends start it (quietly, their kernel cache)."""
    from .errors import MethodError
    from .registry import family_runner
    try:
        family_runner("warp")
        import warp as wp
    except (MethodError, ImportError) as exc:
        raise VdbError(f"reading .nvdb needs Warp ({exc})") from None
    return wp


def _nvdb_grids(wp, path: Path) -> list:
    try:
        with open(path, "rb") as f:
            first = wp.Volume.load_from_nvdb(f, device="cpu")
    except Exception as exc:  # noqa: BLE001 - any reader failure is a file error
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise VdbError(f"cannot read {path} ({msg})") from None
    grids = [first]
    while True:
        nxt = grids[-1].load_next_grid()
        if nxt is None:
            return grids
        grids.append(nxt)


def read_nvdb(path: Path, grid: Optional[str] = None
              ) -> tuple[np.ndarray, tuple[float, float, float]]:
    """A ``.nvdb`` grid as a dense ``(z, y, x)`` float32 array and its voxel size.

    Raises
    ------
    VdbError
        No Warp, an unreadable file, no such grid, a vector or index grid.
    """
    wp = _warp()
    volumes = _nvdb_grids(wp, path)
    infos = [v.get_grid_info() for v in volumes]
    table = [{"name": i.name, "type": "index" if v.is_index else i.type_str}
             for v, i in zip(volumes, infos)]
    chosen = _pick(path, table, grid)
    vol = volumes[table.index(chosen)]
    kind = "int32" if chosen["type"] == "int32" else "float"
    if chosen["type"] not in ("float", "int32"):
        raise VdbError(f"expected a float or int32 grid {chosen['name']!r} in {path}, got "
                       f"{chosen['type']} (Warp looks up only those)")
    if vol.get_voxel_count() == 0:
        raise VdbError(f"grid {chosen['name']!r} in {path} has no active voxels")
    ijk = vol.get_voxels().numpy()                                 # (N, 3) active voxels
    lo, hi = ijk.min(axis=0), ijk.max(axis=0)
    counts = [int(c) for c in hi - lo + 1]                         # (nx, ny, nz)
    _check_dense(path, counts)
    out = wp.zeros((counts[2], counts[1], counts[0]), dtype=wp.float32, device="cpu")
    wp.launch(_lookup_kernels(wp)[kind], dim=tuple(counts), device="cpu",
              inputs=[vol.id, wp.vec3i(*(int(c) for c in lo)), out])
    a = out.numpy()                                                # (z, y, x) float32
    return a, tuple(float(v) for v in vol.get_voxel_size())       # type: ignore[return-value]


def main(argv: Optional[list[str]] = None) -> int:
    """``python -m volgi.vdb FILE``: the grids a sparse-volume file holds."""
    args = sys.argv[1:] if argv is None else argv
    for name in args:
        path = Path(name)
        try:
            if path.suffix.lower() == ".nvdb":
                wp = _warp()
                for v in _nvdb_grids(wp, path):
                    i = v.get_grid_info()
                    print(f"{path}: {i.name!r} {'index' if v.is_index else i.type_str}, "
                          f"{v.get_voxel_count()} active voxels, voxel size "
                          f"{v.get_voxel_size()}")
            else:
                for g in vdb_grids(path):
                    print(f"{path}: {g['name']!r} {g['type']} ({g['class']})")
        except VdbError as exc:
            print(f"volgi.vdb: error: {exc}", file=sys.stderr)
            return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
