"""Where a bench run ran: library versions, the git commit, CPU and device names,
and whether a backend can run here at all.

Every row of the :class:`~bench.store.ResultStore` carries these (``versions``,
``git_commit``, ``device``), so that two result folders can be compared.
"""
from __future__ import annotations

import importlib.metadata
import os
import platform
import subprocess
from pathlib import Path
from typing import Optional

from volgi import render as vm

REPO = Path(__file__).resolve().parents[1]
#: Libraries whose installed versions every row records.
LIBRARIES = ("numpy", "torch", "warp-lang", "scikit-image", "colour-science", "matplotlib",
             "tqdm", "vtk", "pyvista", "mitsuba")


def library_versions() -> dict:
    """Installed versions of the libraries the bench touches (no imports)."""
    out = {"python": platform.python_version()}
    for name in LIBRARIES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            pass
    return out


def git_commit() -> str:
    """``HEAD`` of the repository, with ``+dirty`` when tracked files changed."""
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


def device_name(backend: str) -> str:
    """A readable name of the device a backend runs on."""
    try:
        if backend == "torch-cuda":
            import torch
            return torch.cuda.get_device_name(0)
        if backend in ("warp-cuda", "warp"):
            from gpu_warp.device import cuda_available, init_warp
            if cuda_available():
                return init_warp().get_device("cuda:0").name
    except Exception:  # noqa: BLE001 - a name is best effort
        pass
    return cpu_name()


def backend_unavailable(backend: str) -> Optional[str]:
    """Why ``backend`` cannot run here, or None when it can."""
    try:
        if backend in ("torch", "torch-cuda"):
            import torch
            if backend == "torch-cuda" and not torch.cuda.is_available():
                return "torch finds no CUDA device"
        elif backend in ("warp", "warp-cpu", "warp-cuda"):
            from gpu_warp.device import cuda_available, init_warp
            init_warp()
            if backend == "warp-cuda" and not cuda_available():
                return "Warp finds no CUDA device"
        elif backend not in vm.BACKENDS:
            return f"unknown backend {backend!r}"
    except Exception as exc:  # noqa: BLE001 - any import failure is a reason
        return f"{type(exc).__name__}: {exc}"
    return None
