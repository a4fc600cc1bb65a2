"""Array backends of the CPU reference: one code path for NumPy and Torch.

The reference is written against the Python array API through
``array_api_compat``; this module picks the namespace and device for a backend
name and converts results back to NumPy.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Backend:
    """An array namespace and device. ``xp`` follows the array API."""

    name: str
    xp: Any
    device: Any
    dtype: Any

    def asarray(self, x, dtype=None):
        """Upload ``x`` in the working precision (``np.float64``: in float64)."""
        dt = self.xp.float64 if dtype is np.float64 else (dtype or self.dtype)
        if not isinstance(x, np.ndarray):
            x = np.asarray(x)
        return self.xp.asarray(np.ascontiguousarray(x), dtype=dt, device=self.device)

    def to_numpy(self, x) -> np.ndarray:
        if isinstance(x, np.ndarray):
            return x
        return x.detach().cpu().numpy()

    def synchronize(self) -> None:
        if self.name == "torch-cuda":
            import torch
            torch.cuda.synchronize()


def get_backend(name: str = "numpy", precision: str = "float32") -> Backend:
    """Return the :class:`Backend` for ``numpy``, ``torch`` or ``torch-cuda``.

    ``precision`` is ``float32`` (the default) or ``float64`` (used to derive
    the tolerances of faster paths from the float32/float64 gap).
    """
    if precision not in ("float32", "float64"):
        raise ValueError(f"precision: expected float32 or float64, got {precision!r}")
    if name == "numpy":
        import array_api_compat.numpy as xp
        return Backend(name, xp, "cpu", getattr(xp, precision))
    if name in ("torch", "torch-cuda"):
        import torch
        import array_api_compat.torch as xp
        if name == "torch-cuda" and not torch.cuda.is_available():
            raise RuntimeError("backend: torch-cuda asked for but torch finds no CUDA device")
        device = torch.device("cuda:0" if name == "torch-cuda" else "cpu")
        return Backend(name, xp, device, getattr(xp, precision))
    raise ValueError(f"backend: expected numpy, torch or torch-cuda, got {name!r}")
