"""``diffusion`` in Warp (mirrors :mod:`cpu_reference.diffusion` stage for stage;
``docs/ALGORITHM.md`` section 4b).

Stages, each the twin of the CPU function of the same name:

1. ``coarse_medium`` (``coarse_medium_kernel``, one thread per cell);
2. ``sun_source`` (``sun_source_kernel``: the ray march's
   ``shadow_optical_depth`` from every sub-point towards the light);
3. ``solve_diffusion``: per outer step ``diffusion_coefficient_kernel`` (the
   flux limiter of the last fluence) and ``diffusion_operator_kernel`` (the
   diagonal, face conductances and right-hand side per cell), solved by the
   matrix-free Jacobi-preconditioned CG of :mod:`gpu_warp.diffusion_cg` in
   float64, the CPU reference's algorithm; ``flux_kernel`` at the end;
4. ``eye_march`` (``eye_march_kernel``, one thread per pixel).

The solve depends on the light and the medium only, so it is cached
(:func:`cached_solve`): a camera that moves under a still light reuses it.
"""
from __future__ import annotations

import functools
import math
import time

import numpy as np

from volgi.diffusion_grid import FLUX_LIMITERS, DiffusionGrid, chord_along, medium_grid, sub_samples
from volgi.features import Features
from volgi.medium import GridMedium
from volgi.results import RenderResult
from volgi.scene import Scene

from .device import init_warp
from .diffusion_cg import PCG, diffusion_operator_kernel
from .light_models import mean_cosine
from .medium_grid import MediumGrid, sample_rgb, sample_sigma_t
from .frame_image import DeviceImage
from .resident import resident_for
from .raymarch import exp3, one_minus_exp3, shadow_optical_depth
from .rays import CameraParams, camera_params, camera_ray, march_steps, ray_box
from .sampling import trilinear
from .slicer import render_half_angle, render_half_angle_part

wp = init_warp()

#: the CPU reference's constants (:mod:`cpu_reference.diffusion`)
COEFF_SUB, SOURCE_SUB = 4, 1
CG_RTOL, OUTER_TOL, MAX_OUTER = 1e-6, 1e-3, 40
INV_4PI = 1.0 / (4.0 * math.pi)
EYE_CODES = {"isotropic": 0, "p1": 1}


@wp.func
def flux_limiter(kind: int, R: float):
    """``lambda(R)``: 0 Levermore-Pomraning, 1 Wilson, 2 none
    (:func:`volgi.diffusion_grid.limiter`)."""
    if kind == 2:
        return 1.0 / 3.0
    if kind == 1:
        return 1.0 / (3.0 + R)
    if R < 0.5:
        r2 = R * R
        return 1.0 / 3.0 - r2 / 45.0 + 2.0 * r2 * r2 / 945.0 - r2 * r2 * r2 / 4725.0
    Rc = wp.min(R, 350.0)
    return (1.0 / wp.tanh(Rc) - 1.0 / R) / R


@wp.func
def sub_point(lo: wp.vec3, h: wp.vec3, i: int, j: int, k: int, a: int, b: int, c: int,
              sx: int, sy: int, sz: int):
    """World point of sub-point ``(a, b, c)`` of cell ``(i, j, k)`` (x, y, z)."""
    return lo + wp.vec3((float(i) + (float(a) + 0.5) / float(sx)) * h[0],
                        (float(j) + (float(b) + 0.5) / float(sy)) * h[1],
                        (float(k) + (float(c) + 0.5) / float(sz)) * h[2])


