"""The path tracer's majorants bound the extinction they stand for.

Delta and ratio tracking are unbiased only where the majorant is at least the
extinction at every point the walk can reach (``gpu_warp/majorant.py``, module
docstring). A majorant that falls below it anywhere biases the ground truth
with no sign in its standard errors, so these tests check the invariant
itself, on media built to break it:

- ``majorant_grid``, both twins (the NumPy reduction in
  :mod:`cpu_reference.majorant`, Warp's ``majorant_grid_kernel`` on every
  device), is at least the trilinearly interpolated extinction at every point
  of its block (closed blocks: boundary points count in both). Expected
  values: the interpolation of an independent library
  (``scipy.ndimage.map_coordinates``, ``order=1``, ``mode="nearest"``: the
  spec's cell-centred, border-clamped trilinear, ``docs/ALGORITHM.md``
  section 2) on a lattice a quarter voxel apart. Trilinear extinction is
  multilinear inside each cell of the centre lattice, so its supremum over a
  block is reached at a corner of a cell clipped to the block: points on
  half-voxel planes or block faces, all of them on the lattice, so the check
  is exact, not statistical. The grid also equals the docstring's definition,
  the maximum over the block dilated by one voxel, computed here by loops.
- Regular tracking's per-cell reads (:func:`gpu_warp.regular_tracking.segment_samples`)
  are the trilinear extinction at the segment's points and inside the bound
  of the one cell's eight corners; the regular walk's optical depth equals a
  converged quadrature (scipy's trilinear, the trapezoid rule on 8,001 points
  a chord).
- :func:`gpu_warp.majorant.track`, in every majorant mode: the mean ratio-
  tracking transmittance is ``exp(-tau)`` of that quadrature within 5 standard
  errors, and delta tracking's collision distances follow ``1 - exp(-tau(t))``
  within the DKW band.
- ``pathtrace`` on those media: :mod:`tests.test_pathtrace_stress`.

Checked against planted bugs, the one of issue 27 first (the one-voxel dilation
dropped): ``python -m tests.mutate majorant tracking`` plants them one at a
time and lists any these tests let through (none, 2026-12-24). With the NumPy
twin's dilation dropped its invariant tests fail; with the device twin's, the
invariant, tracker and path-tracer tests all fail.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import ndimage

from cpu_reference.majorant import majorant_grid as numpy_majorant_grid
from gpu_warp.majorant import majorant_grid as device_majorant_grid
from tests.devices import DEVICES, NO_CUDA

#: the twins: the NumPy reduction and the Warp one (``majorant_grid_kernel``) on every device
IMPLS = {"numpy": numpy_majorant_grid,
         "warp-cpu": lambda sigma, block: device_majorant_grid(sigma, block, "cpu"),
         "warp-cuda": lambda sigma, block: device_majorant_grid(sigma, block, "cuda:0")}
IMPL_PARAMS = ["numpy", "warp-cpu", pytest.param("warp-cuda", marks=NO_CUDA)]

BLOCK = 8
RNG = np.random.default_rng(27)


# --------------------------------------------------------------------------- media


def _step(shape, axis, at, value=5.0, reverse=False):
    s = np.zeros(shape, np.float32)
    idx = [slice(None)] * 3
    idx[axis] = slice(None, at) if reverse else slice(at, None)
    s[tuple(idx)] = value
    return s


def _sheet(shape, axis, at, value=7.0):
    s = np.zeros(shape, np.float32)
    idx = [slice(None)] * 3
    idx[axis] = at
    s[tuple(idx)] = value
    return s


def _hot(shape, zyx, value=9.0):
    s = np.zeros(shape, np.float32)
    s[zyx] = value
    return s


def _checker(shape, block, dense=6.0):
    z, y, x = np.indices(shape)
    return np.where(((z // block) + (y // block) + (x // block)) % 2 == 0, dense,
                    0.0).astype(np.float32)


def _blob(n=16):
    z, y, x = np.meshgrid(*(np.linspace(-1, 1, n),) * 3, indexing="ij")
    return np.exp(-(x * x + y * y + z * z) / 0.1).astype(np.float32)


SHAPE = (10, 12, 16)       # (z, y, x): two blocks along x, one partial block along z and y
MEDIA = {
    **{f"step_{'zyx'[a]}": _step((16, 16, 16), a, BLOCK) for a in range(3)},
    "step_x_reversed": _step(SHAPE, 2, BLOCK, reverse=True),
    "step_x_before_boundary": _step(SHAPE, 2, BLOCK - 1),
    "sheet_last_voxel_of_block": _sheet(SHAPE, 2, BLOCK - 1),
    "sheet_first_voxel_of_block": _sheet(SHAPE, 2, BLOCK),
    "sheet_y_box_face": _sheet(SHAPE, 1, 0),
    "hot_block_corner": _hot((16, 16, 16), (BLOCK, BLOCK, BLOCK)),
    "hot_block_corner_before": _hot((16, 16, 16), (BLOCK - 1, BLOCK - 1, BLOCK - 1)),
    "hot_interior": _hot(SHAPE, (3, 4, 5)),
    "hot_box_corner": _hot(SHAPE, (9, 11, 15)),
    "checkerboard": _checker((16, 16, 16), BLOCK),
    "blob": _blob(),
    "lognormal_noise": RNG.lognormal(0.0, 2.0, (9, 13, 11)).astype(np.float32),
}


# --------------------------------------------------------------------------- references


def _lattice_values(sigma, sub=4):
    """Trilinear extinction on a lattice ``1/sub`` voxel apart covering the box,
    ``(sub nz + 1, sub ny + 1, sub nx + 1)``; point ``i`` on an axis is at
    ``i / sub`` voxels from the box's face (scipy, border-clamped)."""
    axes = [np.arange(sub * n + 1) / sub - 0.5 for n in sigma.shape]   # cell-centred coords
    g = np.meshgrid(*axes, indexing="ij")
    return ndimage.map_coordinates(sigma.astype(np.float64), g, order=1, mode="nearest")


