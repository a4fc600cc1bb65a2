"""The CPU reference's family runner (registered by ``cpu_reference/__init__.py``).

:func:`volgi.render.render` resolves a method's ``cpu`` entry (a stage
function such as :func:`cpu_reference.slicer.render_half_angle`) and hands it
here with the request; this builds the array backend, calls the entry and
times it. :func:`gpu_warp.methods.run_method` has the same signature, and so
do the two families' entries: ``entry(scene, medium, target, features, *,
method, trace, progress, params, **options)`` returning a
:class:`volgi.results.RenderResult`, where ``target`` is the
:class:`cpu_reference.backend.Backend` here and the Warp device there.
"""
from __future__ import annotations

import time

from volgi.features import Features
from volgi.medium import GridMedium
from volgi.results import RenderResult
from volgi.scene import Scene

from .backend import get_backend


def run_method(entry, scene: Scene, medium: GridMedium, method: str, backend: str, *,
               features: Features, trace=None, progress=False, params=None,
               precision="float32", state=None, **options) -> RenderResult:
    """Render with the NumPy/Torch reference (``backend``: numpy, torch or
    torch-cuda; ``precision``: float32 or float64); ``params`` (model
    coefficients, :mod:`volgi.models`) go to the entry as a keyword. With a
    resident ``state`` (:class:`cpu_reference.resident.CpuResident`) the
    entry renders its medium view, whose uploads and light state it keeps."""
    B = get_backend(backend, precision)
    if state is not None:
        medium = state.medium
    t0 = time.perf_counter()
    extra = {} if params is None else {"params": params}
    result = entry(scene, medium, B, features, method=method, trace=trace, progress=progress,
                   **extra, **options)
    dt = time.perf_counter() - t0
    result.info = {"seconds": dt, "device": str(B.device), "precision": precision,
                   **result.info}
    return result