@functools.lru_cache(maxsize=None)
def make_grid_kernels(albedo_grid: bool):
    """The two medium stages, specialised on an albedo grid (cached)."""

    @wp.func
    def albedo_at(m: MediumGrid, x: wp.vec3):
        if wp.static(albedo_grid):
            return sample_rgb(m, m.albedo, x)
        return m.albedo_const

    @wp.kernel(enable_backward=False, module="unique")
    def coarse_medium_kernel(m: MediumGrid, lo: wp.vec3, h: wp.vec3, sx: int, sy: int, sz: int,
                             sigma: wp.array3d(dtype=wp.vec3), albedo: wp.array3d(dtype=wp.vec3)):
        k, j, i = wp.tid()
        s_sum = float(0.0)
        a_sum = wp.vec3(0.0, 0.0, 0.0)
        for c in range(sz):
            for b in range(sy):
                for a in range(sx):
                    x = sub_point(lo, h, i, j, k, a, b, c, sx, sy, sz)
                    sg = sample_sigma_t(m, x)
                    s_sum += sg
                    a_sum += sg * albedo_at(m, x)
        n = float(sx * sy * sz)
        sig = (s_sum / n) * m.extinction
        sca = wp.cw_mul(a_sum / n, m.extinction)
        alb = wp.vec3(0.0, 0.0, 0.0)
        for ch in range(3):
            if sig[ch] > 0.0:
                alb[ch] = wp.clamp(sca[ch] / sig[ch], 0.0, 1.0)
        sigma[k, j, i] = sig
        albedo[k, j, i] = alb

    @wp.kernel(enable_backward=False, module="unique")
    def sun_source_kernel(m: MediumGrid, lo: wp.vec3, h: wp.vec3, sx: int, sy: int, sz: int,
                          w_l: wp.vec3, chord: float, step: float,
                          q0: wp.array3d(dtype=wp.vec3)):
        k, j, i = wp.tid()
        q = wp.vec3(0.0, 0.0, 0.0)
        for c in range(sz):
            for b in range(sy):
                for a in range(sx):
                    x = sub_point(lo, h, i, j, k, a, b, c, sx, sy, sz)
                    tau_f = shadow_optical_depth(m, x - (0.5 * chord) * w_l, -w_l, step, 0.5)
                    sg = sample_sigma_t(m, x)
                    kept = one_minus_exp3((sg * chord) * m.extinction)
                    q += wp.cw_mul(wp.cw_mul(albedo_at(m, x), exp3(-tau_f * m.extinction)),
                                   kept) / chord
        q0[k, j, i] = q / float(sx * sy * sz)

    return coarse_medium_kernel, sun_source_kernel


@wp.func
def grad_axis(phi: wp.array3d(dtype=wp.vec3), k: int, j: int, i: int, axis: int, h: float):
    """Central difference of ``phi`` along ``axis`` (0 x, 1 y, 2 z), one-sided
    at the border, 0 on an axis of one cell (``cpu_reference.diffusion._gradient``)."""
    n = phi.shape[2 - axis]
    idx = i
    if axis == 1:
        idx = j
    if axis == 2:
        idx = k
    hi = wp.min(idx + 1, n - 1)
    lo = wp.max(idx - 1, 0)
    if hi == lo:
        return wp.vec3(0.0, 0.0, 0.0)
    a = phi[k, j, hi]
    b = phi[k, j, lo]
    if axis == 1:
        a = phi[k, hi, i]
        b = phi[k, lo, i]
    if axis == 2:
        a = phi[hi, j, i]
        b = phi[lo, j, i]
    return (a - b) / (float(hi - lo) * h)


@wp.kernel(enable_backward=False)
def diffusion_coefficient_kernel(phi: wp.array3d(dtype=wp.vec3), sig_tr: wp.array3d(dtype=wp.vec3),
                                 h: wp.vec3, inv_L: float, kind: int, classic: int, ch: int,
                                 D: wp.array3d(dtype=wp.vec3)):
    """``D`` of channel ``ch`` (``cpu_reference.diffusion.diffusion_coefficient``);
    the others keep theirs (the D of their own last solve)."""
    k, j, i = wp.tid()
    gx = grad_axis(phi, k, j, i, 0, h[0])
    gy = grad_axis(phi, k, j, i, 1, h[1])
    gz = grad_axis(phi, k, j, i, 2, h[2])
    out = D[k, j, i]
    sig = wp.max(sig_tr[k, j, i][ch], inv_L)
    R = float(0.0)
    if classic == 0:
        grad = wp.sqrt(gx[ch] * gx[ch] + gy[ch] * gy[ch] + gz[ch] * gz[ch])
        R = grad / (sig * wp.max(phi[k, j, i][ch], 1.0e-30))
    out[ch] = flux_limiter(kind, R) / sig
    D[k, j, i] = out


