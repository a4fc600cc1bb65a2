"""``photon_grid`` on Warp: photons into a coarse grid, added to ``shadowed``.

Stages (the same names in :mod:`cpu_reference.photon_grid`):

1. ``trace_photons``: one thread per photon. It starts on the rectangle of
   :func:`volgi.photon_grid.light_source` with power ``E x area / n`` and is
   tracked by the path tracer's own tracker (:func:`gpu_warp.majorant.track`:
   delta tracking on the majorant grid, regular tracking in dense blocks),
   scattered by the phase function and weighted by the albedo, with the path
   tracer's Russian roulette and ``max_depth``. From its second collision on
   (the first is single scattering, which the slicer computes exactly) each
   collision adds to the cell it falls in: the arriving power ``C`` (RGB), the
   power times the travel direction ``D`` and the squared power ``W2``. With
   two lobes (``lobes=2``) the second collisions add to one grid set and the
   third and later to another (the masses are shared). With the exact eye
   phase (``eye_phase="exact"``) ``D`` takes the power times the phase
   function from the travel direction towards the camera instead.
   Chromatic extinction: each photon tracks one channel, as the path tracer does.
2. ``eye_pass``: one thread per pixel marches the eye ray. The collision
   estimator gives ``C_c = int_cell sigma_t,c phi_c dV``; dividing by the cell's
   ``M = int_cell sigma_t dV`` (both trilinear between cell centres, so the
   ratio is a sigma-weighted mean fluence, defined wherever there is medium)
   gives the multiply-scattered source
   ``J_c / sigma_t,c = albedo_c (C_c / (ext_c M)) p_lobe(mu)``, integrated like
   ``raymarch_single``'s strata: ``T (1 - exp(-sigma_t,c ds)) J_c / sigma_t,c``.
   ``p_lobe`` (Elek's reconstruction): the arriving radiance is taken as an HG
   lobe about the mean direction ``D / |D|`` with mean cosine ``g_L = |D| / W``
   (unbiased for few photons: ``g_L^2 = (|D|^2 - S2) / (W^2 - S2)``, ``S2`` the
   ``W2`` of the cells mixed with the squared trilinear weights, the variance of
   the mix: with ``W2`` mixed linearly ``g_L`` came out too small, the lobe too
   isotropic and the lit side 5-8% too bright at 2^16 photons); an HG phase
   of mean cosine ``g`` convolved with it is exactly HG with ``g g_L``. With
   two grid sets each has its own lobe and their sources add (the forward
   order-2 light and the nearly diffuse orders 3+ no longer share one lobe,
   which sent too little of the orders 3+ back to the camera of a front-lit
   medium: README's ``photon_grid`` by order). With the exact eye phase the
   source is ``D_c / M`` itself: no lobe, and the grid depends on the camera.
3. the slicer's ``shadowed`` image (exact single scattering with shadows), to
   which the march is added.

The grid is view-independent (the exact eye phase's is not: it is also keyed
on the camera's view point) and kept, keyed on the light, in the medium's
resident state (:class:`volgi.photon_grid.GridCache` in
:class:`gpu_warp.resident.WarpResident`), with the medium, its majorant grid
and the cell masses (:func:`mass_grid_device`, reduced on the device).
"""
from __future__ import annotations

import functools
import time

import numpy as np

from volgi.errors import MethodError
from volgi.features import Features, method_features
from volgi.medium import GridMedium
from volgi.photon_grid import GridCache, PhotonGrids, PhotonSettings, cache_key, check_light, \
    LOBE_MIN_SPREAD, eye_step, grid_shape, light_key, light_source, \
    lobe_mean_cosine, view_point
from volgi.results import RenderResult
from volgi.scene import Scene

from .device import init_warp, register_cap
from .majorant import DEFAULT_BLOCK, MajorantGrid, make_track, needs_regular
from .medium_grid import MediumGrid, sample_rgb, sample_sigma_t
from .frame_image import DeviceImage
from .resident import resident_for
from . import pathtrace
from .pathtrace import check_majorant_depth
from .pathtrace_kernel import roulette, scatter_direction
from .phase import INV_4PI, PhaseParams, phase_eval_directions, phase_params
from .rays import CameraParams, camera_params, camera_ray, march_steps, ray_box
from .raymarch import one_minus_exp
from .sampling import axis_frac, axis_lo, trilinear
from .slicer import render_half_angle_part
from .photon_masses import mass_grid_device

