"""``photon_grid`` in NumPy: the CPU reference of :mod:`gpu_warp.photon_grid`.

The same stages, written for clarity rather than speed (vectorised over
photons and pixels, small scenes only):

1. ``trace_photons``: photons from :func:`volgi.photon_grid.light_source`,
   delta-tracked against the one global majorant (the Warp twin's majorant
   grid and regular tracking change the cost, not the expectation), scattered
   by :func:`cpu_reference.phase.phase_sample`, with the path tracer's Russian
   roulette; collisions from the second on add power, power x direction and
   squared power to the cell holding them (``np.add.at``): with two lobes the
   second collisions to one grid set, the later ones to the other. With the
   exact eye phase, ``D`` holds the power times the phase function from the
   photon's direction towards the camera instead.
2. ``eye_pass``: strata of half a voxel along each eye ray;
   ``T (1 - exp(-sigma_t,c ds)) albedo_c (C_c / (ext_c M)) p_lobe``, summed
   over the grid sets, each with its own lobe (exact eye phase:
   ``D_c / (ext_c M)`` in place of ``p_lobe C_c / (ext_c M)``).
3. ``shadowed`` from :func:`cpu_reference.slicer.render_half_angle`, plus 2.

Random numbers come from ``numpy.random.default_rng(seed)``, so this agrees
with Warp in distribution, not sample for sample.
"""
from __future__ import annotations

import math

import numpy as np

from volgi.camera import camera_rays, march_steps
from volgi.errors import MethodError
from volgi.features import method_features
from volgi.medium import GridMedium
from volgi.photon_grid import GridCache, PhotonGrids, PhotonSettings, cache_key, check_light, \
    LOBE_MIN_SPREAD, eye_step, grid_shape, light_key, light_source, lobe_mean_cosine, \
    mass_grid, view_point
from volgi.results import RenderResult
from volgi.scene import Scene

from .phase import phase_eval_directions, phase_sample
from .resident import resident_of
from .sampling import _axis, trilinear, world_to_grid
from .slicer import render_half_angle

RR_DEPTH = 3


def cell_masses(medium: GridMedium, shape):
    """:func:`volgi.photon_grid.mass_grid`, kept in a resident medium's state."""
    state = resident_of(medium)
    if state is None:
        return mass_grid(medium, shape)
    return state.part(("mass", tuple(shape)), lambda: mass_grid(medium, shape))


def _sample(medium: GridMedium, grid, x: np.ndarray, channels: int = 0):
    """Trilinear ``grid`` (the medium's ``(z, y, x[, C])`` layout) at world ``x`` (N, 3)."""
    g = world_to_grid(x[:, 0], x[:, 1], x[:, 2], medium.box_min, medium.voxel_size)
    flat = grid.reshape(-1, channels) if channels else grid.reshape(-1)
    return trilinear(np, flat, grid.shape[:3], *g, channels=channels)


def _ray_box(o, d, lo, hi):
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / np.where(d == 0.0, 1e-30, d)
    a, b = (lo - o) * inv, (hi - o) * inv
    return np.maximum(np.minimum(a, b).max(axis=1), 0.0), np.maximum(a, b).min(axis=1)


def _rotate(w: np.ndarray, mu: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """Unit vectors at cosine ``mu``, azimuth ``phi`` about each row of ``w``
    (Duff et al.'s branch-free frame, as the Warp twin)."""
    s = np.where(w[:, 2] >= 0.0, 1.0, -1.0)
    a = -1.0 / (s + w[:, 2])
    b = w[:, 0] * w[:, 1] * a
    t1 = np.stack([1.0 + s * w[:, 0] ** 2 * a, s * b, -s * w[:, 0]], axis=1)
    t2 = np.stack([b, s + w[:, 1] ** 2 * a, -w[:, 1]], axis=1)
    st = np.sqrt(np.maximum(0.0, 1.0 - mu * mu))
    return mu[:, None] * w + (st * np.cos(phi))[:, None] * t1 + (st * np.sin(phi))[:, None] * t2


def _deposit(sums, shape, inv_cell, lo, x, w, d, p=None):
    """Add to one grid set ``sums = (C, D, W2)``; with ``p`` (the phase towards
    the camera per deposit), ``D`` takes ``w p`` in place of ``|w| d``."""
    C, D, W2 = sums
    q = np.floor((x - lo) * inv_cell).astype(np.int64)
    i = [np.clip(q[:, a], 0, shape[2 - a] - 1) for a in range(3)]
    a = w.sum(axis=1)
    np.add.at(C, (i[2], i[1], i[0]), w)
    np.add.at(D, (i[2], i[1], i[0]), a[:, None] * d if p is None else w * p[:, None])
    np.add.at(W2, (i[2], i[1], i[0]), a * a)


def toward_camera(scene: Scene, x: np.ndarray, d: np.ndarray) -> np.ndarray:
    """The phase function from photon directions ``d`` (N, 3) at ``x`` (N, 3)
    towards the camera: the eye ray through ``x`` runs along ``x - eye``
    (an orthographic camera's along its forward direction)."""
    eye, forward, ortho = view_point(scene)
    v = np.broadcast_to(forward, x.shape) if ortho else x - eye
    v = v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-300)   # a collision at the eye: 0
    return phase_eval_directions(scene.medium.phase, d, v)


