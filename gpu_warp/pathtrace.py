"""Ground truth ``pathtrace``: unbiased Monte Carlo of the full volume RTE.

One thread per pixel per batch; the samples of a batch loop inside the kernel
and each thread adds its own pixel's ``sum`` and ``sum of squares`` (float64),
so ``std_error = sqrt(var / n)`` needs no Python per-sample work. A path:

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

import functools
import math
import time

import numpy as np

from volgi.errors import MethodError
from volgi.features import Features
from volgi.medium import GridMedium
from volgi.results import RenderResult
from volgi.scene import Scene

from .device import init_warp
from .majorant import DEFAULT_BLOCK, MajorantGrid, track, upload_majorant
from .medium_grid import MediumGrid, sample_rgb, upload_medium
from .phase import INV_4PI, PhaseParams, direction_about, phase_eval_directions, \
    phase_params, phase_sample_direction
from .rays import CameraParams, camera_params, camera_ray, ray_box
from .raymarch import _device, ground_truth_flags

wp = init_warp()



@wp.func
def uniform_sphere(state: wp.uint32):
    mu = 1.0 - 2.0 * wp.randf(state)
    phi = 2.0 * wp.pi * wp.randf(state)
    return direction_about(wp.vec3(0.0, 0.0, 1.0), mu, phi), state


@functools.lru_cache(maxsize=None)
def make_pathtrace_kernel(sun: bool, ambient: bool, anisotropic: bool, albedo_grid: bool,
                          emission: bool, chromatic: bool, count_lookups: bool = False,
                          scatter: bool = True):
    """Build the path-tracing kernel for one feature set (cached). With
    ``count_lookups`` it also writes the volume lookups of each pixel (the
    bench's lookups/s figure); otherwise the counter is compiled out.
    ``scatter``: paths continue after a collision (the medium scatters and some
    light source, the sun, ambient light or emission, can reach it that way)."""

    @wp.kernel(enable_backward=False, module="unique")
    def pathtrace_kernel(m: MediumGrid, mg: MajorantGrid, cam: CameraParams, phase: PhaseParams,
                         w_l: wp.vec3, irradiance: wp.vec3, ambient_radiance: wp.vec3,
                         background: wp.vec3, max_depth: int, rr_depth: int,
                         spp: int, seed: int,
                         radiance_sum: wp.array2d(dtype=wp.vec3d),
                         radiance_sq_sum: wp.array2d(dtype=wp.vec3d),
                         lookups: wp.array2d(dtype=wp.int64),
                         truncated: wp.array2d(dtype=wp.int32)):
        row, col = wp.tid()
        n_look = wp.int64(0)
        n_cut = int(0)
        state = wp.rand_init(seed, row * cam.width + col)
        o, d = camera_ray(cam, row, col)
        acc = wp.vec3d(0.0, 0.0, 0.0)
        acc_sq = wp.vec3d(0.0, 0.0, 0.0)
        for _s in range(spp):
            L = wp.vec3(0.0, 0.0, 0.0)
            w = wp.vec3(1.0, 1.0, 1.0)   # throughput per channel
            scale = m.extinction[0]
            if wp.static(chromatic):
                c = wp.min(int(wp.randf(state) * 3.0), 2)
                scale = m.extinction[c]
                w = wp.vec3(0.0, 0.0, 0.0)
                w[c] = 3.0
            pos = o
            dir = d
            n_scatter = int(0)
            while True:
                # --- free flight by delta tracking, block by block
                t0, t1 = ray_box(pos, dir, m.box_min, m.box_max)
                collided = int(0)
                x = pos
                if t1 > t0:
                    hit, t, _T, state, n_ff = track(m, mg, pos, dir, t0, t1, scale, state, 0)
                    if wp.static(count_lookups):
                        n_look += wp.int64(n_ff)
                    if hit == 1:
                        collided = 1
                        x = pos + t * dir
                if collided == 0:
                    if n_scatter == 0:
                        L = L + wp.cw_mul(w, background)
                    else:
                        if wp.static(ambient):
                            L = L + wp.cw_mul(w, ambient_radiance)
                    break
                # --- real collision at x
                if wp.static(emission):
                    L = L + wp.cw_mul(w, sample_rgb(m, m.emission, x))
                if wp.static(not scatter):
                    break
                if n_scatter >= max_depth:
                    n_cut += 1
                    break
                albedo = m.albedo_const
                if wp.static(albedo_grid):
                    albedo = sample_rgb(m, m.albedo, x)
                w = wp.cw_mul(w, albedo)
                n_scatter += 1
                if wp.static(sun):
                    p = INV_4PI
                    if wp.static(anisotropic):
                        p = phase_eval_directions(phase, w_l, dir)
                    s0, s1 = ray_box(x, -w_l, m.box_min, m.box_max)
                    _hit, _t, T_l, state, n_nee = track(m, mg, x, -w_l, s0, s1, scale, state, 1)
                    if wp.static(count_lookups):
                        n_look += wp.int64(n_nee)
                    L = L + (p * T_l) * wp.cw_mul(w, irradiance)
                if n_scatter >= max_depth:
                    if wp.static(not (ambient or emission)):
                        break
                if n_scatter >= rr_depth:
                    # survival in proportion to the throughput, never capped below 1:
                    # a cap kills conserving paths (albedo 1) at a fixed rate and
                    # hands the survivors weights that grow without bound
                    q = wp.min(wp.max(wp.max(w[0], w[1]), w[2]), 1.0)
                    if wp.randf(state) >= q:
                        break
                    w = w / q
                if wp.max(wp.max(w[0], w[1]), w[2]) <= 0.0:
                    break
                if wp.static(anisotropic):
                    dir, state = phase_sample_direction(phase, dir, state)
                else:
                    dir, state = uniform_sphere(state)
                pos = x
            Ld = wp.vec3d(wp.float64(L[0]), wp.float64(L[1]), wp.float64(L[2]))
            acc = acc + Ld
            acc_sq = acc_sq + wp.cw_mul(Ld, Ld)
        radiance_sum[row, col] = radiance_sum[row, col] + acc
        radiance_sq_sum[row, col] = radiance_sq_sum[row, col] + acc_sq
        if wp.static(count_lookups):
            lookups[row, col] = lookups[row, col] + n_look
        truncated[row, col] = truncated[row, col] + n_cut

    return pathtrace_kernel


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


def render_pathtrace(scene: Scene, medium: GridMedium, device: str, features: Features,
                     spp: int | None = None, max_depth: int | None = None,
                     seed: int | None = None, target_rel_error: float | None = None,
                     progress: bool = False, *, batch_spp: int | None = None,
                     rr_depth: int = 3, trace=None, count_lookups: bool = False,
                     majorant: str = "grid", method: str = "pathtrace",
                     **options) -> RenderResult:
    """Monte Carlo path tracing of the full RTE, progressive, with std errors.

    Parameters
    ----------
    scene : Scene
    medium : GridMedium
    device : str
        Warp device (``"cpu"``, ``"cuda:0"``) or backend name.
    features : Features
        Stages to force on (the kernel also turns on what the scene needs).
    spp : int, optional
        Samples per pixel (default ``scene.render.spp``); an upper bound when
        ``target_rel_error`` is given.
    max_depth : int, optional
        Most scattering events per path (default ``scene.render.max_depth``).
    seed : int, optional
        Default ``scene.render.seed``; the image is deterministic for a seed,
        device and ``batch_spp``.
    target_rel_error : float, optional
        Stop after the batch where :func:`relative_error` falls below it.
    batch_spp : int, optional
        Samples per pixel per launch (default ``min(spp, 16)``).
    rr_depth : int
        Russian roulette from this many scatterings on.
    count_lookups : bool
        Count volume lookups (free flight and next-event estimation) into
        ``info["volume_lookups"]`` (a separately compiled kernel).
    majorant : {"grid", "global"}
        Delta and ratio tracking against a per-block majorant grid
        (:mod:`gpu_warp.majorant`, blocks of ``DEFAULT_BLOCK`` voxels) or against
        the one global majorant; the same estimator, at different cost.

    Returns
    -------
    RenderResult
        ``image`` (H, W, 3) float32 mean radiance, ``std_error`` (H, W, 3)
        float32, ``info`` with ``spp``, ``batches``, ``rel_error``, ``time_s``.
    """
    dev = _device(device)
    t_start = time.perf_counter()
    spp = int(scene.render.spp if spp is None else spp)
    max_depth = int(scene.render.max_depth if max_depth is None else max_depth)
    seed = int(scene.render.seed if seed is None else seed)
    batch_spp = int(batch_spp or min(spp, 16))
    if spp < 2:
        raise ValueError("pathtrace: spp must be >= 2 for a standard error")
    flags = ground_truth_flags(scene, medium, features)
    if majorant not in ("grid", "global"):
        raise MethodError(f"majorant: expected grid or global, got {majorant!r}")
    block = DEFAULT_BLOCK if majorant == "grid" else 0
    check_majorant_depth(scene, medium, block)
    kernel = make_pathtrace_kernel(flags["sun"], flags["ambient"], flags["anisotropic"],
                                   flags["albedo_grid"], flags["emission"], flags["chromatic"],
                                   bool(count_lookups), flags["scatter"])
    m = upload_medium(medium, dev)
    mg = upload_majorant(medium, dev, block)
    cam = camera_params(scene.camera)
    light = scene.light
    w_l = np.asarray(light.direction, dtype=np.float64)
    w_l = w_l / np.linalg.norm(w_l)
    shape = (cam.height, cam.width)
    radiance_sum = wp.zeros(shape, dtype=wp.vec3d, device=dev)     # (H, W) of RGB, float64
    radiance_sq_sum = wp.zeros(shape, dtype=wp.vec3d, device=dev)
    lookups = wp.zeros(shape if count_lookups else (1, 1), dtype=wp.int64, device=dev)
    truncated = wp.zeros(shape, dtype=wp.int32, device=dev)      # paths cut at max_depth
    inputs = [m, mg, cam, phase_params(scene.medium.phase), wp.vec3(*w_l.tolist()),
              wp.vec3(*light.irradiance), wp.vec3(*light.ambient),
              wp.vec3(*scene.render.background), max_depth, int(rr_depth)]
    n, batch, rel = 0, 0, math.inf
    image = std_error = None
    while n < spp:
        k = min(batch_spp, spp - n)
        wp.launch(kernel, dim=shape, inputs=inputs + [k, _batch_seed(seed, batch),
                                                      radiance_sum, radiance_sq_sum, lookups,
                                                      truncated],
                  device=dev)
        n += k
        batch += 1
        if target_rel_error is not None or progress or n >= spp:
            image, std_error = _mean_and_std_error(radiance_sum, radiance_sq_sum, n)
            rel = relative_error(image, std_error)
            if progress:
                print(f"pathtrace: {n} spp, relative error {rel:.3g}")
            if target_rel_error is not None and n >= 2 * batch_spp and rel < target_rel_error:
                break
    info = dict(backend="warp", device=dev, method="pathtrace", spp=n, batches=batch,
                batch_spp=batch_spp, max_depth=max_depth, rr_depth=rr_depth, seed=seed,
                rel_error=rel, target_rel_error=target_rel_error, flags=flags,
                majorant=majorant, time_s=time.perf_counter() - t_start,
                truncated_fraction=float(truncated.numpy().sum()) / float(n * shape[0] * shape[1]))
    if count_lookups:
        info["volume_lookups"] = int(lookups.numpy().sum())
    return RenderResult(image=image, features=features, std_error=std_error, info=info)


#: Most optical depth of one majorant block across its diagonal the path tracer
#: takes on: delta tracking makes about that many lookups to cross the block,
#: whatever the medium's real density where the path goes. 17,000 times the
#: densest built-in scene's global figure (frog, 57); a million lookups a
#: block is minutes a frame on a CPU at any image size.
MAX_MAJORANT_DEPTH = 1.0e6


def check_majorant_depth(scene: Scene, medium: GridMedium, block: int = DEFAULT_BLOCK) -> None:
    """Refuse a medium whose majorant makes crossing one block cost more than
    :data:`MAX_MAJORANT_DEPTH` lookups, naming the key that sets it."""
    shape = medium.sigma_t.shape
    block = max(shape) if block <= 0 else min(block, max(shape))
    cell = np.asarray(medium.voxel_size, np.float64) * block
    box = np.subtract(medium.box_max, medium.box_min)
    diag = float(np.linalg.norm(np.minimum(cell, box)))
    depth = float(medium.sigma_t_max) * max(medium.extinction) * diag
    if depth > MAX_MAJORANT_DEPTH:
        where = f"{scene.path}: " if scene.path else ""
        raise MethodError(
            f"{where}medium.density_scale: pathtrace: the densest block's optical depth is "
            f"{depth:.3g}, so delta tracking would take about that many steps to cross it; "
            f"the limit is {MAX_MAJORANT_DEPTH:.0e} (lower density_scale, or render this "
            f"medium with raymarch_single or a slicer)")


def _mean_and_std_error(radiance_sum, radiance_sq_sum, n: int):
    s = radiance_sum.numpy().astype(np.float64)        # (H, W, 3)
    s2 = radiance_sq_sum.numpy().astype(np.float64)
    mean = s / n
    var = np.maximum(s2 - n * mean * mean, 0.0) / max(n - 1, 1)
    std_error = np.sqrt(var / n)
    clean = lambda a: np.nan_to_num(a, nan=0.0, posinf=0.0, neginf=0.0).astype(np.float32)  # noqa: E731
    return clean(mean), clean(std_error)
