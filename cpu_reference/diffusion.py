"""``diffusion``: the multiply-scattered light by flux-limited diffusion
(Koerner, Portsmouth, Sadlo, Ertl, Eberhardt, CGF 33(2) 2014;
``docs/ALGORITHM.md`` section 4b), added to the slicer's exact single
scattering (``shadowed``).

The reference in NumPy float64 and ``scipy.sparse``. Stages, each with a twin
of the same name in ``gpu_warp/diffusion.py``:

1. :func:`coarse_medium`: extinction and albedo averaged onto the diffusion
   grid (:func:`volgi.diffusion_grid.diffusion_grid`).
2. :func:`sun_source`: the once-scattered sun light per cell, ``q0``, from the
   sun's transmittance by the ray march's shadow march
   (:func:`shadow_optical_depth`, twin of ``gpu_warp.raymarch.shadow_optical_depth``).
3. :func:`solve_diffusion`: ``-div(D grad phi) + sigma_a phi = q0 - div(3 D q1)``
   for the fluence ``phi`` of light scattered at least once, with Marshak
   vacuum boundaries, ``D`` from a flux limiter, lagged: each outer step
   assembles :func:`diffusion_operator` with ``D`` of the last ``phi``
   (:func:`diffusion_coefficient`) and solves it by Jacobi-preconditioned CG.
4. :func:`eye_march`: every eye ray marched through the medium; the eye sees
   ``sigma_s phi / (4 pi)`` (or its first-order anisotropic correction), the
   light scattered a second time and more. The single scattering comes from
   the slicer, so nothing is counted twice.
"""
from __future__ import annotations

import math
from typing import Optional

import array_api_compat.numpy as xpn
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from volgi.camera import camera_rays, march_steps, ray_box
from volgi.diffusion_grid import DiffusionGrid, chord_along, limiter, medium_grid, sub_samples
from volgi.features import Features
from volgi.medium import GridMedium
from volgi.results import RenderResult
from volgi.scene import Scene

from .backend import Backend
from .light_models import mean_cosine
from .resident import resident_of
from .sampling import sample_albedo, trilinear, world_to_grid
from .slicer import render_half_angle

#: sub-points per cell and axis: for the coefficients, for the source's shadow marches
COEFF_SUB, SOURCE_SUB = 4, 1
#: CG stops at this relative residual; the lagged D at this relative change of phi
CG_RTOL, OUTER_TOL, MAX_OUTER = 1e-6, 1e-3, 40
INV_4PI = 1.0 / (4.0 * math.pi)


def _sample(medium: GridMedium, pts: np.ndarray):
    """Achromatic ``sigma_t`` ``(M,)`` and albedo ``(M, 3)`` at world points ``(M, 3)``."""
    vox = medium.voxel_size
    g = world_to_grid(pts[:, 0], pts[:, 1], pts[:, 2], medium.box_min, vox)
    sig = trilinear(xpn, medium.sigma_t.reshape(-1).astype(np.float64), medium.sigma_t.shape, *g)
    alb = medium.albedo.reshape(-1, 3).astype(np.float64) if medium.albedo is not None else None
    a = sample_albedo(xpn, alb, np.asarray(medium.albedo_const, np.float64),
                      medium.sigma_t.shape, g)
    return sig, np.broadcast_to(a, (pts.shape[0], 3))


def _sub_points(grid: DiffusionGrid, s) -> np.ndarray:
    """``(cells, S, 3)`` world points, ``s = (sx, sy, sz)`` per cell on a regular lattice."""
    c = grid.centres().reshape(-1, 3)
    offs = [((np.arange(n) + 0.5) / n - 0.5) * h for n, h in zip(s, grid.h)]
    oz, oy, ox = np.meshgrid(offs[2], offs[1], offs[0], indexing="ij")
    o = np.stack([ox, oy, oz], axis=-1).reshape(-1, 3)
    return c[:, None, :] + o[None, :, :]


