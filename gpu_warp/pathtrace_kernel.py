"""The path-tracing kernel of :mod:`gpu_warp.pathtrace`, built per feature set.

One thread per pixel; the samples of a batch loop inside the kernel. Each
stage of a path is a Warp function here (:func:`next_event`,
:func:`roulette`, :func:`scatter_direction`, :func:`first_hit_aov`); the
kernel strings them together. Kernels are specialised at build time
(``wp.static``) on the scene's features, so a stage a scene does not need is
not compiled in.
"""
from __future__ import annotations

import functools

from .device import init_warp, register_cap
from .majorant import MajorantGrid, make_track
from .medium_grid import MediumGrid, sample_rgb, sample_sigma_t
from .phase import INV_4PI, PhaseParams, direction_about, phase_eval_directions, \
    phase_sample_direction
from .rays import CameraParams, camera_ray, ray_box

wp = init_warp()


@wp.func
def uniform_sphere(state: wp.uint32):
    mu = 1.0 - 2.0 * wp.randf(state)
    phi = 2.0 * wp.pi * wp.randf(state)
    return direction_about(wp.vec3(0.0, 0.0, 1.0), mu, phi), state


@wp.func
def scatter_direction(phase: PhaseParams, dir: wp.vec3, anisotropic: int, state: wp.uint32):
    """The new travel direction after a scattering event (``anisotropic``:
    from the phase function about ``dir``, else uniform)."""
    if anisotropic != 0:
        return phase_sample_direction(phase, dir, state)
    return uniform_sphere(state)


@functools.lru_cache(maxsize=None)
def make_next_event(regular: bool):
    """Build ``next_event`` on the tracker of :func:`gpu_warp.majorant.make_track`."""
    track = make_track(regular)

    @wp.func
    def next_event(m: MediumGrid, mg: MajorantGrid, phase: PhaseParams, x: wp.vec3,
                   dir: wp.vec3, w_l: wp.vec3, scale: float, anisotropic: int,
                   state: wp.uint32):
        """Next-event estimation towards the sun from ``x``: ``p(dot(w_l, -dir))``
        times the transmittance to the box by ratio tracking; returns
        ``(p T, state, lookups)``."""
        p = INV_4PI
        if anisotropic != 0:
            p = phase_eval_directions(phase, w_l, dir)
        s0, s1 = ray_box(x, -w_l, m.box_min, m.box_max)
        _hit, _t, T_l, state, n_look = track(m, mg, x, -w_l, s0, s1, scale, state, 1)
        return p * T_l, state, n_look

    return next_event


@wp.func
def roulette(w: wp.vec3, state: wp.uint32):
    """Russian roulette: survive with probability ``max(w)`` (never capped
    below 1: a cap kills conserving paths, albedo 1, at a fixed rate and hands
    the survivors weights that grow without bound). Returns ``(alive, w, state)``."""
    q = wp.min(wp.max(wp.max(w[0], w[1]), w[2]), 1.0)
    if wp.randf(state) >= q:
        return int(0), w, state
    return int(1), w / q, state


@wp.func
def first_hit_aov(m: MediumGrid, x: wp.vec3, albedo: wp.vec3):
    """The denoiser's auxiliary images at a path's first real collision:
    the albedo there and the outward normal of the density, ``-grad sigma_t``
    by central differences one voxel wide (zero where the density is flat)."""
    h = wp.cw_div(wp.vec3(1.0, 1.0, 1.0), m.inv_voxel)
    gx = sample_sigma_t(m, x + wp.vec3(h[0], 0.0, 0.0)) - sample_sigma_t(m, x - wp.vec3(h[0], 0.0, 0.0))
    gy = sample_sigma_t(m, x + wp.vec3(0.0, h[1], 0.0)) - sample_sigma_t(m, x - wp.vec3(0.0, h[1], 0.0))
    gz = sample_sigma_t(m, x + wp.vec3(0.0, 0.0, h[2])) - sample_sigma_t(m, x - wp.vec3(0.0, 0.0, h[2]))
    grad = wp.vec3(gx * m.inv_voxel[0], gy * m.inv_voxel[1], gz * m.inv_voxel[2])
    n = wp.length(grad)
    normal = wp.vec3(0.0, 0.0, 0.0)
    if n > 0.0:
        normal = -grad / n
    return albedo, normal


@wp.func
def to_vec3d(v: wp.vec3):
    return wp.vec3d(wp.float64(v[0]), wp.float64(v[1]), wp.float64(v[2]))