wp = init_warp()

_SPREAD = wp.constant(LOBE_MIN_SPREAD)


@wp.struct
class CoarseGrid:
    """The photon grid's geometry: cell-centred like the medium's voxels."""

    box_min: wp.vec3
    inv_cell: wp.vec3
    dims: wp.vec3i      # cells along (x, y, z)


@wp.struct
class Source:
    centre: wp.vec3
    u: wp.vec3
    v: wp.vec3
    half_u: float
    half_v: float
    reach: float
    w_l: wp.vec3
    power: wp.vec3      # per photon, RGB


@wp.struct
class ViewPoint:
    """Where the exact eye phase's deposits look from: the camera's ``eye``, or
    for an orthographic camera (``ortho`` 1) its ``forward`` direction."""

    eye: wp.vec3
    forward: wp.vec3
    ortho: int


@wp.func
def deposit_sums(cg: CoarseGrid, x: wp.vec3, w: wp.vec3, dw: wp.vec3,
                 C: wp.array3d(dtype=wp.vec3), D: wp.array3d(dtype=wp.vec3),
                 W2: wp.array3d(dtype=float)):
    """Add ``w`` to ``C``, ``dw`` to ``D`` and ``|w|^2`` to ``W2`` of the cell holding ``x``."""
    q = wp.cw_mul(x - cg.box_min, cg.inv_cell)
    i = wp.clamp(int(wp.floor(q[0])), 0, cg.dims[0] - 1)
    j = wp.clamp(int(wp.floor(q[1])), 0, cg.dims[1] - 1)
    k = wp.clamp(int(wp.floor(q[2])), 0, cg.dims[2] - 1)
    a = w[0] + w[1] + w[2]
    wp.atomic_add(C, k, j, i, w)
    wp.atomic_add(D, k, j, i, dw)
    wp.atomic_add(W2, k, j, i, a * a)


@wp.func
def deposit(cg: CoarseGrid, x: wp.vec3, w: wp.vec3, d: wp.vec3, C: wp.array3d(dtype=wp.vec3),
            D: wp.array3d(dtype=wp.vec3), W2: wp.array3d(dtype=float)):
    """The lobe's deposit: ``D`` takes the power times the travel direction."""
    deposit_sums(cg, x, w, (w[0] + w[1] + w[2]) * d, C, D, W2)


@wp.func
def toward_camera(phase: PhaseParams, view: ViewPoint, x: wp.vec3, d: wp.vec3):
    """The phase function from travel direction ``d`` at ``x`` towards the
    camera (the eye ray through ``x`` runs along ``x - eye``)."""
    v = view.forward
    if view.ortho == 0:
        v = wp.normalize(x - view.eye)
    return phase_eval_directions(phase, d, v)


