"""The rival a user would pick today: a low-spp path tracer with a denoiser.

``pathtrace_oidn`` renders :func:`gpu_warp.pathtrace.render_pathtrace` at a
few samples per pixel and hands the image to Intel Open Image Denoise
(``pyoidn``, its ``RT`` filter with ``hdr=True``: the input is linear
radiance), optionally with the first collision's albedo and normal as guides
(``aux``; measured on the cloud at 128x128 and 1-64 spp they do not help:
relative L2 0.0953 with them against 0.0935 without at 4 spp, so they are off
by default). On a CUDA backend the denoiser runs on OIDN's CUDA device on
the image where the path tracer left it (Warp and Torch share the memory:
:func:`denoise_on_device`), elsewhere on its CPU device. The frame time includes the
denoiser. The result is biased (a denoiser trades noise for blur), so it has
no standard error; the bench scores it against the converged path tracer like
any approximation.
"""
from __future__ import annotations

import importlib.abc
import sys
import threading
import time

import numpy as np

from volgi.errors import MethodError
from volgi.features import Features
from volgi.medium import GridMedium
from volgi.results import RenderResult
from volgi.scene import Scene

from .pathtrace import render_pathtrace


def oidn_denoise(color: np.ndarray, albedo=None, normal=None, cuda: bool = False) -> np.ndarray:
    """Denoise ``(H, W, 3)`` float32 linear radiance with OIDN's ``RT`` filter
    (``hdr=True``), on OIDN's CUDA device when ``cuda`` (via Torch tensors)."""
    try:
        pyoidn = load_pyoidn(cuda)
    except ImportError as exc:   # an optional dependency of the rival only
        raise MethodError("pathtrace_oidn: needs pyoidn (pip install pyoidn)") from exc
    guides = [np.ascontiguousarray(a, np.float32) if a is not None else None
              for a in (albedo, normal)]
    if guides[0] is not None:
        guides[0] = np.clip(guides[0], 0.0, 1.0)
    if guides[1] is not None:
        guides[1] = np.clip(guides[1], -1.0, 1.0)
    rgb = np.ascontiguousarray(np.maximum(color, 0.0), np.float32)
    if cuda:
        import torch
        to = lambda a: None if a is None else torch.from_numpy(a).cuda()  # noqa: E731
        out = pyoidn.denoise(to(rgb), to(guides[0]), to(guides[1]), hdr=True)
        return out.cpu().numpy()
    return pyoidn.denoise(rgb, guides[0], guides[1], hdr=True)


class _TorchHidden(importlib.abc.MetaPathFinder):
    """Refuses ``torch`` to the one thread that made it; other threads import as usual."""

    def __init__(self):
        self.thread = threading.get_ident()

    def find_spec(self, name, path=None, target=None):
        if threading.get_ident() == self.thread and name.split(".")[0] == "torch":
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None


def load_pyoidn(cuda: bool):
    """``pyoidn``, imported without Torch where no CUDA denoise can follow.

    pyoidn imports Torch when it is installed, only to accept Torch tensors; a
    CPU denoise passes NumPy arrays, and on the 2-core CPU that import is
    1.0-1.5 s of a 4 s plan (issue 29). Where Warp sees a CUDA device, or Torch
    is already loaded, pyoidn is imported as it is, because the CUDA denoise
    needs its Torch support.
    """
    if cuda or "pyoidn" in sys.modules or "torch" in sys.modules or _cuda_present():
        import pyoidn
        return pyoidn
    hidden = _TorchHidden()
    sys.meta_path.insert(0, hidden)
    try:
        import pyoidn
    finally:
        sys.meta_path.remove(hidden)
    return pyoidn


def _cuda_present() -> bool:
    import warp as wp
    return bool(wp.is_cuda_available())


def render_pathtrace_denoised(scene: Scene, medium: GridMedium, device: str,
                              features: Features, *, method: str = "pathtrace_oidn",
                              trace=None, progress: bool = False, spp: int | None = None,
                              aux: bool = False, seed: int | None = None,
                              **options) -> RenderResult:
    """Path-trace at ``spp`` (default ``scene.render.spp``) and denoise.

    ``aux``: pass the first collision's albedo and normal to the denoiser.
    ``info`` has ``pathtrace_seconds`` and ``denoise_seconds``; ``seconds`` is
    their sum (the frame time of the rival).
    """
    t0 = time.perf_counter()
    spp = int(scene.render.spp if spp is None else spp)
    noisy = render_pathtrace(scene, medium, device, features, spp=spp, seed=seed, aov=aux,
                             progress=progress, **options)
    t1 = time.perf_counter()
    albedo = noisy.info.pop("aov_albedo", None)
    normal = noisy.info.pop("aov_normal", None)
    on_device = str(device).startswith("cuda") and albedo is None
    if on_device:
        out = denoise_on_device(noisy.device_image)
    else:
        image = oidn_denoise(noisy.image, albedo, normal, cuda=str(device).startswith("cuda"))
        image = np.nan_to_num(image, nan=0.0, posinf=0.0, neginf=0.0).astype(np.float32)
    t2 = time.perf_counter()
    info = {**noisy.info, "method": method, "aux": bool(aux), "noisy_rel_error":
            noisy.info.get("rel_error"), "pathtrace_seconds": t1 - t0,
            "denoise_seconds": t2 - t1, "seconds": t2 - t0}
    info.pop("rel_error", None)
    if on_device:   # OIDN's call is synchronous and is device work Warp's timing cannot see
        info["external_device_seconds"] = t2 - t1
        return RenderResult(None, features, info=info, fetch=out.fetch, device_image=out)
    return RenderResult(image=image, features=features, std_error=None, info=info)


def denoise_on_device(noisy):
    """OIDN's CUDA device on the path tracer's image where it lies: the Warp
    array seen by Torch without a copy (``wp.to_torch``), denoised, and the
    result seen by Warp the same way; NaN and inf made 0 there. Returns a
    :class:`gpu_warp.frame_image.DeviceImage` (it holds the Torch tensor)."""
    import torch
    pyoidn = load_pyoidn(True)
    import warp as wp
    from .frame_image import DeviceImage
    wp.synchronize_device(noisy.pixels.device)     # OIDN runs on Torch's stream
    rgb = torch.clamp(wp.to_torch(noisy.pixels).reshape(*noisy.hw, 3), min=0.0).contiguous()
    out = torch.nan_to_num(pyoidn.denoise(rgb, hdr=True), nan=0.0, posinf=0.0, neginf=0.0)
    out = out.reshape(-1, 3).contiguous()
    torch.cuda.synchronize()
    img = DeviceImage(wp.from_torch(out, dtype=wp.vec3), noisy.hw)
    img.keep = out
    return img
