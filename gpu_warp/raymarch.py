"""Ground truth ``raymarch_single``: exact single scattering with attenuation.

For every pixel the eye ray is clipped to the box and marched with ``n``
equal strata of length ``ds <= step``. Inside each stratum the medium is
taken constant at its sample (so a homogeneous medium is
integrated exactly, and huge extinction saturates to opacity 1 instead of
overflowing); the step contributes

``T_eye * (1 - exp(-sigma_t,c ds)) * [albedo_c * p(mu) * E_c * T_light,c + emission_c]``

which is ``int T_eye sigma_s p E T_light ds`` (plus emission, a source
``sigma_t * emission``) for that step, written without dividing by sigma_t.
``T_light`` is a shadow march of the same step length from the sample to
where the light enters the box (``-w_l``); ``mu = dot(w_l, -d_v)``. After the
march the background is composited with the ray's transmittance. Constant
ambient light is scattered once and unshadowed, ``albedo * ambient`` per unit
opacity, exactly the slicers' model of it, so scenes with ambient light
converge to this reference too (the path tracer handles ambient exactly).

Sample positions: by default (``jitter=False``) sigma_t is read at the
stratum midpoint and the light at the centroid of the stratum's weight
``exp(-sigma_t s)``; this removes the leading error term, so the image
converges as O(step^2) (measured on the slab: error ratio ~4 per halving)
and the relative-change stop is meaningful. ``jitter=True`` draws one
uniform position per stratum (and per shadow march) instead: structured
banding turns into per-pixel noise, unbiased per stratum but converging
more slowly and less regularly.

The image is converged by halving the step until the relative change of the
image, ``||I_L - I_(L-1)|| / ||I_L||`` (2-norms over all pixels and channels),
falls below ``tol`` (default 1e-3) or ``max_level`` is reached; ``info``
reports the step, the level and the change reached.

Kernels are specialised per feature set at build time (``wp.static``): an
isotropic medium uses ``1 / (4 pi)``, no albedo grid is read for a constant
albedo, emission is compiled in only when present, achromatic extinction
carries a scalar transmittance.
"""
from __future__ import annotations

import functools
import math
import time

import numpy as np

from volgi.features import Features
from volgi.medium import GridMedium
from volgi.results import RenderResult
from volgi.scene import Scene

from .device import init_warp, warp_device
from .medium_grid import MediumGrid, sample_rgb, sample_sigma_t
from .resident import resident_for
from .phase import INV_4PI, PhaseParams, phase_eval_directions, phase_params
from .rays import CameraParams, camera_params, camera_ray, march_steps, ray_box

wp = init_warp()


@wp.func
def one_minus_exp(tau: float):
    """``1 - exp(-tau)`` without cancellation for small tau (``-expm1(-tau)``)."""
    if tau < 1.0e-3:
        return tau * (1.0 - tau * (0.5 - tau / 6.0))
    return 1.0 - wp.exp(-tau)


@wp.func
def one_minus_exp3(tau: wp.vec3):
    return wp.vec3(one_minus_exp(tau[0]), one_minus_exp(tau[1]), one_minus_exp(tau[2]))


@wp.func
def exp3(x: wp.vec3):
    return wp.vec3(wp.exp(x[0]), wp.exp(x[1]), wp.exp(x[2]))


@wp.func
def shadow_optical_depth(m: MediumGrid, x: wp.vec3, to_light: wp.vec3, step: float,
                         offset: float):
    """Achromatic optical depth from ``x`` to the box along ``to_light`` by a
    midpoint march with ``n = march_steps(length, step)`` steps shifted by ``offset``."""
    t0, t1 = ray_box(x, to_light, m.box_min, m.box_max)
    tau = float(0.0)
    if t1 > t0:
        n = march_steps(t1 - t0, step)
        ds = (t1 - t0) / float(n)
        for i in range(n):
            tau += sample_sigma_t(m, x + (t0 + (float(i) + offset) * ds) * to_light)
        tau *= ds
    return tau


@wp.func
def centroid_fraction(tau: float):
    """Where in a step of optical depth ``tau`` the weight ``exp(-sigma_t s)``
    has its centroid, as a fraction of the step: ``1/tau - e^-tau/(1 - e^-tau)``
    (``1/2 - tau/12`` for small tau, ``1/tau`` for large)."""
    if tau < 1.0e-2:
        return 0.5 - tau / 12.0
    return 1.0 / tau - wp.exp(-tau) / one_minus_exp(tau)