@functools.lru_cache(maxsize=None)
def make_photon_kernel(anisotropic: bool, albedo_grid: bool, chromatic: bool,
                       regular: bool = True, max_registers: int = 0, exact: bool = False):
    """The photon-tracing kernel for one feature set (cached); ``regular`` and
    ``max_registers`` as :func:`gpu_warp.pathtrace_kernel.make_pathtrace_kernel`'s;
    ``exact``: deposits weighted by the phase towards the camera."""
    aniso = 1 if anisotropic else 0
    track = make_track(regular)
    regs = register_cap(max_registers)

    @wp.kernel(enable_backward=False, module="unique", **regs)
    def trace_photons(m: MediumGrid, mg: MajorantGrid, phase: PhaseParams, src: Source,
                      cg: CoarseGrid, max_depth: int, rr_depth: int, seed: int,
                      C: wp.array3d(dtype=wp.vec3), D: wp.array3d(dtype=wp.vec3),
                      W2: wp.array3d(dtype=float), split: int,
                      C_hi: wp.array3d(dtype=wp.vec3), D_hi: wp.array3d(dtype=wp.vec3),
                      W2_hi: wp.array3d(dtype=float), view: ViewPoint,
                      lookups: wp.array(dtype=wp.int64)):
        tid = wp.tid()
        state = wp.rand_init(seed, tid)
        s = 2.0 * wp.randf(state) - 1.0
        r = 2.0 * wp.randf(state) - 1.0
        pos = src.centre + (s * src.half_u) * src.u + (r * src.half_v) * src.v - src.reach * src.w_l
        d = src.w_l
        w = wp.vec3(1.0, 1.0, 1.0)
        scale = m.extinction[0]
        if wp.static(chromatic):
            c = wp.min(int(wp.randf(state) * 3.0), 2)
            scale = m.extinction[c]
            w = wp.vec3(0.0, 0.0, 0.0)
            w[c] = 3.0
        n_look = int(0)
        n_coll = int(0)
        while True:
            t0, t1 = ray_box(pos, d, m.box_min, m.box_max)
            if t1 <= t0:
                break
            hit, t, _T, state, nl = track(m, mg, pos, d, t0, t1, scale, state, 0)
            n_look += nl
            if hit == 0:
                break
            x = pos + t * d
            n_coll += 1             # this collision scatters the n_coll-th time
            if n_coll > max_depth:
                break
            if wp.static(exact):
                if n_coll >= 2:
                    pw = wp.cw_mul(w, src.power)   # D: the power times the phase to the camera
                    deposit_sums(cg, x, pw, toward_camera(phase, view, x, d) * pw, C, D, W2)
            elif n_coll >= 3 and split != 0:      # two lobes: orders 3+ in their own set
                deposit(cg, x, wp.cw_mul(w, src.power), d, C_hi, D_hi, W2_hi)
            elif n_coll >= 2:
                deposit(cg, x, wp.cw_mul(w, src.power), d, C, D, W2)
            albedo = m.albedo_const
            if wp.static(albedo_grid):
                albedo = sample_rgb(m, m.albedo, x)
            w = wp.cw_mul(w, albedo)
            if n_coll >= rr_depth:
                alive, w, state = roulette(w, state)
                if alive == 0:
                    break
            if wp.max(wp.max(w[0], w[1]), w[2]) <= 0.0:
                break
            d, state = scatter_direction(phase, d, aniso, state)
            pos = x
        wp.atomic_add(lookups, 0, wp.int64(n_look))

    return trace_photons


@wp.func
def hg(cos_t: float, g: float):
    den = 1.0 + g * g - 2.0 * g * cos_t
    return INV_4PI * (1.0 - g * g) / (den * wp.sqrt(den))


@wp.func
def trilinear_sq(vol: wp.array3d(dtype=float), gx: float, gy: float, gz: float):
    """``sum_c w_c^2 vol_c`` over the trilinear weights ``w_c``: the variance
    part of a trilinear mix of cell sums (``W2`` of a mixed lobe)."""
    nz = vol.shape[0]
    ny = vol.shape[1]
    nx = vol.shape[2]
    x0 = axis_lo(gx, nx)
    y0 = axis_lo(gy, ny)
    z0 = axis_lo(gz, nz)
    fx = axis_frac(gx, nx)
    fy = axis_frac(gy, ny)
    fz = axis_frac(gz, nz)
    x1 = wp.min(x0 + 1, nx - 1)
    y1 = wp.min(y0 + 1, ny - 1)
    z1 = wp.min(z0 + 1, nz - 1)
    ax = wp.vec2((1.0 - fx) * (1.0 - fx), fx * fx)
    ay = wp.vec2((1.0 - fy) * (1.0 - fy), fy * fy)
    az = wp.vec2((1.0 - fz) * (1.0 - fz), fz * fz)
    return (az[0] * (ay[0] * (ax[0] * vol[z0, y0, x0] + ax[1] * vol[z0, y0, x1])
                     + ay[1] * (ax[0] * vol[z0, y1, x0] + ax[1] * vol[z0, y1, x1]))
            + az[1] * (ay[0] * (ax[0] * vol[z1, y0, x0] + ax[1] * vol[z1, y0, x1])
                       + ay[1] * (ax[0] * vol[z1, y1, x0] + ax[1] * vol[z1, y1, x1])))