def coarse_medium(grid: DiffusionGrid, medium: GridMedium):
    """Per cell, ``(3, nz, ny, nx)`` each: extinction per channel (the mean of
    ``COEFF_SUB^3`` sub-points at most) and albedo (scattering over extinction)."""
    pts = _sub_points(grid, sub_samples(medium.shape_xyz, grid, COEFF_SUB))
    n, S, _ = pts.shape
    sig, alb = _sample(medium, pts.reshape(-1, 3))
    ext = np.asarray(medium.extinction, np.float64)
    sig_c = sig.reshape(n, S).mean(axis=1)[:, None] * ext                      # (cells, 3)
    sca_c = (sig[:, None] * alb).reshape(n, S, 3).mean(axis=1) * ext
    albedo = np.where(sig_c > 0, sca_c / np.where(sig_c > 0, sig_c, 1.0), 0.0)
    shape = (3,) + grid.shape
    return sig_c.T.reshape(shape), np.clip(albedo, 0.0, 1.0).T.reshape(shape)


def shadow_optical_depth(medium: GridMedium, x: np.ndarray, to_light: np.ndarray,
                         step: float) -> np.ndarray:
    """Achromatic optical depth from points ``x`` ``(M, 3)`` to the box along
    ``to_light``: a midpoint march of :func:`volgi.camera.march_steps` equal steps (the
    ray march's shadow march)."""
    d = np.broadcast_to(to_light, x.shape)
    t0, t1 = ray_box(x, d, medium.box_min, medium.box_max)
    hit = t1 > t0
    length = np.where(hit, t1 - t0, 0.0)
    n = march_steps(length, step)
    ds = length / n
    tau = np.zeros(x.shape[0])
    for i in range(int(n.max()) if x.shape[0] else 0):
        on = hit & (i < n)
        if not on.any():
            break
        p = x[on] + (t0[on] + (i + 0.5) * ds[on])[:, None] * to_light
        tau[on] += _sample(medium, p)[0]
    return tau * ds


def sun_source(grid: DiffusionGrid, medium: GridMedium, scene: Scene, step: float):
    """``q0`` ``(3, nz, ny, nx)``: sun light scattered once per unit volume, for
    unit irradiance. A sub-point ``x`` stands for a stratum of chord ``c``
    along the light (:func:`volgi.diffusion_grid.chord_along`); it scatters
    ``albedo T(x - c/2 w_l) (1 - exp(-sigma_t c)) / c``, so strata in a row
    along the light telescope to ``albedo (1 - T)`` for any thickness."""
    w_l = np.asarray(scene.light.direction, np.float64)
    s = sub_samples(medium.shape_xyz, grid, SOURCE_SUB)
    h_sub = tuple(h / k for h, k in zip(grid.h, s))
    c = chord_along(h_sub, w_l)
    pts = _sub_points(grid, s)
    n, S, _ = pts.shape
    flat = pts.reshape(-1, 3)
    tau_front = shadow_optical_depth(medium, flat - 0.5 * c * w_l, -w_l, step)
    sig, alb = _sample(medium, flat)
    ext = np.asarray(medium.extinction, np.float64)
    q = stratum_source(sig[:, None] * ext, alb, tau_front[:, None] * ext, c)
    return q.reshape(n, S, 3).mean(axis=1).T.reshape((3,) + grid.shape)


def stratum_source(sigma_t: np.ndarray, albedo: np.ndarray, tau_front: np.ndarray,
                   chord: float) -> np.ndarray:
    """Sun light scattered once per unit volume in a stratum of chord ``chord``
    along the light, ``(M, 3)``: ``albedo T_front (1 - exp(-sigma_t chord)) /
    chord`` (``expm1``: no cancellation in a thin or clear stratum)."""
    return albedo * np.exp(-tau_front) * -np.expm1(-sigma_t * chord) / chord