@functools.lru_cache(maxsize=None)
def make_raymarch_kernel(scatter: bool, anisotropic: bool, albedo_grid: bool,
                         emission: bool, chromatic: bool, jitter: bool, ambient: bool = False):
    """Build the single-scattering kernel for one feature set (cached).
    ``scatter``: the sun's single scattering; ``ambient``: the slicers' model
    of ambient light, unshadowed ``albedo * ambient`` (a uniform radiance
    scattered once by a normalised phase function)."""

    @wp.kernel(enable_backward=False, module="unique")
    def raymarch_single_kernel(m: MediumGrid, cam: CameraParams, phase: PhaseParams,
                               w_l: wp.vec3, irradiance: wp.vec3, ambient_radiance: wp.vec3,
                               background: wp.vec3, step: float, seed: int,
                               image: wp.array2d(dtype=wp.vec3)):
        row, col = wp.tid()
        o, d = camera_ray(cam, row, col)
        t0, t1 = ray_box(o, d, m.box_min, m.box_max)
        radiance = wp.vec3(0.0, 0.0, 0.0)
        T = wp.vec3(1.0, 1.0, 1.0)   # eye transmittance per channel
        if t1 > t0:
            state = wp.rand_init(seed, row * cam.width + col)
            n = march_steps(t1 - t0, step)
            ds = (t1 - t0) / float(n)
            p = INV_4PI
            if wp.static(anisotropic):
                p = phase_eval_directions(phase, w_l, d)
            for i in range(n):
                offset = 0.5
                if wp.static(jitter):
                    offset = wp.randf(state)
                x = o + (t0 + (float(i) + offset) * ds) * d
                sigma_t = sample_sigma_t(m, x)
                if sigma_t > 0.0:
                    tau = sigma_t * ds * m.extinction
                    alpha = one_minus_exp3(tau)
                    source = wp.vec3(0.0, 0.0, 0.0)
                    albedo = m.albedo_const
                    if wp.static(albedo_grid and (scatter or ambient)):
                        albedo = sample_rgb(m, m.albedo, x)
                    if wp.static(ambient):
                        source = wp.cw_mul(albedo, ambient_radiance)
                    if wp.static(scatter):
                        shadow_offset = 0.5
                        x_l = x
                        if wp.static(jitter):
                            shadow_offset = wp.randf(state)
                        else:
                            # light sampled where T_eye * sigma_t weights the step
                            # on average: removes the leading error of the midpoint
                            tau_mean = sigma_t * ds * wp.max(wp.max(m.extinction[0], m.extinction[1]), m.extinction[2])
                            x_l = o + (t0 + (float(i) + centroid_fraction(tau_mean)) * ds) * d
                        tau_l = shadow_optical_depth(m, x_l, -w_l, step, shadow_offset)
                        T_l = wp.vec3(1.0, 1.0, 1.0)
                        if wp.static(chromatic):
                            T_l = exp3(-tau_l * m.extinction)
                        else:
                            T_l = wp.exp(-tau_l * m.extinction[0]) * T_l
                        source = source + p * wp.cw_mul(wp.cw_mul(albedo, irradiance), T_l)
                    if wp.static(emission):
                        source = source + sample_rgb(m, m.emission, x)
                    radiance = radiance + wp.cw_mul(T, wp.cw_mul(alpha, source))
                    T = wp.cw_mul(T, exp3(-tau))
        image[row, col] = radiance + wp.cw_mul(T, background)

    return raymarch_single_kernel


def _device(device: str) -> str:
    return warp_device(device) if device.startswith("warp") else device


def ground_truth_flags(scene: Scene, medium: GridMedium, features: Features) -> dict:
    """What the ground-truth kernels compile in: a stage is on when the scene
    needs it, or when ``features`` forces it (the bench's full pipeline)."""
    albedo_nonzero = medium.albedo is not None or any(a > 0 for a in medium.albedo_const)
    sun = any(e > 0 for e in scene.light.irradiance)
    emits = medium.emission is not None or features.emission
    return dict(
        sun=albedo_nonzero and sun,
        ambient=albedo_nonzero and scene.light.has_ambient,
        # light reaches a scattering medium from every source, emission included
        scatter=albedo_nonzero and (sun or scene.light.has_ambient or emits),
        anisotropic=(not scene.medium.phase.is_isotropic) or features.anisotropic,
        albedo_grid=medium.albedo is not None or features.heterogeneous_albedo,
        emission=medium.emission is not None or features.emission,
        chromatic=len(set(medium.extinction)) > 1 or features.chromatic,
    )