@wp.kernel(enable_backward=False)
def store_channel_kernel(x: wp.array(dtype=wp.float64), ch: int, phi: wp.array3d(dtype=wp.vec3)):
    """``phi[..., ch] = max(x, 0)`` (the first moment can undershoot)."""
    k, j, i = wp.tid()
    row = (k * phi.shape[1] + j) * phi.shape[2] + i
    v = phi[k, j, i]
    v[ch] = wp.max(float(x[row]), 0.0)
    phi[k, j, i] = v


@wp.kernel(enable_backward=False)
def flux_kernel(phi: wp.array3d(dtype=wp.vec3), D: wp.array3d(dtype=wp.vec3),
                q0: wp.array3d(dtype=wp.vec3), gw: wp.vec3, h: wp.vec3,
                fx: wp.array3d(dtype=wp.vec3), fy: wp.array3d(dtype=wp.vec3),
                fz: wp.array3d(dtype=wp.vec3)):
    """``E = -D grad phi + 3 D q0 g w_l`` per channel, one array per component,
    with the ``D`` of each channel's last solve."""
    k, j, i = wp.tid()
    Dk = D[k, j, i]
    q = q0[k, j, i]
    fx[k, j, i] = wp.cw_mul(Dk, -grad_axis(phi, k, j, i, 0, h[0]) + 3.0 * gw[0] * q)
    fy[k, j, i] = wp.cw_mul(Dk, -grad_axis(phi, k, j, i, 1, h[1]) + 3.0 * gw[1] * q)
    fz[k, j, i] = wp.cw_mul(Dk, -grad_axis(phi, k, j, i, 2, h[2]) + 3.0 * gw[2] * q)


@wp.func
def coarse_coords(lo: wp.vec3, inv_h: wp.vec3, x: wp.vec3):
    return wp.cw_mul(x - lo, inv_h) - wp.vec3(0.5, 0.5, 0.5)


@wp.kernel(enable_backward=False)
def eye_march_kernel(m: MediumGrid, cam: CameraParams, lo: wp.vec3, inv_h: wp.vec3,
                     phi: wp.array3d(dtype=wp.vec3), fx: wp.array3d(dtype=wp.vec3),
                     fy: wp.array3d(dtype=wp.vec3), fz: wp.array3d(dtype=wp.vec3),
                     g: float, eye: int, albedo_grid: int, irradiance: wp.vec3, step: float,
                     image: wp.array2d(dtype=wp.vec3)):
    """``cpu_reference.diffusion.eye_march`` for pixel ``(row, col)``."""
    row, col = wp.tid()
    o, d = camera_ray(cam, row, col)
    t0, t1 = ray_box(o, d, m.box_min, m.box_max)
    L = wp.vec3(0.0, 0.0, 0.0)
    T = wp.vec3(1.0, 1.0, 1.0)
    if t1 > t0:
        n = march_steps(t1 - t0, step)
        ds = (t1 - t0) / float(n)
        for s in range(n):
            x = o + (t0 + (float(s) + 0.5) * ds) * d
            sg = sample_sigma_t(m, x)
            if sg > 0.0:
                tau = (sg * ds) * m.extinction
                alb = m.albedo_const
                if albedo_grid != 0:
                    alb = sample_rgb(m, m.albedo, x)
                gc = coarse_coords(lo, inv_h, x)
                S = trilinear(phi, gc[0], gc[1], gc[2])
                if eye == 1:
                    Ew = -(d[0] * trilinear(fx, gc[0], gc[1], gc[2])
                           + d[1] * trilinear(fy, gc[0], gc[1], gc[2])
                           + d[2] * trilinear(fz, gc[0], gc[1], gc[2]))
                    S = S + (3.0 * g) * Ew
                    S = wp.vec3(wp.max(S[0], 0.0), wp.max(S[1], 0.0), wp.max(S[2], 0.0))
                src = wp.cw_mul(wp.cw_mul(alb, irradiance), S) * INV_4PI
                L = L + wp.cw_mul(T, wp.cw_mul(one_minus_exp3(tau), src))
                T = wp.cw_mul(T, exp3(-tau))
    image[row, col] = L