def _gradient(phi: np.ndarray, h) -> list:
    """Cell-centred ``d phi / d(x, y, z)``: central differences, one-sided at the
    border, 0 along an axis of one cell."""
    out = []
    for a, ax in enumerate((2, 1, 0)):
        n = phi.shape[ax]
        if n == 1:
            out.append(np.zeros_like(phi))
            continue
        idx = np.arange(n)
        hi, lo = np.minimum(idx + 1, n - 1), np.maximum(idx - 1, 0)
        diff = np.take(phi, hi, axis=ax) - np.take(phi, lo, axis=ax)
        span = ((hi - lo) * h[a]).reshape([-1 if k == ax else 1 for k in range(3)])
        out.append(diff / span)
    return out


def diffusion_coefficient(grid: DiffusionGrid, phi: Optional[np.ndarray], sig_tr: np.ndarray,
                          name: str) -> np.ndarray:
    """``D = lambda(R) / sigma`` per cell, ``R = |grad phi| / (sigma phi)``,
    ``sigma`` the reduced extinction, at least ``1 / L`` (no free path in the
    box is longer than its diagonal); ``phi`` None: ``R = 0`` (classic)."""
    sig = np.maximum(sig_tr, 1.0 / grid.L)
    if phi is None:
        R = np.zeros_like(sig)
    else:
        gx, gy, gz = _gradient(phi, grid.h)
        grad = np.sqrt(gx * gx + gy * gy + gz * gz)
        R = grad / (sig * np.maximum(phi, 1e-30))
    return limiter(name, R) / sig


def diffusion_operator(grid: DiffusionGrid, D: np.ndarray, sig_a: np.ndarray, q0: np.ndarray,
                       q1n: tuple):
    """The finite-volume system ``A phi = b`` of one channel (per unit volume).

    Interior face between cells ``i`` and ``j``: outward flux ``-D_f (phi_j -
    phi_i) / h + F_f`` with ``D_f`` the mean of the two cells' and the source's
    first moment ``F_f = 3 D_f q1_f . n``. Boundary face (Marshak vacuum: no
    light comes in, so the net outward flux is ``phi_b / 2``): with ``a = 2 D /
    h``, the face fluence is ``phi_b = (a phi_i + F) / (a + 1/2)`` and the flux
    out ``(a phi_i + F) / (2 a + 1)``. ``q1n``: ``(x, y, z)`` components of ``q1``
    per cell."""
    shape, N = D.shape, D.size
    idx = np.arange(N).reshape(shape)
    diag = sig_a.astype(np.float64).copy()
    b = q0.astype(np.float64).copy()
    rows, cols, vals = [], [], []
    for a, ax in enumerate((2, 1, 0)):
        h = grid.h[a]
        lo, hi = [slice(None)] * 3, [slice(None)] * 3
        lo[ax], hi[ax] = slice(None, -1), slice(1, None)
        lo, hi = tuple(lo), tuple(hi)
        Df = 0.5 * (D[lo] + D[hi])
        c = Df / (h * h)
        F = 3.0 * Df * 0.5 * (q1n[a][lo] + q1n[a][hi]) / h     # flux from lo into hi
        diag[lo] += c
        diag[hi] += c
        b[lo] -= F
        b[hi] += F
        rows += [idx[lo].ravel(), idx[hi].ravel()]
        cols += [idx[hi].ravel(), idx[lo].ravel()]
        vals += [-c.ravel(), -c.ravel()]
        for side, sign in ((0, -1.0), (shape[ax] - 1, 1.0)):
            sl = [slice(None)] * 3
            sl[ax] = slice(side, side + 1)
            sl = tuple(sl)
            ab = 2.0 * D[sl] / h
            den = (2.0 * ab + 1.0) * h
            diag[sl] += ab / den
            b[sl] -= 3.0 * D[sl] * sign * q1n[a][sl] / den
    rows.append(idx.ravel())
    cols.append(idx.ravel())
    vals.append(diag.ravel())
    A = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(N, N))
    return A, b.ravel()