def default_step(scene: Scene, medium: GridMedium) -> float:
    """``scene.render.step`` if set, else the smallest voxel side."""
    return float(scene.render.step) if scene.render.step > 0 else float(min(medium.voxel_size))


def render_raymarch_single(scene: Scene, medium: GridMedium, device: str,
                           features: Features, trace=None, progress: bool = False,
                           *, step: float | None = None, tol: float = 1e-3,
                           max_level: int = 6, min_level: int = 1, jitter: bool = False,
                           seed: int | None = None, method: str = "raymarch_single",
                           state=None, **options) -> RenderResult:
    """Exact single scattering with attenuation, converged by step refinement.

    Parameters
    ----------
    scene : Scene
    medium : GridMedium
    device : str
        Warp device (``"cpu"``, ``"cuda:0"``) or backend name (``"warp-cpu"`` ...).
    features : Features
        Stages to force on (the kernel also turns on what the scene needs).
    step : float, optional
        Initial step in world units (default :func:`default_step`); level ``L``
        uses ``step / 2**L``.
    tol : float
        Stop when the relative change of the image between levels is below it.
    max_level, min_level : int
        Refinement levels to stop at / to reach at least.
    jitter : bool
        Stratified jittered sample positions (False: step midpoints).
    seed : int, optional
        Jitter seed (default ``scene.render.seed``).
    state : WarpResident, optional
        The medium resident on the device (built now when not given).

    Returns
    -------
    RenderResult
        ``image`` (H, W, 3) float32 linear radiance; ``info`` has ``step``,
        ``level``, ``rel_change``, ``converged``, ``levels`` [(step, change)].
    """
    dev = _device(device)
    t_start = time.perf_counter()
    flags = ground_truth_flags(scene, medium, features)
    kernel = make_raymarch_kernel(flags["sun"], flags["anisotropic"], flags["albedo_grid"],
                                  flags["emission"], flags["chromatic"], bool(jitter),
                                  flags["ambient"])
    m = resident_for(medium, dev, state).grid()
    cam = camera_params(scene.camera)
    light = scene.light
    w_l = np.asarray(light.direction, dtype=np.float64)
    w_l = w_l / np.linalg.norm(w_l)
    seed = scene.render.seed if seed is None else int(seed)
    h0 = default_step(scene, medium) if step is None else float(step)
    img = wp.empty((cam.height, cam.width), dtype=wp.vec3, device=dev)   # (H, W) of RGB
    prev, levels, change = None, [], math.inf
    level = 0
    for level in range(max_level + 1):
        h = h0 / 2 ** level
        wp.launch(kernel, dim=(cam.height, cam.width),
                  inputs=[m, cam, phase_params(scene.medium.phase), wp.vec3(*w_l.tolist()),
                          wp.vec3(*light.irradiance), wp.vec3(*light.ambient),
                          wp.vec3(*scene.render.background), float(h), int(seed) + level, img],
                  device=dev)
        cur = img.numpy().astype(np.float64)             # (H, W, 3) linear radiance
        if prev is not None:
            norm = np.linalg.norm(cur)
            change = float(np.linalg.norm(cur - prev) / norm) if norm > 0 else 0.0
        levels.append((h, change))
        if progress:
            print(f"raymarch_single: level {level} step {h:.4g} change {change:.3g}")
        prev = cur
        if level >= min_level and change < tol:
            break
    image = np.nan_to_num(prev.astype(np.float32), nan=0.0, posinf=0.0, neginf=0.0)
    info = dict(backend="warp", device=dev, method="raymarch_single", step=levels[-1][0],
                level=level, rel_change=change, converged=bool(change < tol), tol=tol,
                levels=levels, jitter=bool(jitter), flags=flags,
                ambient="unshadowed single scattering" if flags["ambient"] else "none",
                time_s=time.perf_counter() - t_start)
    return RenderResult(image=image, features=features, info=info)