@wp.func
def lobe_phase(Dx: wp.vec3, W: float, W2x: float, g: float, to_eye: wp.vec3):
    """In-scattering towards ``to_eye`` of an HG lobe about the mean photon
    direction convolved with the HG phase of mean cosine ``g``."""
    n2 = wp.dot(Dx, Dx)
    den = W * W - W2x
    if den <= _SPREAD * W * W or n2 <= 0.0:
        return INV_4PI
    gl = wp.sqrt(wp.clamp((n2 - W2x) / den, 0.0, 1.0))
    geff = wp.clamp(g * gl, -0.999, 0.999)
    return hg(wp.dot(Dx, to_eye) / wp.sqrt(n2), geff)


@wp.func
def set_source(C: wp.array3d(dtype=wp.vec3), D: wp.array3d(dtype=wp.vec3),
               W2: wp.array3d(dtype=float), q: wp.vec3, mass: float, g: float, lobe: int,
               to_eye: wp.vec3):
    """One grid set's ``p_lobe C / M`` at grid coordinate ``q`` (mass > 0);
    ``lobe`` 2 (the exact eye phase): ``D / M``, the phase already in it."""
    if lobe == 2:
        return trilinear(D, q[0], q[1], q[2]) / mass
    Cx = trilinear(C, q[0], q[1], q[2]) / mass
    p = INV_4PI
    if lobe != 0:
        Dx = trilinear(D, q[0], q[1], q[2])
        W2x = trilinear_sq(W2, q[0], q[1], q[2])
        W = Cx[0] + Cx[1] + Cx[2]
        p = lobe_phase(Dx, W * mass, W2x, g, to_eye)
    return p * Cx


@wp.func
def block_is_empty(mg: MajorantGrid, x: wp.vec3):
    """Whether the majorant block holding ``x`` bounds the trilinear extinction
    by 0 (one read of the small block grid instead of eight of the volume)."""
    q = wp.cw_mul(x - mg.box_min, mg.inv_cell)
    i = wp.clamp(int(wp.floor(q[0])), 0, mg.dims[0] - 1)
    j = wp.clamp(int(wp.floor(q[1])), 0, mg.dims[1] - 1)
    k = wp.clamp(int(wp.floor(q[2])), 0, mg.dims[2] - 1)
    return mg.sigma_max[k, j, i] <= 0.0


@wp.kernel(enable_backward=False)
def eye_pass(m: MediumGrid, mg: MajorantGrid, cam: CameraParams, cg: CoarseGrid,
             C: wp.array3d(dtype=wp.vec3), D: wp.array3d(dtype=wp.vec3),
             W2: wp.array3d(dtype=float), sets: int, C_hi: wp.array3d(dtype=wp.vec3),
             D_hi: wp.array3d(dtype=wp.vec3), W2_hi: wp.array3d(dtype=float),
             M: wp.array3d(dtype=float), g: float, lobe: int,
             albedo_grid: int, step: float, out: wp.array2d(dtype=wp.vec3)):
    row, col = wp.tid()
    o, d = camera_ray(cam, row, col)
    t0, t1 = ray_box(o, d, m.box_min, m.box_max)
    L = wp.vec3(0.0, 0.0, 0.0)
    if t1 > t0:
        n = march_steps(t1 - t0, step)
        ds = (t1 - t0) / float(n)
        T = wp.vec3(1.0, 1.0, 1.0)
        for k in range(n):
            x = o + (t0 + (float(k) + 0.5) * ds) * d
            if block_is_empty(mg, x):      # sigma_t is 0 all over it: the step adds nothing
                continue
            sig = sample_sigma_t(m, x)
            tau = sig * ds * m.extinction
            if sig > 0.0:
                q = wp.cw_mul(x - cg.box_min, cg.inv_cell) - wp.vec3(0.5, 0.5, 0.5)
                mass = trilinear(M, q[0], q[1], q[2])
                if mass > 0.0:
                    S = set_source(C, D, W2, q, mass, g, lobe, -d)
                    if sets > 1:        # two lobes: the orders-3+ set's own
                        S = S + set_source(C_hi, D_hi, W2_hi, q, mass, g, lobe, -d)
                    albedo = m.albedo_const
                    if albedo_grid != 0:
                        albedo = sample_rgb(m, m.albedo, x)
                    for c in range(3):
                        if m.extinction[c] > 0.0:
                            L[c] += T[c] * one_minus_exp(tau[c]) * albedo[c] * S[c] \
                                / m.extinction[c]
                        else:       # no extinction in this channel: sources add unattenuated
                            L[c] += T[c] * sig * ds * albedo[c] * S[c]
            T = wp.vec3(T[0] * wp.exp(-tau[0]), T[1] * wp.exp(-tau[1]), T[2] * wp.exp(-tau[2]))
            if wp.max(wp.max(T[0], T[1]), T[2]) < 1.0e-7:
                break
    out[row, col] = L