def cg_tolerance(change: float) -> float:
    """Relative residual each outer step's CG stops at: :data:`CG_RTOL`, or a
    tenth of the last outer change if that is larger (the lagged ``D`` is no
    better than that change, so solving past it is wasted; Eisenstat-Walker)."""
    return max(CG_RTOL, min(1e-2, 0.1 * change))


def _cg(A, b, x0, rtol: float = CG_RTOL):
    """Jacobi-preconditioned CG to relative residual ``rtol``; returns
    ``(x, iterations, relative residual)``."""
    bn = float(np.linalg.norm(b))
    if bn == 0.0:
        return np.zeros_like(b), 0, 0.0
    M = sp.diags(1.0 / A.diagonal())
    count = [0]
    x, _ = spla.cg(A, b, x0=x0, rtol=rtol, atol=0.0, M=M, maxiter=20 * b.size,
                   callback=lambda _: count.__setitem__(0, count[0] + 1))
    return x, count[0], float(np.linalg.norm(b - A @ x) / bn)


def solve_diffusion(grid: DiffusionGrid, sig_t: np.ndarray, albedo: np.ndarray, q0: np.ndarray,
                    g: float, w_l, name: str = "levermore_pomraning", first_moment: bool = True):
    """The fluence ``phi`` ``(3, nz, ny, nx)`` of light scattered at least once,
    for unit irradiance, its flux ``E = -D grad phi + 3 D q1`` ``(3, 3, ...)``
    (channel, component) and an ``info`` dict (outer steps, CG iterations,
    the last relative change and residual).

    Reduced coefficients (similarity relation): ``sigma_tr = sigma_a + sigma_s
    (1 - g)``. The once-scattered light has the phase function's first moment
    ``q1 = g q0 w_l`` (``first_moment``), which pushes it along the light."""
    sig_s = sig_t * albedo
    sig_a = sig_t - sig_s
    sig_tr = sig_a + sig_s * (1.0 - g)
    w = np.asarray(w_l, np.float64) * (g if first_moment else 0.0)
    phi = np.zeros_like(q0)
    flux = np.zeros((3,) + q0.shape)
    info = {"outer": [], "cg_iterations": [], "change": [], "residual": [],
            "D": [None] * 3}
    done = {}
    for c in range(3):
        key = (sig_t[c].tobytes(), albedo[c].tobytes(), q0[c].tobytes())
        if key in done:                       # grey media solve once
            phi[c], flux[:, c] = phi[done[key]], flux[:, done[key]]
            continue
        done[key] = c
        phi[c], flux[:, c], ch = _solve_channel(grid, sig_tr[c], sig_a[c], q0[c],
                                                tuple(q0[c] * wk for wk in w), name)
        for k in ("outer", "cg_iterations", "change", "residual"):
            info[k].append(ch[k])
        info["D"][c] = ch["D"]
    for c, first in enumerate(_first_alike(done, sig_t, albedo, q0)):
        info["D"][c] = info["D"][first]
    return phi, flux, info


def _first_alike(done: dict, sig_t, albedo, q0) -> list:
    """For each channel the channel it was solved as (grey media solve once)."""
    return [done[(sig_t[c].tobytes(), albedo[c].tobytes(), q0[c].tobytes())] for c in range(3)]


def boundary_outflow(grid: DiffusionGrid, D: np.ndarray, phi: np.ndarray, q1n: tuple) -> dict:
    """Power leaving through each of the box's six faces (``"-x"`` ... ``"+z"``),
    for one channel: the Marshak flux ``(a phi_i + F) / (2 a + 1)`` of
    :func:`diffusion_operator` times the face areas."""
    out = {}
    for a, ax in enumerate((2, 1, 0)):
        area = float(np.prod([grid.h[b] for b in range(3) if b != a]))
        for side, sign, tag in ((0, -1.0, "-"), (phi.shape[ax] - 1, 1.0, "+")):
            sl = [slice(None)] * 3
            sl[ax] = slice(side, side + 1)
            sl = tuple(sl)
            ab = 2.0 * D[sl] / grid.h[a]
            flux = (ab * phi[sl] + 3.0 * D[sl] * sign * q1n[a][sl]) / (2.0 * ab + 1.0)
            out[tag + "xyz"[a]] = float(flux.sum() * area)
    return out