# --- host side: the stages ----------------------------------------------------


def _v3(t) -> wp.vec3:
    return wp.vec3(*[float(v) for v in t])


def _grid_array(grid: DiffusionGrid, device: str):
    return wp.zeros(grid.shape, dtype=wp.vec3, device=device)


def coarse_medium(grid: DiffusionGrid, medium: GridMedium, m: MediumGrid, device: str):
    """Extinction and albedo per cell, ``(nz, ny, nx)`` ``vec3`` arrays."""
    sx, sy, sz = sub_samples(medium.shape_xyz, grid, COEFF_SUB)
    sigma, albedo = _grid_array(grid, device), _grid_array(grid, device)
    kern, _ = make_grid_kernels(medium.albedo is not None)
    wp.launch(kern, dim=grid.shape, device=device,
              inputs=[m, _v3(grid.box_min), _v3(grid.h), sx, sy, sz, sigma, albedo])
    return sigma, albedo


def sun_source(grid: DiffusionGrid, medium: GridMedium, m: MediumGrid, scene: Scene,
               step: float, device: str):
    """``q0`` per cell for unit irradiance (``cpu_reference.diffusion.sun_source``)."""
    w_l = np.asarray(scene.light.direction, np.float64)
    s = sub_samples(medium.shape_xyz, grid, SOURCE_SUB)
    c = chord_along(tuple(h / k for h, k in zip(grid.h, s)), w_l)
    q0 = _grid_array(grid, device)
    _, kern = make_grid_kernels(medium.albedo is not None)
    wp.launch(kern, dim=grid.shape, device=device,
              inputs=[m, _v3(grid.box_min), _v3(grid.h), *s, _v3(w_l), float(c), float(step), q0])
    return q0


def cg_tolerance(change: float) -> float:
    """``cpu_reference.diffusion.cg_tolerance``."""
    return max(CG_RTOL, min(1e-2, 0.1 * change))


def _solve_linear(D, sig_a, q0, gw, grid: DiffusionGrid, ch: int, cg: PCG, rtol: float):
    """Assemble channel ``ch`` into the workspace ``cg`` and solve it there
    (:class:`gpu_warp.diffusion_cg.PCG`); ``cg.x`` is the warm start and the
    result. Returns ``(iterations, relative residual)``."""
    wp.launch(diffusion_operator_kernel, dim=grid.shape, device=cg.device,
              inputs=[D, sig_a, q0, gw, _v3(grid.h), ch, *cg.op, cg.b])
    return cg.solve(rtol, 20 * grid.cells)