def _coarse(medium: GridMedium, shape) -> CoarseGrid:
    cg = CoarseGrid()
    ext = np.subtract(medium.box_max, medium.box_min).astype(np.float64)
    cg.box_min = wp.vec3(*[float(v) for v in medium.box_min])
    cg.inv_cell = wp.vec3(*(np.array(shape[::-1]) / ext).tolist())
    cg.dims = wp.vec3i(int(shape[2]), int(shape[1]), int(shape[0]))
    return cg


def _view(scene: Scene) -> ViewPoint:
    eye, forward, ortho = view_point(scene)
    v = ViewPoint()
    v.eye, v.forward = wp.vec3(*eye.tolist()), wp.vec3(*forward.tolist())
    v.ortho = 1 if ortho else 0
    return v


def _source(scene: Scene, medium: GridMedium, w_l, n: int) -> Source:
    ls = light_source(medium, w_l)
    s = Source()
    s.centre, s.u, s.v, s.w_l = (wp.vec3(*np.asarray(a, np.float64).tolist())
                                 for a in (ls.centre, ls.u, ls.v, ls.w_l))
    s.half_u, s.half_v, s.reach = float(ls.half[0]), float(ls.half[1]), float(ls.reach)
    s.power = wp.vec3(*(np.asarray(scene.light.irradiance, np.float64) * ls.area / n).tolist())
    return s


def cell_masses(state, shape):
    """The cell masses of the photon grid ``shape``, kept in the resident state."""
    return state.part(("mass", tuple(shape)),
                      lambda: mass_grid_device(state.medium, state.grid().sigma_t, shape))


def trace_photons(scene: Scene, state, settings: PhotonSettings, n: int, seed: int,
                  lookups) -> PhotonGrids:
    """Stage 1: shoot ``n`` photons with ``seed`` through the resident medium
    ``state``; the grids stay on its device."""
    medium, dev = state.medium, state.device
    shape = grid_shape(medium, settings.grid, settings.lobes)
    w_l = check_light(scene)
    sets = [(wp.zeros(shape, dtype=wp.vec3, device=dev), wp.zeros(shape, dtype=wp.vec3, device=dev),
             wp.zeros(shape, dtype=float, device=dev)) for _ in range(settings.lobes)]
    m, mg, M = state.grid(), state.majorant(DEFAULT_BLOCK), cell_masses(state, shape)
    if w_l is not None and medium.sigma_t.size and float(medium.sigma_t_max) > 0.0:
        kernel = make_photon_kernel(not scene.medium.phase.is_isotropic,
                                    medium.albedo is not None, bool(scene.medium.chromatic_extinction),
                                    needs_regular(medium), pathtrace.MAX_REGISTERS,
                                    settings.exact)
        wp.launch(kernel, dim=n, device=dev, block_dim=pathtrace.BLOCK_DIM,
                  inputs=[m, mg,
                          phase_params(scene.medium.phase), _source(scene, medium, w_l, n),
                          _coarse(medium, shape), int(scene.render.max_depth), 3, int(seed),
                          *sets[0], int(len(sets) > 1), *sets[-1], _view(scene), lookups])
    return PhotonGrids(*sets[0], M, *(sets[1] if len(sets) > 1 else (None,) * 3))


