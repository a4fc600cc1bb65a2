"""Regular tracking through the trilinear medium: exact optical depth cell by cell.

Delta and ratio tracking cost about ``majorant x length`` lookups. Where one
majorant block holds both empty space and a dense medium (the edge of a
cloud at density 3e5), that is tens of thousands of null collisions per
crossing, whatever the medium is along the ray. There the tracker in
:mod:`gpu_warp.majorant` switches to this walk instead.

Between voxel centres the extinction is trilinear, so along a ray inside one
cell of the centre lattice it is a cubic in ``t``. The walk steps from lattice
plane to lattice plane (a 3-D DDA, the same as the majorant blocks', offset by
half a voxel), reads the cell's eight corners once (one lookup: a trilinear
sample reads the same eight) and evaluates the cubic at four equally spaced
points. Simpson's 3/8 rule is exact for cubics, so each segment's optical
depth is exact up to float32 rounding; free flights invert the quartic
cumulative depth in the cell where the drawn depth is reached (safeguarded
Newton). The transmittance of next-event estimation becomes
``exp(-tau)``, with no variance at all; Russian roulette below the tracker's
threshold ends walks that have become dark. Cost: one lookup per cell
crossed, independent of the density.
"""
from __future__ import annotations

from .device import init_warp
from .medium_grid import MediumGrid

wp = init_warp()

#: Newton-bisection iterations of the in-cell inversion (float32 converges in ~6)
SOLVE_ITERS = 24


@wp.func
def _corner_lerp(m: MediumGrid, x0: int, x1: int, y0: int, y1: int, z0: int, z1: int,
                 fx: float, fy: float, fz: float):
    v = m.sigma_t
    c00 = v[z0, y0, x0] + fx * (v[z0, y0, x1] - v[z0, y0, x0])
    c01 = v[z0, y1, x0] + fx * (v[z0, y1, x1] - v[z0, y1, x0])
    c10 = v[z1, y0, x0] + fx * (v[z1, y0, x1] - v[z1, y0, x0])
    c11 = v[z1, y1, x0] + fx * (v[z1, y1, x1] - v[z1, y1, x0])
    c0 = c00 + fy * (c01 - c00)
    c1 = c10 + fy * (c11 - c10)
    return c0 + fz * (c1 - c0)


@wp.func
def _lo(g: float, n: int):
    return wp.clamp(int(wp.floor(g)), 0, n - 1)


@wp.func
def segment_samples(m: MediumGrid, o: wp.vec3, d: wp.vec3, ta: float, tb: float):
    """``sigma_t`` at ``ta + (0, 1/3, 2/3, 1) (tb - ta)`` from the one cell of
    the centre lattice the segment lies in (read once)."""
    ga = wp.cw_mul(o + ta * d - m.box_min, m.inv_voxel) - wp.vec3(0.5, 0.5, 0.5)
    gb = wp.cw_mul(o + tb * d - m.box_min, m.inv_voxel) - wp.vec3(0.5, 0.5, 0.5)
    gm = 0.5 * (ga + gb)
    nz = m.sigma_t.shape[0]
    ny = m.sigma_t.shape[1]
    nx = m.sigma_t.shape[2]
    ix = int(wp.floor(gm[0]))
    iy = int(wp.floor(gm[1]))
    iz = int(wp.floor(gm[2]))
    x0 = _lo(float(ix), nx)
    x1 = _lo(float(ix + 1), nx)
    y0 = _lo(float(iy), ny)
    y1 = _lo(float(iy + 1), ny)
    z0 = _lo(float(iz), nz)
    z1 = _lo(float(iz + 1), nz)
    base = wp.vec3(float(ix), float(iy), float(iz))
    f = wp.vec4(0.0, 0.0, 0.0, 0.0)
    for k in range(4):
        g = ga + (float(k) / 3.0) * (gb - ga) - base
        f[k] = _corner_lerp(m, x0, x1, y0, y1, z0, z1, wp.clamp(g[0], 0.0, 1.0),
                            wp.clamp(g[1], 0.0, 1.0), wp.clamp(g[2], 0.0, 1.0))
    return f