def _empty_grids(medium: GridMedium, settings: PhotonSettings) -> PhotonGrids:
    """Zero sums (``settings.lobes`` grid sets) and the cell masses."""
    shape = grid_shape(medium, settings.grid, settings.lobes)
    z = [np.zeros(shape + (3,)), np.zeros(shape + (3,)), np.zeros(shape)]
    hi = [np.zeros_like(a) for a in z] if settings.lobes == 2 else [None] * 3
    return PhotonGrids(*z, cell_masses(medium, shape), *hi)


#: Most optical depth of the box's diagonal at the global majorant the NumPy
#: tracker takes on (each crossing costs about that many vectorised steps)
MAX_GLOBAL_DEPTH = 2.0e4


def _check_depth(scene: Scene, medium: GridMedium) -> None:
    """Refuse, in one line naming the key, a medium the global-majorant
    delta tracking of this reference would take minutes to cross."""
    diag = float(np.linalg.norm(np.subtract(medium.box_max, medium.box_min)))
    depth = float(medium.sigma_t_max) * diag
    if depth > MAX_GLOBAL_DEPTH:
        where = f"{scene.path}: " if scene.path else ""
        raise MethodError(f"{where}medium.density_scale: photon_grid on the CPU reference: the "
                          f"box's optical depth at the densest voxel is {depth:.3g}, over "
                          f"{MAX_GLOBAL_DEPTH:.0e} (use a Warp backend: it tracks dense "
                          "media regularly)")


def trace_photons(scene: Scene, medium: GridMedium, settings: PhotonSettings, n: int,
                  seed: int) -> PhotonGrids:
    """Stage 1: ``n`` photons into fresh grids (NumPy float64)."""
    grids = _empty_grids(medium, settings)
    shape = grids.M.shape
    sets = grids.sets()
    w_l = check_light(scene)
    if w_l is None or medium.sigma_t_max <= 0.0:
        return grids
    rng = np.random.default_rng(seed)
    ls = light_source(medium, w_l)
    lo, hi = np.asarray(medium.box_min, np.float64), np.asarray(medium.box_max, np.float64)
    inv_cell = np.array(shape[::-1]) / (hi - lo)
    ext = np.asarray(medium.extinction, np.float64)
    power = np.asarray(scene.light.irradiance, np.float64) * ls.area / n
    s, r = 2.0 * rng.random(n) - 1.0, 2.0 * rng.random(n) - 1.0
    pos = ls.centre + (s * ls.half[0])[:, None] * ls.u + (r * ls.half[1])[:, None] * ls.v \
        - ls.reach * w_l
    d = np.tile(w_l, (n, 1))
    w = np.ones((n, 3))
    chan = np.zeros(n, np.int64)
    if scene.medium.chromatic_extinction:
        chan = np.minimum((rng.random(n) * 3).astype(np.int64), 2)
        w = np.zeros((n, 3))
        w[np.arange(n), chan] = 3.0
    mu_bar = float(medium.sigma_t.max()) * ext[chan]
    n_coll = np.zeros(n, np.int64)
    t, t1 = _ray_box(pos, d, lo, hi)
    alive = t1 > t
    while alive.any():
        k = np.flatnonzero(alive)
        t[k] += -np.log1p(-rng.random(k.size)) / mu_bar[k]
        out = t[k] >= t1[k]
        alive[k[out]] = False
        k = k[~out]
        x = pos[k] + t[k, None] * d[k]
        sig = _sample(medium, medium.sigma_t, x) * ext[chan[k]]
        real = rng.random(k.size) * mu_bar[k] < sig
        k, x = k[real], x[real]
        n_coll[k] += 1
        deep = n_coll[k] > scene.render.max_depth
        alive[k[deep]] = False
        k, x = k[~deep], x[~deep]
        for j, sums in enumerate(sets):     # one set: from the 2nd on; two: the 2nd, the rest
            sel = n_coll[k] >= 2 if len(sets) == 1 else \
                (n_coll[k] == 2 if j == 0 else n_coll[k] >= 3)
            ks = k[sel]
            p = toward_camera(scene, x[sel], d[ks]) if settings.exact else None
            _deposit(sums, shape, inv_cell, lo, x[sel], w[ks] * power, d[ks], p)
        alb = _sample(medium, medium.albedo, x, 3) if medium.albedo is not None \
            else np.asarray(medium.albedo_const, np.float64)
        w[k] *= alb
        q = np.minimum(w[k].max(axis=1), 1.0)
        rr = n_coll[k] >= RR_DEPTH
        die = (rr & (rng.random(k.size) >= q)) | (w[k].max(axis=1) <= 0.0)
        w[k[rr & ~die]] /= q[rr & ~die, None]
        alive[k[die]] = False
        k, x = k[~die], x[~die]
        d[k] = _rotate(d[k], phase_sample(scene.medium.phase, rng, k.size),
                       2.0 * math.pi * rng.random(k.size))
        pos[k] = x
        t[k], t1[k] = _ray_box(x, d[k], lo, hi)
    return grids