def _solve_channel(grid, sig_tr, sig_a, q0, q1n, name):
    """One channel's lagged-D iteration (:func:`solve_diffusion`)."""
    phi, its, change, res = None, 0, math.inf, 0.0
    x = np.zeros(q0.size)
    outer = 0
    for outer in range(1, MAX_OUTER + 1):
        D = diffusion_coefficient(grid, phi, sig_tr, name)
        A, b = diffusion_operator(grid, D, sig_a, q0, q1n)
        x, k, res = _cg(A, b, x, CG_RTOL if name == "none" else cg_tolerance(change))
        its += k
        new = np.maximum(x.reshape(q0.shape), 0.0)    # the first moment can undershoot
        norm = float(np.linalg.norm(new))
        change = 0.0 if phi is None and name == "none" else (
            float(np.linalg.norm(new - phi) / norm) if phi is not None and norm > 0 else math.inf)
        phi = new
        if name == "none" or change < OUTER_TOL or norm == 0.0:
            break
    return phi, flux(grid, phi, D, q1n), {"outer": outer, "cg_iterations": its, "change": change, "residual": res,
                       "D": D}


def flux(grid: DiffusionGrid, phi: np.ndarray, D: np.ndarray, q1n: tuple) -> np.ndarray:
    """``E = -D grad phi + 3 D q1`` ``(3, ...)`` (x, y, z) of one channel, with
    the ``D`` of the last solve: the one whose balance that solve holds."""
    return np.stack([-D * gk + 3.0 * D * qk for gk, qk in zip(_gradient(phi, grid.h), q1n)])


def eye_march(scene: Scene, medium: GridMedium, grid: DiffusionGrid, phi: np.ndarray,
              flux: np.ndarray, g: float, eye: str = "p1", step: Optional[float] = None):
    """``(H, W, 3)`` radiance of the multiply-scattered light: each eye ray
    marched in midpoint strata of ``step`` (default the smallest voxel side),
    stratum ``T_eye (1 - exp(-sigma_t ds)) albedo E S``, with ``S = phi /
    (4 pi)`` (``isotropic``) or ``max(phi + 3 g E . w, 0) / (4 pi)`` (``p1``:
    the phase function's first moment applied to the P1 radiance ``(phi + 3 E
    . w) / (4 pi)`` travelling towards the eye, ``w = -d``)."""
    o, d = camera_rays(scene.camera)
    H, W = o.shape[:2]
    o, d = o.reshape(-1, 3), d.reshape(-1, 3)
    t0, t1 = ray_box(o, d, medium.box_min, medium.box_max)
    hit = t1 > t0
    step = float(min(medium.voxel_size)) if step is None else step
    length = np.where(hit, t1 - t0, 0.0)
    n = march_steps(length, step)
    ds = length / n
    ext = np.asarray(medium.extinction, np.float64)
    E = np.asarray(scene.light.irradiance, np.float64)
    phi_f = phi.reshape(3, -1).T                                         # (V, 3)
    flux_f = [flux[k].reshape(3, -1).T for k in range(3)]                # (x, y, z) of (V, 3)
    L = np.zeros((o.shape[0], 3))
    T = np.ones((o.shape[0], 3))
    for i in range(int(n.max()) if hit.any() else 0):
        on = np.nonzero(hit & (i < n))[0]
        x = o[on] + (t0[on] + (i + 0.5) * ds[on])[:, None] * d[on]
        sig, alb = _sample(medium, x)
        tau = sig[:, None] * ext * ds[on][:, None]
        gc = world_to_grid(x[:, 0], x[:, 1], x[:, 2], grid.box_min, grid.h)
        S = trilinear(xpn, phi_f, grid.shape, *gc, channels=3)
        if eye == "p1":
            Ew = sum(-d[on][:, k:k + 1] * trilinear(xpn, flux_f[k], grid.shape, *gc, channels=3)
                     for k in range(3))
            S = np.maximum(S + 3.0 * g * Ew, 0.0)
        L[on] += T[on] * -np.expm1(-tau) * alb * E * S * INV_4PI
        T[on] *= np.exp(-tau)
    return L.reshape(H, W, 3)


