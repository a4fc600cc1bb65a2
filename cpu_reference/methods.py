"""The CPU reference's family runner (``volgi.registry.FAMILY_RUNNERS["cpu"]``).

:func:`volgi.render.render` resolves a method's ``cpu`` entry (a stage
function such as :func:`cpu_reference.slicer.render_half_angle`) and hands it
here with the request; this builds the array backend, times the call and
wraps the image in a :class:`volgi.results.RenderResult`.
"""
from __future__ import annotations

import time

from volgi.errors import MethodError
from volgi.features import Features
from volgi.medium import GridMedium
from volgi.results import RenderResult
from volgi.scene import Scene

from .backend import get_backend


def run_method(entry, scene: Scene, medium: GridMedium, method: str, backend: str, *,
               features: Features, trace=None, progress=False, precision="float32",
               params=None, **options) -> RenderResult:
    """Render with the NumPy/Torch reference: ``entry(B, scene, medium, method,
    features, trace, progress)`` returns ``(image, trace)``; ``params`` (model
    coefficients, :mod:`volgi.models`) go to the entry as a keyword."""
    if options and not getattr(entry, "takes_options", False):
        raise MethodError(f"options: the CPU reference takes none of {sorted(options)}")
    B = get_backend(backend, precision)
    t0 = time.perf_counter()
    extra = {} if params is None else {"params": params}
    img, tr = entry(B, scene, medium, method, features, trace, progress, **extra, **options)
    dt = time.perf_counter() - t0
    return RenderResult(img, features, trace=tr,
                        info={"seconds": dt, "device": str(B.device), "precision": precision})
