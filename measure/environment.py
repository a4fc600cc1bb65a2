"""Where a bench ran: library versions, the git commit, CPU and device names,
and whether a backend can run here at all.

Every row of the :class:`~bench.store.ResultStore` carries these (``versions``,
``git_commit``, ``device``), and every stand-alone bench script
(:mod:`bench.gpu_slicer_bench`, :mod:`bench.gpu_pathtrace_bench`,
:mod:`bench.torch_baseline`, :mod:`bench.cpu_reference_bench`) writes one
:func:`run_record`, so that two result files can be compared.

Backends are told apart by their registry entry
(:data:`volgi.registry.BACKENDS`: family and device), never by name.
"""
from __future__ import annotations

import importlib.metadata
import os
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Optional

from cpu_reference.backend import get_backend
from gpu_warp.device import cuda_available, init_warp, warp_device
from volgi.registry import BACKENDS

REPO = Path(__file__).resolve().parents[1]
#: Libraries whose installed versions every row records.
LIBRARIES = ("numpy", "torch", "warp-lang", "scikit-image", "colour-science", "matplotlib",
             "tqdm", "vtk", "pyvista", "mitsuba", "drjit", "pyoidn")


def library_versions() -> dict:
    """Installed versions of the libraries the bench touches (no imports)."""
    out = {"python": platform.python_version()}
    for name in LIBRARIES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            pass
    return out


#: written by ``bench/gpu_session.sh``'s caller into the tree that travels to a
#: machine without the repository's history (``git rev-parse HEAD`` > ``.commit``)
COMMIT_FILE = REPO / ".commit"


def git_commit() -> str:
    """``HEAD`` of the repository, with ``+dirty`` when tracked files changed;
    where there is no git history (the GPU machine gets a copy of the tree),
    the hash written into :data:`COMMIT_FILE` before the copy was made."""
    if not (REPO / ".git").exists() and COMMIT_FILE.is_file():
        return COMMIT_FILE.read_text(encoding="utf-8").strip() or "unknown"
    try:
        head = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], cwd=REPO,
                              capture_output=True, text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=REPO, capture_output=True, text=True,
                               timeout=10).stdout.strip()
        return (head + ("+dirty" if dirty else "")) or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def cpu_name() -> str:
    name = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                name = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{name} ({os.cpu_count()} cores)"


def cuda_backend_of(backend: str) -> Optional[str]:
    """The CUDA backend of ``backend``'s family (``torch`` -> ``torch-cuda``;
    None for a name the registry does not hold)."""
    if backend not in BACKENDS:
        return None
    family = BACKENDS[backend].family
    return next((n for n, b in BACKENDS.items() if b.family == family and b.device == "cuda"),
                None)


def cuda_present() -> bool:
    """Whether a CUDA device is here (Warp finds one): a peer then renders on it."""
    return cuda_available()


def warp_device_name(device: str) -> str:
    """The readable name of Warp device ``device`` (``cpu``, ``cuda:0``)."""
    return init_warp().get_device(device).name


def device_name(backend: str) -> str:
    """A readable name of the device a backend runs on."""
    info = BACKENDS.get(backend)
    try:
        if info is not None and info.family == "cpu" and info.device == "cuda":
            import torch
            return torch.cuda.get_device_name(0)
        if info is not None and info.family == "warp" and info.device != "cpu" \
                and cuda_available():
            return warp_device_name("cuda:0")
    except Exception:  # noqa: BLE001 - a name is best effort
        pass
    return cpu_name()


def backend_unavailable(backend: str) -> Optional[str]:
    """Why ``backend`` cannot run here, or None when it can.

    Asks the backend's own device choice (:func:`cpu_reference.backend.get_backend`,
    :func:`gpu_warp.device.warp_device`), so the reason is the one a render
    would fail with.
    """
    info = BACKENDS.get(backend)
    if info is None:
        return f"unknown backend {backend!r}"
    try:
        if info.family == "warp":
            init_warp()
            warp_device(backend)
        else:
            get_backend(backend)
    except Exception as exc:  # noqa: BLE001 - any import failure is a reason
        return f"{type(exc).__name__}: {exc}"
    return None


def run_record(module: str, argv=None, **devices) -> dict:
    """What a stand-alone bench script records about where and how it ran.

    Parameters
    ----------
    module : str
        The script's module (``bench.gpu_slicer_bench``).
    argv : list of str, optional
        Its arguments (default ``sys.argv[1:]``).
    **devices
        Names of the devices it timed (``device="NVIDIA H100 80GB HBM3"``).

    Returns
    -------
    dict
        ``command``, ``date``, ``host``, ``cpu``, ``git_commit``, ``versions``
        (:func:`library_versions`), the OpenBLAS settings that change NumPy's
        speed, and ``devices``.
    """
    args = list(sys.argv[1:] if argv is None else argv)
    return {"command": " ".join(["python", "-m", module] + args),
            "date": time.strftime("%Y-%m-%d %H:%M:%S"), "host": platform.node(),
            "cpu": cpu_name(), "git_commit": git_commit(), "versions": library_versions(),
            "openblas": {k: os.environ.get(k) for k in ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE",
                                                       "OMP_NUM_THREADS")},
            "devices": dict(devices)}