def multiple_scattering(scene: Scene, medium: GridMedium, eye: str = "p1",
                        first_moment: bool = True, limiter_name: Optional[str] = None,
                        n: Optional[int] = None):
    """Every stage after the slicer: ``(image, stages)`` with the multiply
    scattered radiance ``(H, W, 3)`` and each stage's output."""
    n = int(n or scene.render.diffusion_grid)
    name = limiter_name or scene.render.flux_limiter
    g = mean_cosine(scene.medium.phase)
    state = resident_of(medium)
    solve = lambda: _solve(scene, medium, n, name, g, first_moment)  # noqa: E731
    if state is None:
        stages = solve()
    else:       # the fluence is per unit irradiance: a new irradiance reuses it
        key = (tuple(scene.light.direction), repr(scene.medium.phase), n, name,
               bool(first_moment))
        solves = state.light_state("diffusion", dict)
        stages = solves.get(key)
        if stages is None:
            stages = solves[key] = solve()
    img = eye_march(scene, medium, stages["grid"], stages["fluence"], stages["flux"], g, eye)
    return img, stages


def _solve(scene: Scene, medium: GridMedium, n: int, name: str, g: float,
           first_moment: bool) -> dict:
    """Stages 1-3: the coarse medium (kept in a resident medium's state), the
    sun's source and the solve."""
    grid = medium_grid(medium, n)
    state = resident_of(medium)
    coarse = lambda: coarse_medium(grid, medium)  # noqa: E731
    sig_t, albedo = coarse() if state is None else state.part(("coarse", n), coarse)
    q0 = sun_source(grid, medium, scene, float(min(medium.voxel_size)))
    phi, flux, info = solve_diffusion(grid, sig_t, albedo, q0, g, scene.light.direction,
                                      name, first_moment)
    return {"grid": grid, "sigma_t": sig_t, "albedo": albedo, "source": q0,
            "fluence": phi, "flux": flux, "info": info}


def render_diffusion(scene: Scene, medium: GridMedium, B: Backend, features: Features, *,
                     method: str, trace=None, progress: bool = False, **options) -> RenderResult:
    """The ``cpu`` entry of ``diffusion`` (the signature of
    :func:`cpu_reference.slicer.render_half_angle`): ``shadowed`` by half-angle
    slicing plus :func:`multiple_scattering`; a trace adds the stages
    ``diffusion_source`` and ``diffusion_fluence``, one grid each."""
    single = Features(**{**features.as_dict(), "indirect": False})
    res = render_half_angle(scene, medium, B, single, method="shadowed", trace=trace,
                            progress=progress and "diffusion: shadowed slices", **options)
    if not features.indirect:
        return res
    ms, stages = multiple_scattering(scene, medium)
    tr = res.trace
    if tr is not None:
        tr["diffusion_source"] = [stages["source"].astype(np.float32)]
        tr["diffusion_fluence"] = [stages["fluence"].astype(np.float32)]
    info = {k: v for k, v in stages["info"].items() if k != "D"}
    return RenderResult((res.image + ms).astype(np.float32), features, trace=tr,
                        info={**res.info, "diffusion": {**info, "grid": stages["grid"].shape}})
