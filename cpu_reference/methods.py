"""The CPU reference's entry point for the method registry (:mod:`volgi.methods`)."""
from __future__ import annotations

import time

from volgi.features import Features
from volgi.medium import GridMedium
from volgi.methods import MethodError, RenderResult
from volgi.scene import Scene

from .backend import get_backend
from .shadow_volume import render_shadow_volume
from .slicer import render_half_angle

SLICERS = {
    "emission_absorption": render_half_angle,
    "single": render_half_angle,
    "shadowed": render_half_angle,
    "multiple": render_half_angle,
}


def render_reference(scene: Scene, medium: GridMedium, method: str, backend: str, *,
                     features: Features, trace=None, progress=False, precision="float32",
                     **options) -> RenderResult:
    """Render with the NumPy/Torch reference slicer."""
    if options:
        raise MethodError(f"options: the CPU reference takes none of {sorted(options)}")
    B = get_backend(backend, precision)
    t0 = time.perf_counter()
    if method == "shadow_volume":
        img, tr = render_shadow_volume(B, scene, medium, features, trace, progress)
    elif method in SLICERS:
        img, tr = SLICERS[method](B, scene, medium, method, features, trace, progress)
    else:
        raise MethodError(f"method: {method} is not a slicer method of the CPU reference")
    dt = time.perf_counter() - t0
    return RenderResult(img, features, trace=tr,
                        info={"seconds": dt, "device": str(B.device), "precision": precision})
