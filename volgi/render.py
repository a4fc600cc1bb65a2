"""The API: render a scene with a method on a backend.

It validates the request against the registries (:mod:`volgi.registry`),
prepares the medium, builds it resident on the backend (:class:`Renderer`),
plans the features (:func:`volgi.features.plan_features`) and hands the
method's entry, with the resident state, to the runner its backend family
registered (:func:`volgi.registry.family_runner`). The backend packages register
themselves when imported and load their stage code on the first render, so
rendering on NumPy never loads Warp, and this module imports no backend: a
script of its own imports :mod:`measure` (which imports both) or the backend
package it renders on first, else :func:`render` says so in one line.
"""
from __future__ import annotations

import time
from typing import Optional

import numpy as np

from .errors import MethodError
from .features import Features, method_features, plan_features
from .transfer_functions import prepare_medium
from .limits import refuse_memory
from .registry import BACKENDS, CPU_BACKENDS, METHODS, WARP_BACKENDS, default_backend, \
    family_runner
from .results import RenderResult
from .scene import Scene

__all__ = ["render", "Renderer", "resolve_backend", "RenderResult", "MethodError",
           "METHODS", "BACKENDS", "CPU_BACKENDS", "WARP_BACKENDS"]


def resolve_backend(backend: str) -> str:
    """Turn ``warp`` into ``warp-cuda`` or ``warp-cpu`` by what is present."""
    if backend not in BACKENDS:
        raise MethodError(f"backend: expected one of {', '.join(BACKENDS)}, got {backend!r}")
    if BACKENDS[backend].device == "auto":
        cuda = family_runner(BACKENDS[backend].family).cuda_available()
        return "warp-cuda" if cuda else "warp-cpu"
    return backend


def _check_medium(medium) -> None:
    """Reject a medium no backend can render (not 3-D, albedo outside [0, 1])
    before anything is allocated: once per build. Its extinction is checked by
    the backend's state where it lies (:meth:`volgi.resident.ResidentState.check_medium`)."""
    sig = medium.sigma_t
    if sig.ndim != 3:
        raise MethodError(f"medium.sigma_t: expected a 3-D (z, y, x) array, got shape {sig.shape}")
    if medium.albedo is not None and medium.albedo.size and not (
            np.isfinite(medium.albedo).all() and medium.albedo.min() >= 0
            and medium.albedo.max() <= 1):
        raise MethodError("medium.albedo: expected values in [0, 1]")


class Renderer:
    """A scene's medium resident on one backend: built once, then frames.

    The build prepares the medium (unless one is given), checks it, refuses it
    in one line when it cannot fit the device, and has the backend put on its
    device everything a frame reads that depends on neither the camera nor the
    light (:class:`volgi.resident.ResidentState`). :meth:`render` is a frame:
    the camera, the light and the method's settings come with it, and it makes
    no pass over the host volume. Light state (photon grids, diffusion
    solutions, light buffers) stays in the object between frames.

    Parameters
    ----------
    scene : Scene
        The scene; a frame may pass another with the same medium (a moved
        camera or light).
    backend : str, optional
        A member of :data:`BACKENDS` (default: the fastest that runs
        ``scene.render.method``, :func:`volgi.registry.default_backend`).
    medium : GridMedium, optional
        The prepared medium (default: prepared from ``scene``).

    Attributes
    ----------
    build_seconds : float
        Wall time of the build (medium preparation excluded:
        ``prepare_seconds``).
    """

    def __init__(self, scene: Scene, backend: Optional[str] = None, *, medium=None):
        self.scene = scene
        self.backend = resolve_backend(backend or default_backend(scene.render.method))
        self.family = BACKENDS[self.backend].family
        t0 = time.perf_counter()
        self.medium = prepare_medium(scene) if medium is None else medium
        t1 = time.perf_counter()
        self.state = self._build(scene, self.medium)
        self.prepare_seconds, self.build_seconds = t1 - t0, time.perf_counter() - t1

    def _build(self, scene: Scene, medium):
        _check_medium(medium)
        runner = family_runner(self.family)
        check_device_memory(scene, medium, runner.memory_bytes(self.backend), self.backend)
        state = runner.resident(medium, self.backend)
        state.check_medium(medium)
        state.build_all(scene)
        state.take_build_seconds()
        return state

    def update(self, medium) -> None:
        """An explicit change of medium (a new transfer function, density
        scale): the resident parts and the light state are built anew."""
        t0 = time.perf_counter()
        self.medium, self.state = medium, self._build(self.scene, medium)
        self.build_seconds = time.perf_counter() - t0

    def forget_light(self, method: Optional[str] = None) -> None:
        """Drop ``method``'s light state, or every method's: its next frame
        solves its light anew."""
        self.state.forget_light(method)

    def render(self, method: Optional[str] = None, *, scene: Optional[Scene] = None,
               trace: Optional[set] = None, progress: bool = False,
               features: Optional[Features] = None, **options) -> RenderResult:
        """One frame of ``method`` (default ``scene.render.method``) for
        ``scene`` (default the build's): the parameters of :func:`render`.
        ``info["resident_build_seconds"]`` is what the frame spent building
        resident parts it was the first to need (0 on a repeat frame),
        ``info["renderer_build_seconds"]`` the build of the object itself."""
        scene = self.scene if scene is None else scene
        method = method or scene.render.method
        info = _method_info(method, self.backend)
        if features is None:
            features = plan_features(scene, method, self.medium)
        features = features & method_features(method)
        result = family_runner(self.family).render(
            info.entry[self.family], scene, self.medium, method, self.backend,
            features=features, trace=trace, progress=progress, state=self.state, **options)
        if result.on_host and not np.all(np.isfinite(result.image)):   # else checked there
            raise FloatingPointError(f"{method} on {self.backend} produced non-finite pixels")
        result.info.setdefault("method", method)
        result.info["backend"] = self.backend          # the one that ran, resolved
        result.info["resident_build_seconds"] = self.state.take_build_seconds()
        result.info["renderer_build_seconds"] = self.build_seconds
        return result