def _block_sup(values, shape, block, sub=4):
    """Maximum of the lattice ``values`` over each closed block ``(bz, by, bx)``."""
    nb = [-(-n // block) for n in shape]
    out = np.zeros(nb)
    for k in np.ndindex(*nb):
        sl = tuple(slice(sub * block * k[a], min(sub * block * (k[a] + 1), sub * shape[a]) + 1)
                   for a in range(3))
        out[k] = values[sl].max()
    return out


def _dilated_block_max(sigma, block):
    """The docstring's definition, by loops: the maximum of ``sigma`` over each
    block's voxels widened by one voxel on every side (clipped to the grid)."""
    nb = [-(-n // block) for n in sigma.shape]
    out = np.zeros(nb, np.float32)
    for k in np.ndindex(*nb):
        sl = tuple(slice(max(block * k[a] - 1, 0), min(block * (k[a] + 1) + 1, sigma.shape[a]))
                   for a in range(3))
        out[k] = sigma[sl].max()
    return out


# --------------------------------------------------------------------------- the NumPy reduction


@pytest.mark.parametrize("impl", IMPL_PARAMS)
@pytest.mark.parametrize("block", [1, 3, BLOCK])
@pytest.mark.parametrize("name", list(MEDIA))
def test_majorant_bounds_interpolated_extinction(name, block, impl):
    """``majorant >= sup`` of the trilinear extinction over each closed block
    (scipy's interpolation on a quarter-voxel lattice: exact, see the module
    docstring), and equal to the one-voxel-dilated block maximum."""
    sigma = MEDIA[name]
    maj = IMPLS[impl](sigma, block)
    sup = _block_sup(_lattice_values(sigma), sigma.shape, block)
    assert maj.shape == sup.shape and maj.dtype == np.float32
    short = sup - maj.astype(np.float64)
    assert short.max() <= 1e-6 * max(sup.max(), 1e-30), (
        f"{name}: block {np.unravel_index(short.argmax(), short.shape)} majorant "
        f"{maj.flat[short.argmax()]:.4g} below the extinction {sup.flat[short.argmax()]:.4g}")
    np.testing.assert_array_equal(maj, _dilated_block_max(sigma, block))


@pytest.mark.parametrize("impl", IMPL_PARAMS)
@pytest.mark.parametrize("name", ["blob", "hot_interior", "step_x_before_boundary"])
def test_majorant_bounds_random_points(name, impl):
    """The same bound at 20,000 uniform random points (not on any lattice):
    each point checked against its own block's majorant."""
    sigma = MEDIA[name]
    maj = IMPLS[impl](sigma, BLOCK)
    n = 20000
    u = RNG.uniform(0.0, 1.0, (3, n)) * np.array(sigma.shape, float)[:, None]   # voxel units
    vals = ndimage.map_coordinates(sigma.astype(np.float64), u - 0.5, order=1, mode="nearest")
    k = np.minimum((u // BLOCK).astype(int), (np.array(maj.shape) - 1)[:, None])
    assert np.all(maj[k[0], k[1], k[2]] >= vals * (1 - 1e-6))


@pytest.mark.parametrize("impl", IMPL_PARAMS)
@pytest.mark.parametrize("extinction", [(1.0, 2.5, 0.3), (0.0, 1.0, 40.0)])
@pytest.mark.parametrize("name", ["step_x", "sheet_first_voxel_of_block", "hot_block_corner"])
def test_majorant_bounds_chromatic_extinction(name, extinction, impl):
    """Channel ``c`` tracks ``extinction[c] x sigma_t`` against
    ``extinction[c] x majorant`` (``track``'s ``scale``): the bound holds per
    channel on the channel's own interpolated extinction."""
    sigma = MEDIA[name]
    maj = IMPLS[impl](sigma, BLOCK).astype(np.float64)
    for e in extinction:
        sup = _block_sup(_lattice_values(e * sigma.astype(np.float64)), sigma.shape, BLOCK)
        assert np.all(e * maj >= sup * (1 - 1e-6))


@pytest.mark.parametrize("impl", IMPL_PARAMS)
def test_majorant_one_block_is_global_max(impl):
    """``block`` at least the largest side: one block, the densest voxel
    (the global majorant of ``majorant="global"``)."""
    for sigma in MEDIA.values():
        maj = IMPLS[impl](sigma, max(sigma.shape))
        assert maj.shape == (1, 1, 1) and maj[0, 0, 0] == sigma.max()


@pytest.mark.parametrize("impl", IMPL_PARAMS)
def test_majorant_empty_and_zero(impl):
    """No voxels: one zero block; an all-zero medium: every block zero (empty
    blocks cost nothing); one voxel: itself."""
    majorant_grid = IMPLS[impl]
    assert majorant_grid(np.zeros((0, 4, 4), np.float32), BLOCK).tolist() == [[[0.0]]]
    z = majorant_grid(np.zeros((9, 17, 3), np.float32), 4)
    assert z.shape == (3, 5, 1) and not z.any()
    assert majorant_grid(np.full((1, 1, 1), 2.5, np.float32), BLOCK).tolist() == [[[2.5]]]


@pytest.mark.parametrize("impl", IMPL_PARAMS)
def test_majorant_leaves_far_blocks_empty(impl):
    """The dilation is one voxel, not more: on the step at x = 8 (block 8), the
    blocks two away from it stay zero and the walk skips them; block size 4
    puts the step's neighbour block ``x in [4, 8)`` at the dense value (its
    last voxel's footprint reaches voxel 8) and ``x in [0, 4)`` at zero."""
    maj = IMPLS[impl](MEDIA["step_x"], 4)           # (4, 4, 4) blocks
    assert np.all(maj[..., 0] == 0.0) and np.all(maj[..., 1:] == 5.0)


# --------------------------------------------------------------------------- the tracker on Warp

from gpu_warp.device import init_warp  # noqa: E402
from gpu_warp.majorant import MajorantGrid, track, upload_majorant  # noqa: E402
from gpu_warp.medium_grid import MediumGrid, sample_sigma_t, upload_medium  # noqa: E402
from gpu_warp.pathtrace import MAJORANT_MODES  # noqa: E402
from gpu_warp.rays import ray_box  # noqa: E402
from gpu_warp.regular_tracking import regular_walk, segment_samples  # noqa: E402
from volgi.camera import ray_box as np_ray_box  # noqa: E402
from volgi.medium import GridMedium  # noqa: E402

wp = init_warp()
BOX = ((-1.0, -1.0, -1.0), (1.0, 1.0, 1.0))


@wp.kernel
def _track_kernel(m: MediumGrid, g: MajorantGrid, o: wp.array(dtype=wp.vec3),
                  d: wp.array(dtype=wp.vec3), scale: float, ratio: int, seed: int,
                  hit: wp.array2d(dtype=float), t_out: wp.array2d(dtype=float),
                  T_out: wp.array2d(dtype=float)):
    r, k = wp.tid()
    state = wp.rand_init(seed, r * t_out.shape[1] + k)
    s0, s1 = ray_box(o[r], d[r], m.box_min, m.box_max)
    h, t, T, state, _n = track(m, g, o[r], d[r], s0, s1, scale, state, ratio)
    hit[r, k] = float(h)
    t_out[r, k] = t
    T_out[r, k] = T


@wp.kernel
def _regular_kernel(m: MediumGrid, o: wp.array(dtype=wp.vec3), d: wp.array(dtype=wp.vec3),
                    scale: float, T_out: wp.array(dtype=float)):
    r = wp.tid()
    state = wp.rand_init(1, r)
    s0, s1 = ray_box(o[r], d[r], m.box_min, m.box_max)
    _s, _t, T, state, _n = regular_walk(m, o[r], d[r], s0, s1, scale, 1, 1.0, 0.0, state)
    T_out[r] = T


@wp.kernel
def _segment_kernel(m: MediumGrid, o: wp.array(dtype=wp.vec3), d: wp.array(dtype=wp.vec3),
                    tb: wp.array(dtype=float), f_out: wp.array2d(dtype=float),
                    ref_out: wp.array2d(dtype=float)):
    r = wp.tid()
    f = segment_samples(m, o[r], d[r], 0.0, tb[r])
    for k in range(4):
        f_out[r, k] = f[k]
        ref_out[r, k] = sample_sigma_t(m, o[r] + (float(k) / 3.0) * tb[r] * d[r])


def _medium(sigma):
    return GridMedium(sigma_t=np.ascontiguousarray(sigma, np.float32), box_min=BOX[0],
                      box_max=BOX[1], albedo_const=(0.0, 0.0, 0.0))


def _to_world(medium, u_xyz):
    """Voxel coordinates ``(x, y, z)`` (0 at ``box_min``) to world."""
    return np.asarray(medium.box_min) + np.asarray(u_xyz, float) * np.asarray(medium.voxel_size)


def _optical_depth(medium, o, d, t_lim, n=8001):
    """``int sigma_t(o + t d) dt`` over each ray's chord ``t_lim = (t_near,
    t_far)`` of the box, cumulative on ``n`` points: ``(t, tau(t))``, each
    ``(R, n)``, with scipy's trilinear (``mode="nearest"``) and the composite
    trapezoid rule on points 1/8000 of the chord apart (inside the chord the
    integrand is continuous and piecewise cubic: halving the spacing moves the
    depths by under 1e-6 here)."""
    s = np.linspace(0.0, 1.0, n)
    t_lo, t_hi = t_lim
    t = t_lo[:, None] + s[None, :] * (t_hi - t_lo)[:, None]             # (R, n)
    p = o[:, None, :] + t[..., None] * d[:, None, :]                    # (R, n, 3) world
    u = (p - np.asarray(medium.box_min)) / np.asarray(medium.voxel_size)   # voxel (x, y, z)
    coords = np.stack([u[..., 2], u[..., 1], u[..., 0]]) - 0.5          # (3, R, n) (z, y, x)
    sig = ndimage.map_coordinates(medium.sigma_t.astype(np.float64), coords, order=1,
                                  mode="nearest")
    dt = np.diff(t, axis=1)
    cum = np.concatenate([np.zeros((len(o), 1)), np.cumsum(0.5 * dt * (sig[:, 1:] + sig[:, :-1]),
                                                           axis=1)], axis=1)
    return t, cum


def _rays(medium, pairs):
    """Rays from voxel point ``a`` towards ``b`` (voxel ``(x, y, z)``), each
    starting 3 world units before ``a``; ``(o, d, (t_near, t_far))``."""
    a = _to_world(medium, [p[0] for p in pairs])
    b = _to_world(medium, [p[1] for p in pairs])
    d = (b - a) / np.linalg.norm(b - a, axis=1, keepdims=True)
    o = a - 3.0 * d
    return o, d, np_ray_box(o, d, *BOX)


#: media built to stress the majorant (16^3 on [-1, 1]^3, voxel 0.125) and
#: rays through them in voxel coordinates (x, y, z): parallel to a block face
#: just inside the empty block, across it, and oblique
TRACK_CASES = {
    "step": (_step((16, 16, 16), 2, BLOCK, value=1.5),
             [((7.8, 3.3, 0.0), (7.8, 3.3, 16.0)), ((7.6, 0.0, 5.1), (7.6, 16.0, 5.1)),
              ((0.0, 4.2, 6.3), (16.0, 11.7, 9.1)), ((3.0, 0.0, 0.0), (12.0, 16.0, 16.0))]),
    "wall": (_sheet((16, 16, 16), 2, BLOCK, value=10.0),
             [((0.0, 5.5, 7.2), (16.0, 5.5, 7.2)), ((7.7, 0.0, 3.0), (7.7, 16.0, 3.0)),
              ((2.0, 0.0, 1.0), (14.0, 16.0, 15.0))]),
    "hot_corner": (_hot((16, 16, 16), (BLOCK, BLOCK, BLOCK), value=40.0),
                   [((7.9, 7.8, 0.0), (7.9, 7.8, 16.0)), ((0.0, 0.0, 0.0), (16.0, 16.0, 16.0)),
                    ((0.0, 7.6, 8.2), (16.0, 8.1, 7.7))]),
    # 20 x 12 x 6 voxels on the cube: partial blocks, unequal voxel sides
    "step_anisotropic": (_step((6, 12, 20), 2, BLOCK, value=1.5),
                         [((7.8, 2.0, 0.0), (7.8, 10.0, 6.0)),
                          ((0.0, 3.0, 1.0), (20.0, 9.0, 5.0)),
                          ((7.9, 0.0, 3.3), (7.9, 12.0, 3.3)),
                          ((16.5, 11.0, 0.0), (16.5, 1.0, 6.0))]),
    # four blocks along x, 0.1 except voxels 18..23 at 2.0 (inside the third
    # block, beyond the second's dilation): a walk that keeps a block's
    # majorant past its far face tracks that slab with 0.1
    "dense_third_block": (np.where((np.arange(32) >= 18) & (np.arange(32) < 24), 2.0, 0.1)
                          .astype(np.float32)[None, None, :].repeat(8, 0).repeat(8, 1),
                          [((0.0, 4.1, 3.9), (32.0, 4.1, 3.9)), ((32.0, 2.5, 6.0), (0.0, 5.5, 2.0)),
                           ((0.0, 0.5, 7.5), (32.0, 7.0, 0.5))]),
    "dense_third_block_z": (np.where((np.arange(32) >= 18) & (np.arange(32) < 24), 2.0, 0.1)
                            .astype(np.float32)[:, None, None].repeat(8, 1).repeat(8, 2),
                            [((4.1, 3.9, 0.0), (4.1, 3.9, 32.0)),
                             ((0.5, 7.5, 0.0), (7.0, 0.5, 32.0))]),
    "checkerboard": (_checker((16, 16, 16), BLOCK, dense=1.2),
                     [((7.7, 0.0, 3.0), (7.7, 16.0, 3.0)), ((0.0, 7.8, 7.8), (16.0, 7.8, 7.8)),
                      ((0.0, 1.0, 2.0), (16.0, 15.0, 13.0))]),
}

N_TRACK = 4000
#: DKW: ``P(sup |F_n - F| > eps) <= 2 exp(-2 n eps^2)``; eps at probability 1e-4
DKW_EPS = math.sqrt(math.log(2.0 / 1e-4) / (2.0 * N_TRACK))


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("mode", list(MAJORANT_MODES))
@pytest.mark.parametrize("case", list(TRACK_CASES))
def test_track_matches_quadrature(device, case, mode):
    """Every majorant mode's tracker on media that break a loose majorant.

    Ratio tracking: the mean transmittance is ``exp(-tau)`` within 5 standard
    errors of the sample (regular tracking: to 1e-4 per sample, it has no
    variance above the roulette threshold). Delta tracking: the distribution of
    the first collision distance is ``1 - exp(-tau(t))``, within the DKW band
    at probability 1e-4 over the 4,000 draws (``tau(t)``: the quadrature)."""
    sigma, pairs = TRACK_CASES[case]
    medium = _medium(sigma)
    block, regular_depth = MAJORANT_MODES[mode]
    scale = 1.0
    mg = upload_majorant(medium, device, block, regular_depth)
    m = upload_medium(medium, device)
    o, d, chord = _rays(medium, pairs)
    t_grid, cum = _optical_depth(medium, o, d, chord)
    R = len(o)
    arrs = [wp.zeros((R, N_TRACK), dtype=float, device=device) for _ in range(3)]
    ow = wp.array(o.astype(np.float32), dtype=wp.vec3, device=device)
    dw = wp.array(d.astype(np.float32), dtype=wp.vec3, device=device)
    for ratio in (1, 0):
        wp.launch(_track_kernel, dim=(R, N_TRACK), inputs=[m, mg, ow, dw, scale, ratio, 7 + ratio]
                  + arrs, device=device)
        hit, t, T = (a.numpy().astype(np.float64) for a in arrs)
        for r in range(R):
            T_exact = math.exp(-cum[r, -1])
            if ratio == 1:
                se = T[r].std(ddof=1) / math.sqrt(N_TRACK)
                assert abs(T[r].mean() - T_exact) <= 5 * se + 2e-5 * T_exact, (
                    f"ray {r}: ratio tracking T {T[r].mean():.5f} +- {se:.2g}, "
                    f"exp(-tau) {T_exact:.5f}")
            else:
                assert np.all((hit[r] == 0) | (hit[r] == 1))
                th = np.sort(t[r][hit[r] == 1])
                F = 1.0 - np.exp(-np.interp(th, t_grid[r], cum[r]))     # model CDF at hits
                emp_hi = np.arange(1, th.size + 1) / N_TRACK
                dev_ = np.max(np.abs(np.concatenate([emp_hi - F, emp_hi - 1.0 / N_TRACK - F]))) \
                    if th.size else 0.0
                escaped = 1.0 - hit[r].mean()
                assert dev_ <= DKW_EPS and abs(escaped - T_exact) <= DKW_EPS, (
                    f"ray {r}: delta tracking CDF off by {dev_:.4f}, escaped {escaped:.4f} vs "
                    f"exp(-tau) {T_exact:.4f} (band {DKW_EPS:.4f})")


@pytest.mark.parametrize("device", DEVICES)
def test_track_chromatic_scale(device):
    """``scale`` (a channel's extinction) multiplies the depth: the mean ratio
    transmittance at scale 2.5 on the step is ``exp(-2.5 tau)``."""
    sigma, pairs = TRACK_CASES["step"]
    medium = _medium(sigma)
    m = upload_medium(medium, device)
    o, d, chord = _rays(medium, pairs[:2])
    _t, cum = _optical_depth(medium, o, d, chord)
    arrs = [wp.zeros((2, N_TRACK), dtype=float, device=device) for _ in range(3)]
    for mode in ("grid", "regular"):
        mg = upload_majorant(medium, device, *MAJORANT_MODES[mode])
        wp.launch(_track_kernel, dim=(2, N_TRACK),
                  inputs=[m, mg, wp.array(o.astype(np.float32), dtype=wp.vec3, device=device),
                          wp.array(d.astype(np.float32), dtype=wp.vec3, device=device), 2.5, 1, 3]
                  + arrs, device=device)
        T = arrs[2].numpy().astype(np.float64)
        for r in range(2):
            se = T[r].std(ddof=1) / math.sqrt(N_TRACK)
            assert abs(T[r].mean() - math.exp(-2.5 * cum[r, -1])) <= 5 * se + 1e-5


@pytest.mark.parametrize("device", DEVICES)
def test_regular_walk_optical_depth_exact(device):
    """The regular walk without roulette returns ``exp(-tau)`` of the
    quadrature to 1e-5 relative (float32 cell sums; the Simpson 3/8 rule is
    exact on the cubic of each cell), on 64 random rays through a lognormal
    medium (chords of every cell-crossing pattern)."""
    rng = np.random.default_rng(5)
    medium = _medium(rng.lognormal(-1.0, 1.0, (7, 9, 11)).astype(np.float32))
    a = rng.uniform(0.0, 1.0, (64, 3)) * np.array(medium.shape_xyz)
    b = rng.uniform(0.0, 1.0, (64, 3)) * np.array(medium.shape_xyz)
    o, d, chord = _rays(medium, list(zip(a, b)))
    _t, cum = _optical_depth(medium, o, d, chord)
    T = wp.zeros(64, dtype=float, device=device)
    wp.launch(_regular_kernel, dim=64, inputs=[upload_medium(medium, device),
                                              wp.array(o.astype(np.float32), dtype=wp.vec3,
                                                       device=device),
                                              wp.array(d.astype(np.float32), dtype=wp.vec3,
                                                       device=device), 1.0, T], device=device)
    # measured 6.6e-7 relative (float32 cell sums, exp and the log here)
    np.testing.assert_allclose(-np.log(T.numpy().astype(np.float64)), cum[:, -1], rtol=1e-5,
                               atol=1e-6)


@pytest.mark.parametrize("device", DEVICES)
def test_regular_cell_reads_are_bounded_trilinear(device):
    """One cell read per segment: the four samples equal the point lookups at
    ``0, 1/3, 2/3, 1`` of a segment inside one cell of the centre lattice and
    lie within that cell's eight corners (the per-cell bound)."""
    rng = np.random.default_rng(9)
    sigma = rng.lognormal(0.0, 1.5, (6, 7, 8)).astype(np.float32)
    medium = _medium(sigma)
    n = 256
    cell = rng.integers(0, np.array(medium.shape_xyz) - 1, (n, 3))     # lower corner (x, y, z)
    ua = cell + 0.5 + rng.uniform(0.02, 0.98, (n, 3))                   # voxel coords in the cell
    ub = cell + 0.5 + rng.uniform(0.02, 0.98, (n, 3))
    o, b = _to_world(medium, ua), _to_world(medium, ub)
    length = np.linalg.norm(b - o, axis=1)
    d = (b - o) / length[:, None]
    f = wp.zeros((n, 4), dtype=float, device=device)
    ref = wp.zeros((n, 4), dtype=float, device=device)
    wp.launch(_segment_kernel, dim=n,
              inputs=[upload_medium(medium, device),
                      wp.array(o.astype(np.float32), dtype=wp.vec3, device=device),
                      wp.array(d.astype(np.float32), dtype=wp.vec3, device=device),
                      wp.array(length.astype(np.float32), dtype=float, device=device), f, ref],
              device=device)
    f, ref = f.numpy(), ref.numpy()
    np.testing.assert_allclose(f, ref, rtol=2e-5, atol=1e-6)
    corners = np.stack([sigma[cell[:, 2] + dz, cell[:, 1] + dy, cell[:, 0] + dx]
                        for dz in (0, 1) for dy in (0, 1) for dx in (0, 1)], axis=1)
    assert np.all(f >= corners.min(axis=1, keepdims=True) * (1 - 1e-5))
    assert np.all(f <= corners.max(axis=1, keepdims=True) * (1 + 1e-5))
