"""Warp start-up and device choice, shared by every gpu_warp module."""
from __future__ import annotations

import functools
import os


@functools.lru_cache(maxsize=None)
def init_warp():
    """Import and initialise Warp once (quietly) and return the module."""
    import warp as wp
    wp.config.quiet = True                      # Warp < 1.10
    if hasattr(wp, "LOG_WARNING"):               # Warp >= 1.10: start-up and module-load lines
        wp.config.log_level = wp.LOG_WARNING
    cache = os.environ.get("VOLGI_WARP_CACHE")
    if cache:
        wp.config.kernel_cache_dir = cache
    wp.init()
    return wp


def cuda_available() -> bool:
    try:
        return init_warp().is_cuda_available()
    except Exception:  # no warp, no driver
        return False


def warp_device(backend: str) -> str:
    """Map a backend name to a Warp device string."""
    if backend == "warp":
        return "cuda:0" if cuda_available() else "cpu"
    if backend == "warp-cpu":
        return "cpu"
    if backend == "warp-cuda":
        if not cuda_available():
            raise RuntimeError("backend: warp-cuda asked for but Warp finds no CUDA device")
        return "cuda:0"
    raise ValueError(f"backend: expected warp, warp-cpu or warp-cuda, got {backend!r}")


def available_warp_devices() -> list[str]:
    """Devices the conformance tests run on: always ``cpu``, plus ``cuda:0``."""
    return ["cpu"] + (["cuda:0"] if cuda_available() else [])


def register_cap(registers: int) -> dict:
    """``wp.kernel`` options that cap a kernel at ``registers`` a thread on
    CUDA (``__maxnreg__``); none for 0 or for a Warp without the option."""
    import inspect

    wp = init_warp()
    if not registers or "cuda_max_registers" not in inspect.signature(wp.kernel).parameters:
        return {}
    return {"cuda_max_registers": int(registers)}
