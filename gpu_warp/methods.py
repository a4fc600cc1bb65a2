"""The Warp backend's family runner (registered by ``gpu_warp/__init__.py``)
and the slicer renderers kept in a resident state.

:func:`volgi.render.render` resolves a method's ``warp`` entry (for example
:func:`gpu_warp.slicer.render_half_angle`, :func:`gpu_warp.pathtrace.render_pathtrace`)
and hands it to :func:`run_method` with the request and the medium's resident
state (:class:`gpu_warp.resident.WarpResident`). Slicer renderers live in that
state, keyed by their settings (:func:`get_renderer`), so repeated frames
reuse kernels, buffers and CUDA graphs.
"""
from __future__ import annotations

import functools
import time

import numpy as np

from volgi.errors import MethodError
from volgi.features import Features
from volgi.medium import GridMedium
from volgi.models import build_key
from volgi.results import RenderResult
from volgi.scene import Scene

from .device import init_warp, warp_device
from .resident import resident_for

#: slicer renderers kept per resident state (each holds its light buffers): a
#: plan's pilots cycle through 25-34 settings, which 8 did not hold, so every
#: repeat plan built them again and rendered them uncaptured (issue 29)
MAX_RENDERERS = 64
#: ... and at most this many bytes of their own buffers: on a CPU; on a GPU
#: an eighth of its memory, at most RENDERER_BYTES_GPU
RENDERER_BYTES_CPU = 3 << 29
RENDERER_BYTES_GPU = 1 << 32
#: a slicer renderer's own buffers (the medium's parts it reads are the state's)
OWN_BUFFERS = ("D", "I", "volume", "C", "T", "image", "phase_table", "tap_prop", "tap_lookup")


def renderer_bytes(rd) -> int:
    """The bytes of ``rd``'s own device buffers (Warp's ``capacity``)."""
    return sum(int(getattr(getattr(rd, a, None), "capacity", 0) or 0) for a in OWN_BUFFERS)


