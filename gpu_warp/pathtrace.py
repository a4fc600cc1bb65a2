"""Ground truth ``pathtrace``: unbiased Monte Carlo of the full volume RTE.

One thread per pixel and sample stream per batch (a small image on CUDA is
traced in several streams a pixel, :func:`sample_streams`); the samples of a
batch loop inside the kernel and each thread adds its own ``sum`` and ``sum of
squares`` (float64), the streams' added in order at the end, so
``std_error = sqrt(var / n)`` needs no Python per-sample work. A path:

1. Camera ray through the pixel centre (``volgi.camera`` convention), clipped
   to the box.
2. Free flight by delta tracking against a per-block majorant grid
   (:mod:`gpu_warp.majorant`; ``majorant="global"``: one block)
   ``sigma_bar = sigma_max(block) * extinction_c``: tentative collisions at
   exponential distances, real with probability ``sigma_t(x) / sigma_bar``.
3. At a real collision: emission (source ``sigma_t * emission``, so the
   collision estimator adds ``w * emission``); the throughput takes the
   albedo (``w *= albedo``, the collision estimator of ``sigma_s / sigma_t``);
   next-event estimation towards the directional light:
   ``w * p(dot(w_l, -d)) * E * T_light`` with ``T_light`` by ratio tracking
   (Russian roulette on small T); the new direction is sampled from the phase
   function about the current one (mixtures by lobe selection).
4. An escaping ray sees the background if it never scattered, else the
   constant ambient radiance (the sun is a delta and is reached only by
   next-event estimation). Russian roulette after ``rr_depth`` scatterings.

``max_depth`` counts scattering events: depth 1 is single scattering (the
sun through one scattering, plus, when present, ambient and emission seen
through one scattering) and matches ``raymarch_single`` without ambient and
emission. Chromatic extinction without bias: each path tracks one channel
chosen uniformly (weight 3 in that channel, 0 in the others).

Kernels are specialised per feature set at build time (``wp.static``).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from volgi.errors import MethodError
from volgi.features import Features
from volgi.medium import GridMedium
from volgi.results import RenderResult
from volgi.scene import Scene

from .device import init_warp
from .majorant import DEFAULT_BLOCK, REGULAR_DEPTH, block_side, needs_regular
from .frame_image import DeviceImage
from .resident import resident_for
from .pathtrace_kernel import make_pathtrace_kernel
from .phase import phase_params
from .rays import camera_params
from .raymarch import _device, ground_truth_flags

wp = init_warp()

#: CUDA threads a block and registers a thread (0: the compiler's choice) of
#: the path-tracing kernel
BLOCK_DIM = 64
MAX_REGISTERS = 128
#: a CUDA launch of fewer pixels than this traces each pixel in up to this many
#: over pixels *sample streams* (rows of their own in the sums, added in order at
#: the end), so that a small image still fills the device: a 32x32 pilot truth ran
#: 1,024 threads on an H100's 132 SMs (2026-12-25)
STREAM_THREADS = 1 << 16
#: the scene's flags (:func:`gpu_warp.raymarch.ground_truth_flags`) the kernel is built on, in order
KERNEL_FLAGS = ("sun", "ambient", "anisotropic", "albedo_grid", "emission", "chromatic")


def _batch_seed(seed: int, batch: int) -> int:
    """Decorrelated 31-bit seed per (seed, batch) (splitmix-style integer hash)."""
    z = (int(seed) * 0x9E3779B97F4A7C15 + int(batch) * 0xBF58476D1CE4E5B9 + 1) & (2 ** 64 - 1)
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & (2 ** 64 - 1)
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & (2 ** 64 - 1)
    return int((z ^ (z >> 31)) & 0x7FFFFFFF)


def relative_error(image: np.ndarray, std_error: np.ndarray) -> float:
    """Image-level relative error ``rms(std_error) / mean(image)`` (inf for a black image)."""
    mean = float(np.mean(np.abs(image)))
    rms = float(np.sqrt(np.mean(std_error.astype(np.float64) ** 2)))
    return rms / mean if mean > 0 else (0.0 if rms == 0 else math.inf)


@dataclass
class PathBuffers:
    """The per-pixel sums a batch adds to, on the device (``(S H, W)`` each for
    ``S`` sample streams: stream ``k``'s row ``i`` is row ``k H + i``)."""

    radiance_sum: object       # vec3d, float64 RGB
    radiance_sq_sum: object    # vec3d
    lookups: object            # int64 (or a (1, 1) dummy)
    truncated: object          # int32: paths cut at max_depth
    aov_albedo: object         # vec3d (or a (1, 1) dummy)
    aov_normal: object

    @classmethod
    def zeros(cls, shape, dev, count_lookups: bool, aov: bool) -> "PathBuffers":
        one = (1, 1)
        return cls(wp.zeros(shape, dtype=wp.vec3d, device=dev),
                   wp.zeros(shape, dtype=wp.vec3d, device=dev),
                   wp.zeros(shape if count_lookups else one, dtype=wp.int64, device=dev),
                   wp.zeros(shape, dtype=wp.int32, device=dev),
                   wp.zeros(shape if aov else one, dtype=wp.vec3d, device=dev),
                   wp.zeros(shape if aov else one, dtype=wp.vec3d, device=dev))

    def outputs(self) -> list:
        return [self.radiance_sum, self.radiance_sq_sum, self.lookups, self.truncated,
                self.aov_albedo, self.aov_normal]


@wp.kernel(enable_backward=False)
def finalize_kernel(s: wp.array2d(dtype=wp.vec3d), s2: wp.array2d(dtype=wp.vec3d), n: int,
                    truncated: wp.array2d(dtype=wp.int32), image: wp.array2d(dtype=wp.vec3),
                    std_error: wp.array2d(dtype=wp.vec3), sums: wp.array(dtype=wp.float64)):
    """Per pixel the mean and its standard error, in float64, NaN and inf made
    0 (the host's ``np.nan_to_num``); into ``sums`` the sum of ``|mean|``,
    of ``std_error^2`` and of the truncated paths, for :func:`relative_error`.
    The sample streams' sums are added in stream order (the same bits every run)."""
    i, j = wp.tid()
    height = image.shape[0]
    t1 = wp.vec3d(0.0, 0.0, 0.0)
    t2 = wp.vec3d(0.0, 0.0, 0.0)
    cut = int(0)
    for k in range(s.shape[0] // height):
        t1 = t1 + s[k * height + i, j]
        t2 = t2 + s2[k * height + i, j]
        cut += truncated[k * height + i, j]
    nf = wp.float64(n)
    m = wp.vec3()
    e = wp.vec3()
    for c in range(3):
        mean = t1[c] / nf
        var = wp.float64(0.0)
        if n > 1:
            var = wp.max(t2[c] - nf * mean * mean, wp.float64(0.0)) / (nf - wp.float64(1.0))
        se = wp.sqrt(var / nf)
        mc = float(mean)
        ec = float(se)
        if wp.isfinite(mc):
            m[c] = mc
        if wp.isfinite(ec):
            e[c] = ec
    image[i, j] = m
    std_error[i, j] = e
    wp.atomic_add(sums, 0, wp.float64(wp.abs(m[0]) + wp.abs(m[1]) + wp.abs(m[2])))
    wp.atomic_add(sums, 1, wp.float64(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]))
    wp.atomic_add(sums, 2, wp.float64(cut))


@dataclass
class Estimate:
    """The image and its standard error on the device after ``n`` samples,
    with the image-level figures read back (three numbers)."""

    image: object           # (H, W) vec3
    std_error: object       # (H, W) vec3, or None for one sample
    rel_error: float
    truncated: float        # paths cut at max_depth, summed


def estimate(buf: PathBuffers, n: int, shape, dev: str) -> Estimate:
    img = wp.empty(shape, dtype=wp.vec3, device=dev)
    se = wp.empty(shape, dtype=wp.vec3, device=dev)
    sums = wp.zeros(3, dtype=wp.float64, device=dev)
    wp.launch(finalize_kernel, dim=shape, device=dev,
              inputs=[buf.radiance_sum, buf.radiance_sq_sum, int(n), buf.truncated, img, se, sums])
    a, e2, trunc = (float(v) for v in sums.numpy())
    k = 3.0 * shape[0] * shape[1]
    mean, rms = a / k, math.sqrt(e2 / k)
    rel = rms / mean if mean > 0 else (0.0 if rms == 0 else math.inf)
    if n < 2:       # one sample has no spread to measure: no standard error
        se, rel = None, math.inf
    return Estimate(img, se, rel, trunc)


def sample_streams(dev: str, shape, spp: int, batch_spp: int) -> int:
    """Sample streams a pixel is traced in (:data:`STREAM_THREADS`): one on a
    CPU device (its launch runs on one thread), else enough to reach that many
    threads, at most one a sample. A launch then traces up to ``batch_spp``
    samples a stream: the planner's 16x16, 32-spp statistics pilot is one
    launch of one sample a thread, where it was two of 16 samples."""
    if not str(dev).startswith("cuda"):
        return 1
    pixels = shape[0] * shape[1]
    return int(max(1, min(-(-STREAM_THREADS // pixels), spp)))


def _run_batches(kernel, inputs, buf: PathBuffers, shape, dev: str, spp: int, batch_spp: int,
                 seed: int, target_rel_error, progress: bool, streams: int = 1):
    """Launch batches of ``batch_spp`` samples a stream until ``spp`` or the
    target relative error; returns ``(n, batches, estimate)``, the estimate on
    the device."""
    n, batch, est = 0, 0, None
    while n < spp:
        k = min(batch_spp * streams, spp - n)
        wp.launch(kernel, dim=(shape[0] * streams, shape[1]),
                  inputs=inputs + [k, _batch_seed(seed, batch)]
                  + buf.outputs(), device=dev, block_dim=BLOCK_DIM)
        n += k
        batch += 1
        if target_rel_error is not None or progress or n >= spp:
            est = estimate(buf, n, shape, dev)
            if progress:
                print(f"pathtrace: {n} spp, noise {est.rel_error:.3g} (rms std error / mean)")
            if target_rel_error is not None and n >= 2 * batch_spp * streams \
                    and est.rel_error < target_rel_error:
                break
    return n, batch, est


def _counted(buf: PathBuffers, n: int, count_lookups: bool, aov: bool, shape) -> dict:
    """The lookups and the denoiser's guides, read back where asked for (the
    streams' rows added)."""
    out = {}
    if count_lookups:
        out["volume_lookups"] = int(buf.lookups.numpy().sum())
    for name in ("aov_albedo", "aov_normal") if aov else ():
        a = getattr(buf, name).numpy().reshape(-1, *shape, 3).sum(axis=0)
        out[name] = (a / n).astype(np.float32)
    return out


def _host(a, hw):
    """A fetch of a device ``(H, W)`` vec3 array as ``(H, W, 3)`` float32."""
    return lambda: a.numpy().reshape(*hw, 3).astype(np.float32)


def _kernel_inputs(scene: Scene, state, block: int, max_depth: int, rr_depth: int,
                   regular_depth: float = REGULAR_DEPTH):
    """The kernel's leading arguments (the resident medium and majorants,
    camera, light, limits)."""
    light = scene.light
    w_l = np.asarray(light.direction, dtype=np.float64)
    w_l = w_l / np.linalg.norm(w_l)
    return [state.grid(), state.majorant(block, regular_depth),
            camera_params(scene.camera), phase_params(scene.medium.phase),
            wp.vec3(*w_l.tolist()), wp.vec3(*light.irradiance), wp.vec3(*light.ambient),
            wp.vec3(*scene.render.background), max_depth, int(rr_depth)]


def render_pathtrace(scene: Scene, medium: GridMedium, device: str, features: Features,
                     spp: int | None = None, max_depth: int | None = None,
                     seed: int | None = None, target_rel_error: float | None = None,
                     progress: bool = False, *, batch_spp: int | None = None,
                     rr_depth: int = 3, trace=None, count_lookups: bool = False,
                     majorant: str = "grid", aov: bool = False, method: str = "pathtrace",
                     state=None, streams: int | None = None, **options) -> RenderResult:
    """Monte Carlo path tracing of the full RTE, progressive, with std errors.

    Parameters
    ----------
    device, features : str, Features
        Warp device (``"cpu"``, ``"cuda:0"``) or backend name; stages to force on
        (the kernel also turns on what the scene needs).
    spp : int, optional
        Samples per pixel (default ``scene.render.spp``); an upper bound when
        ``target_rel_error`` is given.
    max_depth : int, optional
        Most scattering events per path (default ``scene.render.max_depth``).
    seed : int, optional
        Default ``scene.render.seed``; the image is deterministic for a seed,
        device, ``batch_spp`` and ``streams``.
    target_rel_error : float, optional
        Stop after the batch where :func:`relative_error` falls below it.
    batch_spp, streams : int, optional
        Samples a pixel's stream traces per launch (default ``min(spp, 16)``) and
        sample streams a pixel (:func:`sample_streams`: 1 on a CPU device).
    rr_depth : int
        Russian roulette from this many scatterings on.
    count_lookups : bool
        Count the volume lookups into ``info["volume_lookups"]`` (a kernel of its own).
    majorant : {"grid", "global", "delta", "regular"}
        :data:`MAJORANT_MODES`: delta tracking on blocks (``global``: one),
        regular tracking in blocks over ``REGULAR_DEPTH`` per voxel (``delta``:
        none, ``regular``: all); one expectation at different costs.
    aov : bool
        Also return the first collision's mean albedo and normal per pixel in
        ``info["aov_albedo"]``, ``info["aov_normal"]`` (the denoiser's guides).
    state : WarpResident, optional
        The resident medium (:mod:`gpu_warp.resident`; built now if not given).

    Returns
    -------
    RenderResult
        ``image`` (H, W, 3) float32 mean radiance, ``std_error`` (H, W, 3)
        float32, ``info`` with ``spp``, ``batches``, ``rel_error``, ``time_s``,
        ``truncated_fraction`` (paths cut at ``max_depth``: a bias the
        standard error does not show).
    """
    dev = _device(device)
    t_start = time.perf_counter()
    spp = int(scene.render.spp if spp is None else spp)
    max_depth = int(scene.render.max_depth if max_depth is None else max_depth)
    seed = int(scene.render.seed if seed is None else seed)
    batch_spp = int(batch_spp or min(spp, 16))
    if spp < 1 or majorant not in MAJORANT_MODES:
        raise MethodError(f"pathtrace: expected spp >= 1 and majorant one of "
                          f"{', '.join(MAJORANT_MODES)}, got spp={spp}, majorant={majorant!r}")
    block, regular_depth = MAJORANT_MODES[majorant]
    check_majorant_depth(scene, medium, block, regular_depth)
    flags = ground_truth_flags(scene, medium, features)
    kernel = make_pathtrace_kernel(*(flags[k] for k in KERNEL_FLAGS[:6]), bool(count_lookups),
                                   flags["scatter"], bool(aov),
                                   needs_regular(medium, regular_depth), MAX_REGISTERS)
    inputs = _kernel_inputs(scene, resident_for(medium, dev, state), block, max_depth,
                            rr_depth, regular_depth)
    shape = (scene.camera.height, scene.camera.width)
    streams = int(streams or sample_streams(dev, shape, spp, batch_spp))
    buf = PathBuffers.zeros((shape[0] * streams, shape[1]), dev, count_lookups, aov)
    n, batch, est = _run_batches(kernel, inputs, buf, shape, dev, spp, batch_spp, seed,
                                 target_rel_error, progress, streams)
    info = dict(backend="warp", device=dev, method="pathtrace", spp=n, batches=batch,
                batch_spp=batch_spp, streams=streams, max_depth=max_depth, rr_depth=rr_depth,
                rel_error=est.rel_error, target_rel_error=target_rel_error, flags=flags,
                seed=seed, majorant=majorant, time_s=time.perf_counter() - t_start,
                truncated_fraction=est.truncated / float(n * shape[0] * shape[1]),
                **_counted(buf, n, count_lookups, aov, shape))
    se = None if est.std_error is None else _host(est.std_error, shape)
    return RenderResult(None, features, info=info, fetch=_host(est.image, shape),
                        device_image=DeviceImage(est.image, shape), fetch_std_error=se)


#: ``majorant=`` -> (voxels per block side, ``regular_depth``); ``block`` 0 is
#: one block; ``regular_depth`` 0 tracks every non-empty block regularly, inf none.
MAJORANT_MODES = {"grid": (DEFAULT_BLOCK, REGULAR_DEPTH), "global": (0, REGULAR_DEPTH),
                  "delta": (DEFAULT_BLOCK, math.inf), "regular": (DEFAULT_BLOCK, 0.0)}

#: Most optical depth of one delta-tracked majorant block across its diagonal
#: the path tracer takes on: delta tracking makes about that many lookups to
#: cross the block, whatever the medium's real density where the path goes.
#: 17,000 times the densest built-in scene's global figure (frog, 57); a million
#: lookups a block is minutes a frame on a CPU at any image size. Blocks denser
#: than ``regular_depth`` per voxel are tracked regularly (one lookup a cell)
#: and cost nothing here.
MAX_MAJORANT_DEPTH = 1.0e6
#: Most optical depth per voxel regular tracking takes on: the cubic's
#: coefficients and the depth of a crossing stay inside float32's range.
MAX_VOXEL_DEPTH = 1.0e30


def check_majorant_depth(scene: Scene, medium: GridMedium, block: int = DEFAULT_BLOCK,
                         regular_depth: float = REGULAR_DEPTH) -> None:
    """Refuse a medium whose majorant makes crossing one delta-tracked block
    cost more than :data:`MAX_MAJORANT_DEPTH` lookups, or one voxel deeper than
    :data:`MAX_VOXEL_DEPTH`, naming the key that sets it."""
    block = block_side(medium.sigma_t.shape, block)
    vox = np.asarray(medium.voxel_size, np.float64)
    cell = vox * block
    box = np.subtract(medium.box_max, medium.box_min)
    diag = float(np.linalg.norm(np.minimum(cell, box)))
    sigma = float(medium.sigma_t_max) * max(medium.extinction)
    depth = sigma * diag
    if sigma * float(vox.min()) > regular_depth:    # tracked regularly: one lookup a cell
        depth = sigma * float(np.linalg.norm(vox)) * (MAX_MAJORANT_DEPTH / MAX_VOXEL_DEPTH)
    if depth > MAX_MAJORANT_DEPTH:
        where = f"{scene.path}: " if scene.path else ""
        raise MethodError(
            f"{where}medium.density_scale: pathtrace: the densest block's optical depth is "
            f"{depth:.3g}, so delta tracking would take about that many steps to cross it; "
            f"the limit is {MAX_MAJORANT_DEPTH:.0e} (lower density_scale, or render this "
            f"medium with raymarch_single or a slicer)")