def _lincomb(terms):
    """``sum w a`` of device arrays (through the host: a few coarse grids a
    frame of a moving light; one grid of weight 1 is itself)."""
    if len(terms) == 1 and terms[0][0] == 1.0:
        return terms[0][1]
    out = sum(w * a.numpy().astype(np.float64) for w, a in terms)
    a0 = terms[0][1]
    return wp.array(out.astype(np.float32), dtype=a0.dtype, device=a0.device)


def eye_image(scene: Scene, state, grids: PhotonGrids, settings: PhotonSettings) -> np.ndarray:
    """Stage 2: the multiply-scattered radiance along every eye ray, (H, W, 3)."""
    return eye_image_device(scene, state, grids, settings).fetch()


def eye_image_device(scene: Scene, state, grids: PhotonGrids,
                     settings: PhotonSettings) -> DeviceImage:
    """:func:`eye_image` left on the device."""
    medium, dev = state.medium, state.device
    H, W = scene.camera.height, scene.camera.width
    out = wp.zeros((H, W), dtype=wp.vec3, device=dev)
    shape = grid_shape(medium, settings.grid, grids.lobes)
    step = eye_step(medium, scene.render.slices)
    sets = grids.sets()
    wp.launch(eye_pass, dim=(H, W), device=dev,
              inputs=[state.grid(), state.majorant(DEFAULT_BLOCK),
                      camera_params(scene.camera), _coarse(medium, shape), *sets[0],
                      len(sets), *sets[-1], grids.M,
                      float(lobe_mean_cosine(scene.medium.phase)), settings.eye_mode,
                      int(medium.albedo is not None), step, out])
    return DeviceImage(out, (H, W))


def render_photon_grid(scene: Scene, medium: GridMedium, device: str, features: Features, *,
                       method: str = "photon_grid", trace=None, progress=False,
                       count_lookups: bool = False, state=None, **options) -> RenderResult:
    """``shadowed`` plus the photon grid's multiply-scattered light.

    Options: ``photons``, ``grid``, ``refresh``, ``lobe``, ``lobes``, ``eye_phase``, ``seed``
    (:class:`volgi.photon_grid.PhotonSettings`); ``count_lookups`` reports the
    photon pass's volume lookups in ``info["photon_lookups"]`` (0 when cached).
    """
    settings = PhotonSettings.from_options(scene, options)
    if options:
        raise MethodError(f"photon_grid: unknown options {sorted(options)} (expected photons, "
                          "grid, refresh, lobe, lobes, seed, count_lookups)")
    check_majorant_depth(scene, medium)
    state = resident_for(medium, device, state)
    t0 = time.perf_counter()
    lookups = wp.zeros(1, dtype=wp.int64, device=device)
    cache = state.light_state("photon_grid", GridCache)
    grids, how = cache.get(cache_key(scene, settings, device), light_key(scene, settings), settings,
                           lambda n, seed: trace_photons(scene, state, settings, n, seed, lookups),
                           _lincomb)
    wp.synchronize_device(device)
    t1 = time.perf_counter()
    single = render_half_angle_part(scene, medium, device,
                                    features & method_features("shadowed"), method="shadowed",
                                    trace=trace, state=state)
    t2 = time.perf_counter()
    img = single.device_image
    if features.indirect:
        img = img + eye_image_device(scene, state, grids, settings)
    img = img.check(method)      # one check of what the frame returns, its parts in it
    t3 = time.perf_counter()
    info = dict(single.info, method=method, photons=settings.photons, grid=settings.grid,
                grid_shape=grid_shape(medium, settings.grid, settings.lobes),
                refresh=settings.refresh, lobes=settings.lobes,
                photon_pass=how, photon_seconds=t1 - t0, eye_seconds=t3 - t2,
                seconds=time.perf_counter() - t0, lobe=settings.lobe,
                eye_phase=settings.eye_phase)
    if count_lookups:
        info["photon_lookups"] = int(lookups.numpy()[0])
    return RenderResult(None, features, trace=single.trace, info=info, fetch=img.fetch,
                        device_image=img)