def solve_diffusion(grid: DiffusionGrid, sigma, albedo, q0, g: float, w_l,
                    name: str = "levermore_pomraning", first_moment: bool = True,
                    device: str = "cpu"):
    """``(phi, (fx, fy, fz), info)`` (``cpu_reference.diffusion.solve_diffusion``):
    the same lagged-D outer loop and stopping rules, per distinct channel."""
    sig, alb = sigma.numpy().astype(np.float64), albedo.numpy().astype(np.float64)
    sig_s = sig * alb
    sig_a_h = sig - sig_s
    sig_tr = wp.array((sig_a_h + sig_s * (1.0 - g)).astype(np.float32), dtype=wp.vec3,
                      device=device)
    sig_a = wp.array(sig_a_h.astype(np.float32), dtype=wp.vec3, device=device)
    gw = _v3(np.asarray(w_l, np.float64) * (g if first_moment else 0.0))
    kind = FLUX_LIMITERS.index(name)
    phi, D = _grid_array(grid, device), _grid_array(grid, device)
    info = {"outer": [], "cg_iterations": [], "change": [], "residual": []}
    q_h = q0.numpy()
    channels = _distinct_channels(sig, alb, q_h)
    cg = PCG(grid.shape, device)
    for c in sorted(set(channels)):
        ch = _solve_channel(grid, phi, D, sig_tr, sig_a, q0, gw, kind, c, cg)
        for k in info:
            info[k].append(ch[k])
    phi = wp.array(phi.numpy()[..., channels], dtype=wp.vec3, device=device)
    D = wp.array(D.numpy()[..., channels], dtype=wp.vec3, device=device)
    flux = tuple(_grid_array(grid, device) for _ in range(3))
    wp.launch(flux_kernel, dim=grid.shape, device=device,
              inputs=[phi, D, q0, gw, _v3(grid.h), *flux])
    return phi, flux, info


def _distinct_channels(sig, alb, q) -> list:
    """For each channel the first channel with the same medium and source (grey
    media solve once)."""
    out = []
    for c in range(3):
        same = [e for e in range(c) if np.array_equal(sig[..., e], sig[..., c])
                and np.array_equal(alb[..., e], alb[..., c]) and np.array_equal(q[..., e], q[..., c])]
        out.append(same[0] if same else c)
    return out


def _solve_channel(grid, phi, D, sig_tr, sig_a, q0, gw, kind, ch, cg: PCG):
    """One channel's lagged-D iteration, ``phi[..., ch]`` in place."""
    device = cg.device
    cg.x.zero_()
    its, change, res, outer, prev = 0, math.inf, 0.0, 0, None
    for outer in range(1, MAX_OUTER + 1):
        wp.launch(diffusion_coefficient_kernel, dim=grid.shape, device=device,
                  inputs=[phi, sig_tr, _v3(grid.h), 1.0 / grid.L, kind, int(prev is None), ch, D])
        k, res = _solve_linear(D, sig_a, q0, gw, grid, ch, cg,
                               CG_RTOL if kind == 2 else cg_tolerance(change))
        its += k
        wp.launch(store_channel_kernel, dim=grid.shape, device=device, inputs=[cg.x, ch, phi])
        new = phi.numpy()[..., ch].astype(np.float64)
        norm = float(np.linalg.norm(new))
        change = 0.0 if prev is None and kind == 2 else (
            float(np.linalg.norm(new - prev) / norm) if prev is not None and norm > 0 else math.inf)
        prev = new
        if kind == 2 or change < OUTER_TOL or norm == 0.0:
            break
    return {"outer": outer, "cg_iterations": its, "change": change, "residual": res}


def eye_march(scene: Scene, medium: GridMedium, m: MediumGrid, grid: DiffusionGrid, phi, flux,
              g: float, eye: str = "p1", step=None, device: str = "cpu") -> "DeviceImage":
    """``(H, W, 3)`` multiply-scattered radiance (``cpu_reference.diffusion.eye_march``),
    left on the device (``.fetch()`` reads it)."""
    cam = camera_params(scene.camera)
    step = float(min(medium.voxel_size)) if step is None else float(step)
    img = wp.zeros((cam.height, cam.width), dtype=wp.vec3, device=device)
    wp.launch(eye_march_kernel, dim=(cam.height, cam.width), device=device,
              inputs=[m, cam, _v3(grid.box_min), _v3([1.0 / h for h in grid.h]), phi, *flux,
                      float(g), EYE_CODES[eye], int(medium.albedo is not None),
                      _v3(scene.light.irradiance), step, img])
    return DeviceImage(img, (cam.height, cam.width))


