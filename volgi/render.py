"""The API: render a scene with a method on a backend.

It validates the request against the registries (:mod:`volgi.registry`),
prepares the medium, plans the features (:func:`volgi.features.plan_features`)
and hands the method's entry to the runner its backend family registered
(:func:`volgi.registry.family_runner`). The backend packages register
themselves when imported and load their stage code on the first render, so
rendering on NumPy never loads Warp, and this module imports no backend: a
script of its own imports :mod:`measure` (which imports both) or the backend
package it renders on first, else :func:`render` says so in one line.
"""
from __future__ import annotations

import weakref
from typing import Optional

import numpy as np

from .errors import MethodError
from .features import Features, method_features, plan_features
from .medium import check_extinction
from .transfer_functions import prepare_medium
from .registry import BACKENDS, CPU_BACKENDS, METHODS, WARP_BACKENDS, family_runner
from .results import RenderResult
from .scene import Scene

__all__ = ["render", "resolve_backend", "RenderResult", "MethodError",
           "METHODS", "BACKENDS", "CPU_BACKENDS", "WARP_BACKENDS"]


def resolve_backend(backend: str) -> str:
    """Turn ``warp`` into ``warp-cuda`` or ``warp-cpu`` by what is present."""
    if backend not in BACKENDS:
        raise MethodError(f"backend: expected one of {', '.join(BACKENDS)}, got {backend!r}")
    if BACKENDS[backend].device == "auto":
        cuda = family_runner(BACKENDS[backend].family).cuda_available()
        return "warp-cuda" if cuda else "warp-cpu"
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
    check_extinction(sig)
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
        medium = prepare_medium(scene)
    _check_medium(medium)
    if features is None:
        features = plan_features(scene, method, medium)
    features = features & method_features(method)
    family = BACKENDS[backend].family
    result = family_runner(family).render(info.entry[family], scene, medium, method, backend,
                                          features=features, trace=trace, progress=progress,
                                          **options)
    img = result.image
    if not np.all(np.isfinite(img)):
        raise FloatingPointError(f"{method} on {backend} produced non-finite pixels")
    result.info.setdefault("method", method)
    result.info.setdefault("backend", backend)
    return result