def trilinear_sq(flat, shape, gx, gy, gz):
    """``sum_c w_c^2 v_c`` over the trilinear weights (see the Warp twin)."""
    nz, ny, nx = shape
    x0, x1, fx = _axis(np, gx, nx)
    y0, y1, fy = _axis(np, gy, ny)
    z0, z1, fz = _axis(np, gz, nz)
    out = 0.0
    for zi, wz in ((z0, (1 - fz) ** 2), (z1, fz ** 2)):
        for yi, wy in ((y0, (1 - fy) ** 2), (y1, fy ** 2)):
            for xi, wx in ((x0, (1 - fx) ** 2), (x1, fx ** 2)):
                out = out + wz * wy * wx * flat[(zi * ny + yi) * nx + xi]
    return out


def _hg(cos_t, g):
    den = 1.0 + g * g - 2.0 * g * cos_t
    return (1.0 - g * g) / (4.0 * math.pi * den * np.sqrt(den))


def lobe_phase(D, W, W2, g, to_eye):
    """The eye lobe of :func:`gpu_warp.photon_grid.lobe_phase`, per row."""
    n2 = (D * D).sum(axis=1)
    den = W * W - W2
    ok = (den > LOBE_MIN_SPREAD * W * W) & (n2 > 0.0)
    gl = np.sqrt(np.clip((n2 - W2) / np.where(ok, den, 1.0), 0.0, 1.0))
    geff = np.clip(g * gl, -0.999, 0.999)
    cos_t = (D * to_eye).sum(axis=1) / np.sqrt(np.where(ok, n2, 1.0))
    return np.where(ok, _hg(cos_t, geff), 1.0 / (4.0 * math.pi))