@functools.lru_cache(maxsize=None)
def renderer_budget(device: str) -> int:
    """The bytes of renderers a resident state keeps on ``device`` (asked of
    the device once: :func:`get_renderer` is on every frame's path)."""
    if not str(device).startswith("cuda"):
        return RENDERER_BYTES_CPU
    total = int(getattr(init_warp().get_device(device), "total_memory", 0) or 0)
    return min(RENDERER_BYTES_GPU, total // 8) if total else RENDERER_BYTES_GPU


def renderer_key(scene: Scene, method: str, device: str, features: Features, version: int,
                 params=None):
    """Everything a renderer is built for but the medium (whose state holds it),
    the camera pose, the light and a model's continuous coefficients (its
    integer ones, the octave count, are built in)."""
    r = scene.render
    built_in = build_key(method, params)
    return (method, device, features.key(), repr(scene.medium), version,
            r.slices, r.light_buffer, r.taps, r.cone_angle, r.jitter, r.blur,
            r.surface_shading, r.background, r.sampler, r.precision,
            scene.camera.width, scene.camera.height, built_in)


def get_renderer(make, scene: Scene, medium: GridMedium, method: str, device: str,
                 features: Features, version: int = 2, params=None, state=None):
    """The renderer for these settings kept in the resident ``state`` (a fresh
    one of ``medium`` when None), built by ``make(scene, medium, method,
    device, features, version=version, params=params, state=state)`` on first use."""
    state = resident_for(medium, device, state)
    key = (make.__name__,) + renderer_key(scene, method, device, features, version, params)
    return state.kept("renderer", key, lambda: make(scene, medium, method, device, features,
                                                     version=version, params=params,
                                                     state=state), MAX_RENDERERS,
                      max_bytes=renderer_budget(device), size=renderer_bytes)


def render_with_renderer(make, scene: Scene, medium: GridMedium, device: str,
                         features: Features, *, method: str, trace=None, progress=False,
                         version=None, params=None, state=None, **options) -> RenderResult:
    """One slicer frame with a cached renderer built by ``make``.

    ``version``: 1 naive per-slice port, 2 sweeps (default; a trace forces 1).
    ``params``: a fast model's coefficients over its defaults (every call
    renders with exactly these: the renderer is shared, its coefficients not).
    """
    res = unchecked_frame(make, scene, medium, device, features, method=method, trace=trace,
                          version=version, params=params, state=state, **options)
    t0 = time.perf_counter()
    res.device_image.check(f"{method} on {device}")   # a counter read back: the frame has ended
    dt = time.perf_counter() - t0
    res.info.update(seconds=res.info["seconds"] + dt,
                    frame_seconds=res.info["frame_seconds"] + dt)
    return res


def unchecked_frame(make, scene: Scene, medium: GridMedium, device: str, features: Features, *,
                    method: str, trace=None, version=None, params=None, state=None,
                    **options) -> RenderResult:
    """:func:`render_with_renderer` without the finiteness check, for a method
    that adds this frame to a part of its own and checks the sum (``diffusion``,
    ``photon_grid``): one count and read-back a frame, which also waited for the
    slicer's kernels before the rest were launched. ``seconds`` is then the
    launches' host time."""
    if options:
        raise MethodError(f"options: the Warp slicer takes none of {sorted(options)}")
    if version is None:
        version = 1 if trace else 2
    if trace and version != 1:
        raise MethodError("trace: stage buffers are recorded by kernel version 1 only")
    init_warp()
    t0 = time.perf_counter()
    rd = get_renderer(make, scene, medium, method, device, features, version, params, state)
    t1 = time.perf_counter()
    img, tr = rd.render_device(scene, trace=trace, params=params or {})
    t2 = time.perf_counter()
    info = {"seconds": t2 - t0, "build_seconds": t1 - t0, "frame_seconds": t2 - t1,
            "device": device, "kernel_version": version, "sampler": rd.sampler,
            "precision": rd.precision, "modelled": rd.modelled(),
            "kernel_key": features.key(), "cuda_graph": bool(rd.use_graph and not trace)}
    if rd.sampler_note:
        info["sampler_note"] = rd.sampler_note
    return RenderResult(None, features, trace=tr, info=info, fetch=img.fetch, device_image=img)


def run_method(entry, scene: Scene, medium: GridMedium, method: str, backend: str, *,
               features: Features, trace=None, progress=False, params=None, state=None,
               **options) -> RenderResult:
    """Render with the Warp backend (``backend``: warp, warp-cpu or warp-cuda):
    ``entry(scene, medium, device, features, method=..., trace=..., progress=...,
    **options)`` returns the :class:`RenderResult`; ``params`` (model
    coefficients, :mod:`volgi.models`) go to the entry as a keyword. The
    signature of :func:`cpu_reference.methods.run_method`, whose entries take
    the same arguments (the array backend for ``device``)."""
    init_warp()
    device = warp_device(backend)
    extra = {} if params is None else {"params": params}
    return entry(scene, medium, device, features, method=method, trace=trace,
                 progress=progress, state=state, **extra, **options)


class StageRecorder:
    """Stage buffers per slice of a slicer frame (kernel version 1), with the
    keys and layout of :class:`cpu_reference.slicer._Recorder`."""

    def __init__(self, trace, hw, res_v, res_u, light_key="light_buffer"):
        self.want = set(trace or ())
        self.hw, self.R = hw, (res_v, res_u)
        self.light_key = light_key          # the light model's name of D (LightSlots.direct)
        self.out = {}

    def _on(self, key):
        return "all" in self.want or key in self.want

    def eye(self, C, T):
        if self._on("eye_buffer"):
            H, W = self.hw
            self.out.setdefault("eye_buffer", []).append(
                (C.numpy().astype(np.float32).reshape(H, W, -1),
                 T.numpy().astype(np.float32).reshape(H, W, -1)))

    def light(self, D, I, slot):
        if self._on(self.light_key):
            self.out.setdefault(self.light_key, []).append(
                D.numpy()[slot].astype(np.float32).reshape(*self.R, -1))
        if I is not None and I.shape[1] > 1 and self._on("indirect_buffer"):
            self.out.setdefault("indirect_buffer", []).append(
                I.numpy()[slot].astype(np.float32).reshape(*self.R, 3))
