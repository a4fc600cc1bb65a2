"""The Warp backend's entry point for the method registry (:mod:`volgi.methods`).

``render_warp`` dispatches the slicer methods to :class:`gpu_warp.slicer.HalfAngleRenderer`
/ :class:`gpu_warp.shadow_volume.ShadowVolumeRenderer` (cached per medium identity
and settings, so repeated frames reuse kernels, uploads and CUDA graphs) and the
ground-truth methods to :mod:`gpu_warp.raymarch` and :mod:`gpu_warp.pathtrace`.
"""
import time

from volgi.features import Features
from volgi.medium import GridMedium
from volgi.methods import MethodError, RenderResult
from volgi.scene import Scene

from .device import init_warp, warp_device

SLICER_METHODS = ("emission_absorption", "single", "shadowed", "multiple", "shadow_volume")
_RENDERERS: dict = {}
_MAX_CACHED = 8


def renderer_key(scene: Scene, medium: GridMedium, method: str, device: str,
                 features: Features, version: int):
    """Cache key: medium identity + everything but camera pose and light."""
    r = scene.render
    return (id(medium), method, device, features.key(), repr(scene.medium), version,
            r.slices, r.light_buffer, r.taps, r.cone_angle, r.jitter, r.blur,
            r.surface_shading, r.background, r.sampler, r.precision,
            scene.camera.width, scene.camera.height)


def get_renderer(scene: Scene, medium: GridMedium, method: str, device: str,
                 features: Features, version: int = 2):
    """The cached renderer object for these settings (built on first use)."""
    key = renderer_key(scene, medium, method, device, features, version)
    rd = _RENDERERS.get(key)
    if rd is None or rd.medium is not medium:
        if method == "shadow_volume":
            from .shadow_volume import ShadowVolumeRenderer
            rd = ShadowVolumeRenderer(scene, medium, device, features, version=version)
        else:
            from .slicer import HalfAngleRenderer
            rd = HalfAngleRenderer(scene, medium, method, device, features, version=version)
        if len(_RENDERERS) >= _MAX_CACHED:
            _RENDERERS.pop(next(iter(_RENDERERS)))
        _RENDERERS[key] = rd
    return rd


def render_warp(scene: Scene, medium: GridMedium, method: str, backend: str, *,
                features: Features, trace=None, progress=False, version=None,
                **options) -> RenderResult:
    """Render with the Warp backend (``backend``: warp, warp-cpu or warp-cuda).

    ``version`` (slicer methods): 1 naive per-slice port, 2 sweeps (default;
    a trace forces 1).
    """
    wp = init_warp()
    device = warp_device(backend)
    if method == "raymarch_single":
        from .raymarch import render_raymarch_single
        return render_raymarch_single(scene, medium, device, features, trace=trace,
                                      progress=progress, **options)
    if method == "pathtrace":
        from .pathtrace import render_pathtrace
        return render_pathtrace(scene, medium, device, features, progress=progress, **options)
    if method not in SLICER_METHODS:
        raise MethodError(f"method: {method} is not a method of the Warp backend")
    if options:
        raise MethodError(f"options: the Warp slicer takes none of {sorted(options)}")
    if version is None:
        version = 1 if trace else 2
    if trace and version != 1:
        raise MethodError("trace: stage buffers are recorded by kernel version 1 only")
    t0 = time.perf_counter()
    rd = get_renderer(scene, medium, method, device, features, version)
    t1 = time.perf_counter()
    img, tr = rd.render(scene, trace=trace)
    wp.synchronize_device(device)
    t2 = time.perf_counter()
    from .slicer import modelled
    info = {"seconds": t2 - t0, "build_seconds": t1 - t0, "frame_seconds": t2 - t1,
            "device": device, "kernel_version": version, "sampler": rd.sampler,
            "precision": rd.precision, "modelled": modelled(rd.spec),
            "kernel_key": features.key(), "cuda_graph": bool(rd.use_graph and not trace)}
    if rd.wm.note:
        info["sampler_note"] = rd.wm.note
    return RenderResult(img, features, trace=tr, info=info)