def _source(medium, grids, settings, x, to_eye, sig, tau, ds, shape, cell, g_phase):
    """One stratum's ``(1 - exp(-sigma_t,c ds)) J_c / sigma_t,c`` at samples
    ``x``: ``J`` summed over the grid sets, each with its own lobe."""
    lo = np.asarray(medium.box_min, np.float64)
    ext = np.asarray(medium.extinction, np.float64)
    gc = world_to_grid(x[:, 0], x[:, 1], x[:, 2], lo, cell)
    mass = trilinear(np, grids.M.reshape(-1), shape, *gc)
    pc = np.zeros((x.shape[0], 3))
    for Cg, Dg, W2g in grids.sets():
        if settings.exact:          # D holds the phase-weighted power itself
            pc += trilinear(np, Dg.reshape(-1, 3), shape, *gc, channels=3)
            continue
        C = trilinear(np, Cg.reshape(-1, 3), shape, *gc, channels=3)
        p = np.full(x.shape[0], 1.0 / (4.0 * math.pi))
        if settings.lobe:
            Dx = trilinear(np, Dg.reshape(-1, 3), shape, *gc, channels=3)
            p = lobe_phase(Dx, C.sum(axis=1), trilinear_sq(W2g.reshape(-1), shape, *gc),
                           g_phase, to_eye)
        pc += p[:, None] * C
    alb = _sample(medium, medium.albedo, x, 3) if medium.albedo is not None \
        else np.asarray(medium.albedo_const, np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        src = np.where((mass > 0)[:, None], pc / np.where(mass > 0, mass, 1.0)[:, None], 0.0)
        per = np.where(ext > 0, -np.expm1(-tau) / np.where(ext > 0, ext, 1.0),
                       sig[:, None] * ds[:, None])
    return per * alb * src


def eye_pass(scene: Scene, medium: GridMedium, grids: PhotonGrids, settings: PhotonSettings):
    """Stage 2: the multiply-scattered radiance per pixel, (H, W, 3)."""
    o, d = camera_rays(scene.camera)
    H, W = scene.camera.height, scene.camera.width
    o, d = np.broadcast_to(o, d.shape).reshape(-1, 3), d.reshape(-1, 3)
    lo, hi = np.asarray(medium.box_min, np.float64), np.asarray(medium.box_max, np.float64)
    t0, t1 = _ray_box(o, d, lo, hi)
    hit = t1 > t0
    ds_max = eye_step(medium, scene.render.slices)
    n = np.where(hit, march_steps(t1 - t0, ds_max), 0)
    ds = np.where(hit, (t1 - t0) / np.maximum(n, 1), 0.0)
    ext = np.asarray(medium.extinction, np.float64)
    shape = grids.M.shape
    cell = (hi - lo) / np.array(shape[::-1])
    g_phase = lobe_mean_cosine(scene.medium.phase)
    L = np.zeros((o.shape[0], 3))
    T = np.ones((o.shape[0], 3))
    for k in range(int(n.max()) if n.size else 0):
        # as the Warp twin: rays past their strata or opaque (T < 1e-7) stop,
        # and only samples with medium read the grid
        live = np.flatnonzero((k < n) & (T.max(axis=1) >= 1e-7))
        x = o[live] + (t0[live] + (k + 0.5) * ds[live])[:, None] * d[live]
        sig = _sample(medium, medium.sigma_t, x)
        tau = sig[:, None] * ds[live, None] * ext
        T_in = T[live]
        T[live] = T_in * np.exp(-tau)
        m = sig > 0.0
        on = live[m]
        L[on] += T_in[m] * _source(medium, grids, settings, x[m], -d[on], sig[m], tau[m],
                                   ds[on], shape, cell, g_phase)
    return L.reshape(H, W, 3).astype(np.float32)


def _lincomb(terms):
    return sum(w * a for w, a in terms)


def render_photon_grid(scene: Scene, medium: GridMedium, B, features, *, method: str,
                       trace=None, progress: bool = False, **options) -> RenderResult:
    """``shadowed`` plus the photon grid (the ``cpu`` entry of ``photon_grid``,
    with every entry's signature); options as
    :func:`gpu_warp.photon_grid.render_photon_grid`."""
    settings = PhotonSettings.from_options(scene, options)
    options.pop("count_lookups", None)
    if options:
        raise MethodError(f"photon_grid: unknown options {sorted(options)} (expected photons, "
                          "grid, refresh, lobe, lobes, eye_phase, seed)")
    _check_depth(scene, medium)
    state = resident_of(medium)
    cache = GridCache() if state is None else state.light_state("photon_grid", GridCache)
    grids, how = cache.get(cache_key(scene, settings, "numpy"), light_key(scene, settings),
                           settings, lambda n, seed: trace_photons(scene, medium, settings, n,
                                                                   seed), _lincomb)
    ms = eye_pass(scene, medium, grids, settings) if features.indirect else 0.0
    single = render_half_angle(scene, medium, B, features & method_features("shadowed"),
                               method="shadowed", trace=trace,
                               progress=progress and "photon_grid: shadowed slices")
    img = (single.image + ms).astype(np.float32)
    if not np.isfinite(img).all():
        raise FloatingPointError("photon_grid: non-finite image")
    return RenderResult(img, features, trace=single.trace,
                        info=dict(single.info, photon_pass=how, photons=settings.photons,
                                  grid=settings.grid, lobes=settings.lobes))