@wp.func
def cubic_coefficients(f: wp.vec4):
    """Monomial coefficients ``(a0, a1, a2, a3)`` of the cubic through ``f``
    at ``s = 0, 1/3, 2/3, 1``."""
    return wp.vec4(f[0],
                   0.5 * (-11.0 * f[0] + 18.0 * f[1] - 9.0 * f[2] + 2.0 * f[3]),
                   4.5 * (2.0 * f[0] - 5.0 * f[1] + 4.0 * f[2] - f[3]),
                   4.5 * (-f[0] + 3.0 * f[1] - 3.0 * f[2] + f[3]))


@wp.func
def invert_depth(a: wp.vec4, r: float):
    """``s`` in [0, 1] with ``int_0^s p = r`` for the cubic ``p`` of ``a``
    (non-negative, so the integral is monotone): Newton kept inside a
    shrinking bracket."""
    lo = float(0.0)
    hi = float(1.0)
    s = float(0.5)
    for _i in range(SOLVE_ITERS):
        F = s * (a[0] + s * (0.5 * a[1] + s * (a[2] / 3.0 + s * 0.25 * a[3]))) - r
        if F > 0.0:
            hi = s
        else:
            lo = s
        p = a[0] + s * (a[1] + s * (a[2] + s * a[3]))
        s_new = 0.5 * (lo + hi)
        if p > 0.0:
            s_try = s - F / p
            if s_try > lo and s_try < hi:
                s_new = s_try
        s = s_new
    return s


@wp.func
def _next_plane(g: float, g_ahead: float, gd: float, t: float):
    """``t`` of the next centre-lattice plane after grid coordinate ``g``
    moving at ``gd`` grid units per unit ``t``; the plane is chosen from
    ``g_ahead``, a point just ahead, so a walk standing on a plane moves on."""
    if gd > 0.0:
        return t + (wp.floor(g_ahead) + 1.0 - g) / gd
    if gd < 0.0:
        return t + (wp.ceil(g_ahead) - 1.0 - g) / gd
    return 1.0e30


@wp.func
def regular_walk(m: MediumGrid, o: wp.vec3, d: wp.vec3, ta: float, tb: float, scale: float,
                 ratio: int, T: float, rr_threshold: float, state: wp.uint32):
    """Track ``o + t d`` over ``(ta, tb)`` with exact cell optical depths.

    ``ratio == 0``: one exponential depth is drawn and the real collision
    found exactly. ``ratio == 1``: ``T *= exp(-tau)`` per cell, Russian
    roulette below ``rr_threshold``. Returns ``(status, t, T, state, lookups)``,
    status 1 a collision at ``t``, 2 a path killed by roulette, 0 neither.
    """
    gd = wp.cw_mul(d, m.inv_voxel)
    target = float(0.0)
    if ratio == 0:
        target = -wp.log(1.0 - wp.randf(state))
    tau = float(0.0)
    n_look = int(0)
    t = ta
    max_steps = m.sigma_t.shape[0] + m.sigma_t.shape[1] + m.sigma_t.shape[2] + 4
    for _step in range(max_steps):
        if t >= tb:
            break
        # the next plane from a point just inside the segment: robust at planes
        g = wp.cw_mul(o + t * d - m.box_min, m.inv_voxel) - wp.vec3(0.5, 0.5, 0.5)
        ga = g + 1.0e-4 * wp.vec3(wp.sign(gd[0]), wp.sign(gd[1]), wp.sign(gd[2]))
        tn = wp.min(wp.min(_next_plane(g[0], ga[0], gd[0], t), _next_plane(g[1], ga[1], gd[1], t)),
                    _next_plane(g[2], ga[2], gd[2], t))
        tn = wp.max(tn, t + wp.abs(t) * 2.384185791015625e-07 + 1.0e-30)
        tn = wp.min(tn, tb)
        h = tn - t
        f = segment_samples(m, o, d, t, tn)
        n_look += 1
        depth = scale * h * (f[0] + 3.0 * f[1] + 3.0 * f[2] + f[3]) * 0.125
        if ratio == 0:
            if tau + depth >= target and depth > 0.0:
                s = invert_depth(cubic_coefficients(f), (target - tau) / (scale * h))
                return int(1), t + s * h, T, state, n_look
            tau += depth
        else:
            T *= wp.exp(-depth)
            if T < rr_threshold:
                if wp.randf(state) * rr_threshold >= T:
                    return int(2), tb, 0.0, state, n_look
                T = rr_threshold
        t = tn
    return int(0), tb, T, state, n_look