#: diffusion solves kept per resident state (one per light direction and settings)
MAX_SOLVES = 4


def cached_solve(scene: Scene, state, first_moment: bool = True, limiter_name=None, n=None):
    """Stages 1-3 for this light on the resident medium ``state``, solved
    once: ``(grid, phi, flux, info, hit)``. Kept in the state's light state,
    keyed on the light's direction, the phase function and the grid settings
    (the fluence is per unit irradiance, so a change of irradiance reuses it);
    the coarse medium, which the light does not change, is a resident part."""
    medium, device, m = state.medium, state.device, state.grid()
    n = int(n or scene.render.diffusion_grid)
    name = limiter_name or scene.render.flux_limiter
    key = (tuple(scene.light.direction), repr(scene.medium.phase), n, name, bool(first_moment))
    solves = state.light_state("diffusion", dict)
    hit = solves.get(key)
    if hit is not None:
        return (*hit, True)
    grid = medium_grid(medium, n)
    g = mean_cosine(scene.medium.phase)
    sigma, albedo = state.part(("coarse", n), lambda: coarse_medium(grid, medium, m, device))
    q0 = sun_source(grid, medium, m, scene, float(min(medium.voxel_size)), device)
    phi, flux, info = solve_diffusion(grid, sigma, albedo, q0, g, scene.light.direction, name,
                                      first_moment, device)
    if len(solves) >= MAX_SOLVES:
        solves.pop(next(iter(solves)))
    solves[key] = (grid, phi, flux, info)
    return grid, phi, flux, info, False


def multiple_scattering(scene: Scene, medium: GridMedium, device: str, eye: str = "p1",
                        first_moment: bool = True, limiter_name=None, n=None, state=None):
    """``(image, info)``: the multiply-scattered radiance (``cpu_reference.diffusion.multiple_scattering``)."""
    img, info = multiple_scattering_device(scene, medium, device, eye, first_moment,
                                           limiter_name, n, state)
    return img.fetch(), info


def multiple_scattering_device(scene: Scene, medium: GridMedium, device: str, eye: str = "p1",
                               first_moment: bool = True, limiter_name=None, n=None,
                               state=None):
    """:func:`multiple_scattering` with the image left on the device."""
    state = resident_for(medium, device, state)
    grid, phi, flux, info, hit = cached_solve(scene, state, first_moment, limiter_name, n)
    img = eye_march(scene, medium, state.grid(), grid, phi, flux,
                    mean_cosine(scene.medium.phase), eye, device=device)
    return img, {**info, "cached": hit, "grid": grid.shape}


def render_diffusion(scene: Scene, medium: GridMedium, device: str, features: Features, *,
                     method: str, trace=None, progress=False, state=None,
                     **options) -> RenderResult:
    """The ``warp`` entry of ``diffusion``: ``shadowed`` by the Warp slicer plus
    :func:`multiple_scattering` (``cpu_reference.diffusion.render_diffusion``)."""
    state = resident_for(medium, device, state)
    single = Features(**{**features.as_dict(), "indirect": False})
    if not features.indirect:
        return render_half_angle(scene, medium, device, single, method="shadowed", trace=trace,
                                 progress=progress, state=state, **options)
    res = render_half_angle_part(scene, medium, device, single, method="shadowed", trace=trace,
                                 state=state, **options)
    t0 = time.perf_counter()
    ms, info = multiple_scattering_device(scene, medium, device, state=state)
    img = (res.device_image + ms).check(method)      # the sum's check covers both parts
    dt = time.perf_counter() - t0
    res.info.update(diffusion=info, diffusion_seconds=dt, seconds=res.info["seconds"] + dt)
    return RenderResult(None, features, trace=res.trace, info=res.info, fetch=img.fetch,
                        device_image=img)
