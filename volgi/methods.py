"""The one registry of rendering methods and backends.

The CLI, the bench and the tests all read :data:`METHODS` and :data:`BACKENDS`
and render through :func:`render`.
"""
from __future__ import annotations

import weakref
from dataclasses import dataclass, field
from typing import Any, Callable, Optional

import numpy as np

from .features import Features, method_features, plan_features
from .scene import Scene


@dataclass(frozen=True)
class MethodInfo:
    name: str
    summary: str
    backends: tuple[str, ...]
    reference: bool = False


CPU_BACKENDS = ("numpy", "torch", "torch-cuda")
WARP_BACKENDS = ("warp", "warp-cpu", "warp-cuda")
BACKENDS = CPU_BACKENDS + WARP_BACKENDS

METHODS: dict[str, MethodInfo] = {m.name: m for m in (
    MethodInfo("emission_absorption", "local emission and absorption, no light transport",
               BACKENDS),
    MethodInfo("single", "single scattering, unattenuated light (no shadows)", BACKENDS),
    MethodInfo("shadowed", "single scattering with volumetric shadows (half-angle slicing)",
               BACKENDS),
    MethodInfo("multiple", "shadows + approximate multiple scattering (Kniss 2003)", BACKENDS),
    MethodInfo("shadow_volume", "shadows from a light-attenuation volume swept first",
               BACKENDS),
    MethodInfo("raymarch_single", "ground truth: exact single scattering by ray marching",
               WARP_BACKENDS, reference=True),
    MethodInfo("pathtrace", "ground truth: Monte Carlo path tracing of the full RTE",
               WARP_BACKENDS, reference=True),
)}


@dataclass
class RenderResult:
    """What every method returns.

    ``image``: ``(H, W, 3)`` float32 linear radiance, finite. ``std_error``:
    per-pixel standard error of ``image`` (Monte Carlo methods) or None.
    ``trace``: per-stage buffers when tracing was asked for. ``info``: backend,
    device, timings in seconds and whatever the method reports.
    """

    image: np.ndarray
    features: Features
    std_error: Optional[np.ndarray] = None
    trace: Optional[dict] = None
    info: dict[str, Any] = field(default_factory=dict)


class MethodError(ValueError):
    """A method or backend that cannot be used as asked."""


def resolve_backend(backend: str) -> str:
    """Turn ``warp`` into ``warp-cuda`` or ``warp-cpu`` by what is present."""
    if backend not in BACKENDS:
        raise MethodError(f"backend: expected one of {', '.join(BACKENDS)}, got {backend!r}")
    if backend == "warp":
        from gpu_warp.device import cuda_available
        return "warp-cuda" if cuda_available() else "warp-cpu"
    return backend


_CHECKED = weakref.WeakValueDictionary()   # id(sigma_t) -> sigma_t already checked


def _check_medium(medium) -> None:
    """Reject a medium no backend can render (NaN, inf or negative extinction,
    albedo outside [0, 1]) before anything is allocated. Checked once per
    extinction array, so benches that render a medium many times pay once."""
    sig = medium.sigma_t
    if _CHECKED.get(id(sig)) is sig:
        return
    if sig.ndim != 3:
        raise MethodError(f"medium.sigma_t: expected a 3-D (z, y, x) array, got shape {sig.shape}")
    if sig.size and not (np.isfinite(sig).all() and sig.min() >= 0):
        raise MethodError("medium.sigma_t: expected finite, non-negative extinction "
                          "(found NaN, inf or a negative value)")
    if medium.albedo is not None and medium.albedo.size and not (
            np.isfinite(medium.albedo).all() and medium.albedo.min() >= 0
            and medium.albedo.max() <= 1):
        raise MethodError("medium.albedo: expected values in [0, 1]")
    _CHECKED[id(sig)] = sig


def render(scene: Scene, method: Optional[str] = None, backend: str = "numpy", *,
           medium=None, trace: Optional[set] = None, progress: bool = False,
           features: Optional[Features] = None, **options) -> RenderResult:
    """Render ``scene`` with ``method`` on ``backend``.

    Parameters
    ----------
    scene : Scene
    method : str, optional
        A key of :data:`METHODS`; defaults to ``scene.render.method``.
    backend : str
        A member of :data:`BACKENDS`.
    medium : GridMedium, optional
        The prepared medium (built from the scene when not given).
    trace : set of str, optional
        Stage names whose buffers are recorded per slice (``{"all"}`` for all).
    features : Features, optional
        Force a feature set (the bench's "full pipeline" baseline); defaults to
        :func:`volgi.features.plan_features`.
    """
    method = method or scene.render.method
    if method not in METHODS:
        raise MethodError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
    backend = resolve_backend(backend)
    info = METHODS[method]
    if backend not in info.backends:
        raise MethodError(f"backend: method {method} runs on {', '.join(info.backends)}, "
                          f"not {backend}")
    if medium is None:
        from cpu_reference.transfer import prepare_medium
        medium = prepare_medium(scene)
    _check_medium(medium)
    if features is None:
        features = plan_features(scene, method, medium)
    features = features & method_features(method)
    if backend in CPU_BACKENDS:
        from cpu_reference.methods import render_reference
        result = render_reference(scene, medium, method, backend, features=features,
                                  trace=trace, progress=progress, **options)
    else:
        from gpu_warp.methods import render_warp
        result = render_warp(scene, medium, method, backend, features=features,
                             trace=trace, progress=progress, **options)
    img = result.image
    if not np.all(np.isfinite(img)):
        raise FloatingPointError(f"{method} on {backend} produced non-finite pixels")
    result.info.setdefault("method", method)
    result.info.setdefault("backend", backend)
    return result