@functools.lru_cache(maxsize=None)
def make_pathtrace_kernel(sun: bool, ambient: bool, anisotropic: bool, albedo_grid: bool,
                          emission: bool, chromatic: bool, count_lookups: bool = False,
                          scatter: bool = True, aov: bool = False, regular: bool = True,
                          max_registers: int = 0):
    """Build the path-tracing kernel for one feature set (cached).

    ``count_lookups``: also write the volume lookups of each pixel (the bench's
    lookups/s figure). ``scatter``: paths continue after a collision (the
    medium scatters and some light source, the sun, ambient light or emission,
    can reach it that way). ``aov``: also sum the first collision's albedo and
    normal per pixel (:func:`first_hit_aov`, the denoiser's guides).
    ``regular``: the tracker holds the regular walk (False where no block of
    the medium is dense enough for it, :func:`gpu_warp.majorant.needs_regular`).
    ``max_registers``: CUDA's ``__maxnreg__`` for the kernel (0: the compiler's choice).
    """
    aniso = 1 if anisotropic else 0
    track = make_track(regular)
    next_event = make_next_event(regular)

    # one body: the path loop carries throughput, position, direction and RNG
    # state from stage to stage, which Warp functions can only hand back by value
    regs = register_cap(max_registers)

    @wp.kernel(enable_backward=False, module="unique", **regs)
    def pathtrace_kernel(m: MediumGrid, mg: MajorantGrid, cam: CameraParams, phase: PhaseParams,
                         w_l: wp.vec3, irradiance: wp.vec3, ambient_radiance: wp.vec3,
                         background: wp.vec3, max_depth: int, rr_depth: int,
                         spp: int, seed: int,
                         radiance_sum: wp.array2d(dtype=wp.vec3d),
                         radiance_sq_sum: wp.array2d(dtype=wp.vec3d),
                         lookups: wp.array2d(dtype=wp.int64),
                         truncated: wp.array2d(dtype=wp.int32),
                         aov_albedo: wp.array2d(dtype=wp.vec3d),
                         aov_normal: wp.array2d(dtype=wp.vec3d)):
        # row r of the sums is pixel row r % height of sample stream r // height:
        # stream k of a launch traces spp // streams samples, one more where k < spp % streams
        r, col = wp.tid()
        row = r % cam.height
        stream = r // cam.height
        n_streams = radiance_sum.shape[0] // cam.height
        n_look = wp.int64(0)
        n_cut = int(0)
        state = wp.rand_init(seed, r * cam.width + col)
        o, d = camera_ray(cam, row, col)
        acc = wp.vec3d(0.0, 0.0, 0.0)
        acc_sq = wp.vec3d(0.0, 0.0, 0.0)
        acc_albedo = wp.vec3d(0.0, 0.0, 0.0)
        acc_normal = wp.vec3d(0.0, 0.0, 0.0)
        own = spp // n_streams
        if stream < spp - own * n_streams:
            own += 1
        for _s in range(own):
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
                hit = int(0)
                t = t1
                if t1 > t0:
                    hit, t, _T, state, n_ff = track(m, mg, pos, dir, t0, t1, scale, state, 0)
                    if wp.static(count_lookups):
                        n_look += wp.int64(n_ff)
                if hit == 0:
                    if n_scatter == 0:
                        L = L + wp.cw_mul(w, background)
                    elif wp.static(ambient):
                        L = L + wp.cw_mul(w, ambient_radiance)
                    break
                # --- real collision at x
                x = pos + t * dir
                if wp.static(emission):
                    L = L + wp.cw_mul(w, sample_rgb(m, m.emission, x))
                albedo = m.albedo_const
                if wp.static(albedo_grid):
                    albedo = sample_rgb(m, m.albedo, x)
                if wp.static(aov):
                    if n_scatter == 0:
                        a_hit, n_hit = first_hit_aov(m, x, albedo)
                        acc_albedo = acc_albedo + to_vec3d(a_hit)
                        acc_normal = acc_normal + to_vec3d(n_hit)
                if wp.static(not scatter):
                    break
                if n_scatter >= max_depth:
                    n_cut += 1
                    break
                w = wp.cw_mul(w, albedo)
                n_scatter += 1
                if wp.static(sun):
                    pT, state, n_nee = next_event(m, mg, phase, x, dir, w_l, scale, aniso, state)
                    if wp.static(count_lookups):
                        n_look += wp.int64(n_nee)
                    L = L + pT * wp.cw_mul(w, irradiance)
                if n_scatter >= max_depth:
                    if wp.static(not (ambient or emission)):
                        break
                if n_scatter >= rr_depth:
                    alive, w, state = roulette(w, state)
                    if alive == 0:
                        break
                if wp.max(wp.max(w[0], w[1]), w[2]) <= 0.0:
                    break
                dir, state = scatter_direction(phase, dir, aniso, state)
                pos = x
            Ld = to_vec3d(L)
            acc = acc + Ld
            acc_sq = acc_sq + wp.cw_mul(Ld, Ld)
        radiance_sum[r, col] = radiance_sum[r, col] + acc
        radiance_sq_sum[r, col] = radiance_sq_sum[r, col] + acc_sq
        if wp.static(count_lookups):
            lookups[r, col] = lookups[r, col] + n_look
        truncated[r, col] = truncated[r, col] + n_cut
        if wp.static(aov):
            aov_albedo[r, col] = aov_albedo[r, col] + acc_albedo
            aov_normal[r, col] = aov_normal[r, col] + acc_normal

    return pathtrace_kernel