def _method_info(method: str, backend: str):
    if method not in METHODS:
        raise MethodError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
    info = METHODS[method]
    if backend not in info.backends:
        raise MethodError(f"backend: method {method} runs on {', '.join(info.backends)}, "
                          f"not {backend}")
    return info


def check_device_memory(scene: Scene, medium, limit_bytes: Optional[int], backend: str) -> None:
    """Refuse, before anything is allocated on the device, a medium or an
    image whose resident arrays cannot fit ``limit_bytes`` (None: unknown)."""
    if limit_bytes is None:
        return
    vox = int(medium.sigma_t.size)
    grids = 1 + int(medium.albedo is not None) * 3 + int(medium.emission is not None) * 3 \
        + 3 * int(scene.render.surface_shading > 0)
    nx, ny, nz = medium.shape_xyz
    items = [("volume", f"{nx} x {ny} x {nz} voxels", vox * 4 * grids),
             ("camera.width", f"{scene.camera.width} x {scene.camera.height} pixels",
              scene.camera.width * scene.camera.height * DEVICE_BYTES_PER_PIXEL)]
    key, count, need = max(items, key=lambda i: i[2])
    where = str(scene.path) if scene.path is not None else "<scene>"
    refuse_memory(f"{where} on {backend}", key, count, need, limit_bytes,
                  sum(i[2] for i in items))


#: device bytes a frame holds per pixel at most: the path tracer's float64 sums
#: and squares (48), its guides (48), counters (12) and the float32 image (12)
DEVICE_BYTES_PER_PIXEL = 120


def resident_renderer(scene: Scene, medium, backend: str) -> Renderer:
    """The :class:`Renderer` kept on ``medium`` itself for ``backend`` (built
    on first use): a caller that renders the same medium object again reuses
    its resident state by identity, and it goes when the medium goes."""
    kept = medium.__dict__.setdefault("_volgi_renderers", {})
    rd = kept.get(backend)
    if rd is None:
        rd = kept[backend] = Renderer(scene, backend, medium=medium)
    return rd


def render(scene: Scene, method: Optional[str] = None, backend: str = "numpy", *,
           medium=None, trace: Optional[set] = None, progress: bool = False,
           features: Optional[Features] = None, **options) -> RenderResult:
    """Render ``scene`` with ``method`` on ``backend``: one frame of a
    :class:`Renderer` (the one kept on ``medium`` when it is given, so a
    repeat call with the same medium object builds nothing).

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
    backend = resolve_backend(backend)
    _method_info(method, backend)
    rd = (Renderer(scene, backend) if medium is None
          else resident_renderer(scene, medium, backend))
    return rd.render(method, scene=scene, trace=trace, progress=progress, features=features,
                     **options)
