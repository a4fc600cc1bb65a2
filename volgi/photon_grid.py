"""The photon grid's backend-free parts (``photon_grid``, docs/ALGORITHM.md section 4c).

Volumetric photon mapping on a grid after Elek, Ritschel, Wilkie and Seidel,
"Interactive Cloud Rendering Using Temporally Coherent Photon Mapping"
(Computers & Graphics 36(8), 2012). Photons leave the sun, are tracked by the
path tracer's own tracker, and every collision from the second on adds the
photon's power, direction and squared power to a coarse grid. Both backends
(:mod:`cpu_reference.photon_grid`, :mod:`gpu_warp.photon_grid`) trace and
deposit; this module holds what they share:

- :class:`PhotonSettings`: photon count, grid resolution, temporal refresh
  fraction, the lobe switch, the lobes a cell (one for every order, or one
  for order 2 and one for orders 3+), the eye phase (the cell's lobe, or the
  phase function itself towards the camera at each deposit), validated with
  one-line errors;
- :func:`light_source`: the rectangle, perpendicular to the light, that the
  photons start on (it covers the box's shadow, so every photon that can hit
  the medium is shot);
- :func:`mass_grid`: ``int sigma_t dV`` per grid cell, the denominator that
  turns deposited power into a fluence (see :func:`gpu_warp.photon_grid`);
- :class:`GridCache`: the grid cached on the light (and, with the exact eye
  phase, on the camera's view point: :func:`light_key`) in the medium's
  resident state (:mod:`volgi.resident`), refreshed by Elek's temporal scheme
  when the light (or that view point) moves: a fraction of the photons
  re-traced each frame.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from .constants import MIN_AXIS_CELLS
from .errors import MethodError
from .medium import GridMedium
from .scene import PhaseSpec, Scene

#: photons per frame by default: 2^17
DEFAULT_PHOTONS = 1 << 17
#: grid cells along the box's longest side by default
DEFAULT_GRID = 16
#: the eye lobe's spread needs ``W^2 - W2`` above this share of ``W^2`` (more
#: than 1.001 effective photons): of one photon it is 0, in float32 +-1 ulp, and
#: the lobe's g_L came out anywhere in [0, 1] on Warp where NumPy's float64 had
#: the isotropic 0 (the twins 1.7e-3 apart at 5000 photons on a 12-cell grid)
LOBE_MIN_SPREAD = 1.0e-3
#: most grid cells along a side; most photons per frame (int32 photon ids)
MAX_GRID = 512
MAX_PHOTONS = 2 ** 31 - 1
#: most bytes the grids may take (float32 channels a cell: the mass, and C,
#: D, W2 (7) per grid set; see :func:`grid_bytes`)
MAX_GRID_BYTES = 2 << 30
#: eye lobes a cell by default: 2, one fitted to the order-2 deposits (a
#: photon's 2nd collision) and one to the orders 3+ (its 3rd and later), each
#: in a grid set of its own (issue 30, README's ``photon_grid`` by order)
DEFAULT_LOBES = 2
#: how the eye pass turns a cell's photons into radiance towards the camera:
#: ``lobe``, an HG lobe per grid set fitted to the photons' directions (the grid
#: is view-independent, kept while the camera moves); ``exact``, each deposit
#: weighted by the phase function from the photon's direction towards the
#: camera (exact in direction, so the grid is rebuilt when the camera moves).
#: A cell's incident light mixes orders whose lobes differ (the 2nd collisions
#: of a g = 0.887 cloud lit from behind keep mean cosines near g, the 10th
#: nearly 0), and an HG of the mixture's mean cosine sends too much of it
#: 30 degrees off the light: issue 30's test02, orders 3+ 1.14x too bright
EYE_PHASES = ("lobe", "exact")
DEFAULT_EYE_PHASE = "lobe"


@dataclass(frozen=True)
class PhotonSettings:
    """``photons`` shot per full build, ``grid`` cells along the longest box
    side, ``refresh`` the fraction of photons re-shot per frame when the light
    moves (1: all), ``lobe`` the HG lobe of the mean photon direction (else
    isotropic in-scattering), ``lobes`` the grid sets, each with its own lobe
    (1: every collision from the 2nd on in one; 2: the 2nd collisions in one,
    the 3rd and later in another), ``seed``, ``eye_phase`` one of
    :data:`EYE_PHASES` (``exact`` deposits into one grid set: ``lobes`` is 1)."""

    photons: int = DEFAULT_PHOTONS
    grid: int = DEFAULT_GRID
    refresh: float = 1.0
    lobe: bool = True
    seed: int = 0
    lobes: int = DEFAULT_LOBES
    eye_phase: str = DEFAULT_EYE_PHASE

    @property
    def exact(self) -> bool:
        """Whether each deposit carries the phase towards the camera."""
        return self.eye_phase == "exact"

    @property
    def eye_mode(self) -> int:
        """The eye pass's source per grid set: 0 isotropic, 1 the cell's lobe,
        2 the deposited phase-weighted power (the kernels' ``lobe`` argument)."""
        return 2 if self.exact else int(self.lobe)

    @classmethod
    def from_options(cls, scene: Scene, options: dict) -> "PhotonSettings":
        """Pop the photon grid's options out of ``options`` and check them."""
        lobes = options.pop("lobes", DEFAULT_LOBES)
        if isinstance(lobes, str) or lobes not in (1, 2):
            raise MethodError(f"photon_grid: lobes: expected 1 (one lobe a cell) or 2 (order 2 "
                              f"and orders 3+ each with its own), got {lobes!r}")
        eye_phase = options.pop("eye_phase", DEFAULT_EYE_PHASE)
        if eye_phase not in EYE_PHASES:
            raise MethodError(f"photon_grid: eye_phase: expected one of {', '.join(EYE_PHASES)}, "
                              f"got {eye_phase!r}")
        if eye_phase == "exact":
            lobes = 1
        s = cls(photons=int(options.pop("photons", DEFAULT_PHOTONS)),
                grid=int(options.pop("grid", DEFAULT_GRID)),
                refresh=float(options.pop("refresh", 1.0)),
                lobe=bool(options.pop("lobe", True)),
                seed=int(options.pop("seed", scene.render.seed)),
                lobes=int(lobes), eye_phase=str(eye_phase))
        if not 1 <= s.photons <= MAX_PHOTONS:
            raise MethodError(f"photon_grid: photons: expected 1 to {MAX_PHOTONS}, got {s.photons}")
        if not 1 <= s.grid <= MAX_GRID:
            raise MethodError(f"photon_grid: grid: expected 1 to {MAX_GRID} cells a side, "
                              f"got {s.grid}")
        if not 0.0 < s.refresh <= 1.0:
            raise MethodError(f"photon_grid: refresh: expected a fraction in (0, 1], "
                              f"got {s.refresh}")
        return s


def grid_bytes(shape, lobes: int = 1) -> int:
    """Bytes of the grids of ``shape``: float32 ``M`` and, per grid set, ``C``,
    ``D`` (3 each) and ``W2``."""
    return int(np.prod(shape)) * (1 + 7 * int(lobes)) * 4


#: a cell is at most this many mean free paths (at the medium's mean extinction)
#: across a thin axis: the fluence under a lit face, and over the face the light
#: leaves by, changes within the first free path, and a cell's ``C / M`` is its
#: mean (issue 30: a slab of optical depth 7 lit from behind, 8 cells across,
#: came out 9% too bright at its exit face; 15 cells, 2%)
CELL_FREE_PATHS = 0.5


def free_path_cells(medium: GridMedium, extent: float) -> int:
    """Cells across ``extent`` for :data:`CELL_FREE_PATHS` free paths a cell."""
    tau = float(medium.sigma_t_mean) * float(extent)
    return int(math.ceil(min(tau, 1e9) / CELL_FREE_PATHS - 1e-9)) if tau > 0 else 1


#: the eye pass's strata: half a voxel, but at most this many a slice of the
#: slicer whose image it adds to (cloud at 256^3 and 128 slices: half a voxel is
#: 7x finer than a slice; 4 a slice is still more than one stratum a voxel)
EYE_STEPS_PER_VOXEL = 2.0
EYE_STRATA_PER_SLICE = 4


def eye_step(medium: GridMedium, slices: int) -> float:
    """The eye pass's longest stratum (world units): :data:`EYE_STEPS_PER_VOXEL`
    a voxel, no finer than :data:`EYE_STRATA_PER_SLICE` a slice across the box's
    diagonal; so a frame's eye pass does not grow with the voxels past the
    slicer's own resolution."""
    diag = float(np.linalg.norm(np.subtract(medium.box_max, medium.box_min)))
    return max(float(min(medium.voxel_size)) / EYE_STEPS_PER_VOXEL,
               diag / (EYE_STRATA_PER_SLICE * max(int(slices), 1)))


def grid_shape(medium: GridMedium, cells: int, lobes: int = 1) -> tuple[int, int, int]:
    """``(gz, gy, gx)``: ``cells`` along the longest box side, the others in
    proportion, at least :data:`volgi.constants.MIN_AXIS_CELLS` across an
    axis as far as the medium's voxels go there, and a cell at most
    :data:`CELL_FREE_PATHS` mean free paths across (never more than ``cells``);
    refused where ``lobes`` grid sets of it take over :data:`MAX_GRID_BYTES`."""
    ext = np.subtract(medium.box_max, medium.box_min).astype(np.float64)   # (x, y, z)
    n = [max(1, int(math.ceil(cells * e / ext.max() - 1e-9)), min(f, MIN_AXIS_CELLS, cells),
             min(cells, free_path_cells(medium, e))) for e, f in zip(ext, medium.shape_xyz)]
    shape = (n[2], n[1], n[0])
    if grid_bytes(shape, lobes) > MAX_GRID_BYTES:
        raise MethodError(f"photon_grid: grid: {shape} cells ({lobes} lobe(s)) need "
                          f"{grid_bytes(shape, lobes) / 2**30:.1f} GiB, over "
                          f"{MAX_GRID_BYTES >> 30} GiB")
    return shape


def unit_light(scene: Scene) -> np.ndarray:
    w = np.asarray(scene.light.direction, np.float64)
    return w / np.linalg.norm(w)


@dataclass(frozen=True)
class LightSource:
    """Photons start at ``centre - reach w_l + a u s + b v r`` for ``s, r`` in
    [-1, 1], travelling along ``w_l``; each carries ``irradiance x area / n``."""

    centre: np.ndarray
    u: np.ndarray
    v: np.ndarray
    half: tuple[float, float]
    reach: float
    w_l: np.ndarray

    @property
    def area(self) -> float:
        return 4.0 * self.half[0] * self.half[1]


def light_source(medium: GridMedium, w_l: np.ndarray) -> LightSource:
    """The smallest rectangle perpendicular to ``w_l`` that holds the box's
    shadow, placed before the box."""
    lo, hi = np.asarray(medium.box_min, np.float64), np.asarray(medium.box_max, np.float64)
    centre = 0.5 * (lo + hi)
    helper = np.eye(3)[int(np.argmin(np.abs(w_l)))]
    u = np.cross(w_l, helper)
    u /= np.linalg.norm(u)
    v = np.cross(w_l, u)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])]) - centre
    a = float(np.abs(corners @ u).max()) * (1 + 1e-6) + 1e-12
    b = float(np.abs(corners @ v).max()) * (1 + 1e-6) + 1e-12
    reach = float(np.linalg.norm(hi - lo)) + 1e-6
    return LightSource(centre, u, v, (a, b), reach, w_l)


def _cell_weights(n_vox: int, n_cell: int, length: float, per_cell: int = 64) -> np.ndarray:
    """``(n_cell, n_vox)``: the integral over each cell of each voxel's 1-D
    interpolation weight (hat functions between voxel centres, clamped at the
    border), by a midpoint rule ``per_cell`` (at least 8 per voxel) fine."""
    n_s = n_cell * max(per_cell, -(-8 * n_vox // n_cell))
    x = (np.arange(n_s) + 0.5) / n_s                        # box fraction
    g = np.clip(x * n_vox - 0.5, 0.0, n_vox - 1.0)
    i0 = np.floor(g).astype(np.int64)
    f = g - i0
    i1 = np.minimum(i0 + 1, n_vox - 1)
    cell = np.minimum((x * n_cell).astype(np.int64), n_cell - 1)
    K = np.zeros((n_cell, n_vox))
    dx = length / n_s
    np.add.at(K, (cell, i0), (1.0 - f) * dx)
    np.add.at(K, (cell, i1), f * dx)
    return K


def mass_grid(medium: GridMedium, shape) -> np.ndarray:
    """``(gz, gy, gx)`` float64: ``int sigma_t dV`` over each grid cell of the
    trilinear extinction. Trilinear interpolation is separable, so the cell
    integral is the product of three 1-D integrals (:func:`_cell_weights`),
    exact for cells coarser or finer than the voxels (a one-voxel medium fills
    every cell)."""
    sig = np.asarray(medium.sigma_t, np.float64)
    ext = np.subtract(medium.box_max, medium.box_min).astype(np.float64)   # (x, y, z)
    K = [_cell_weights(sig.shape[a], shape[a], ext[2 - a]) for a in range(3)]
    return np.einsum("ck,bj,ai,kji->cba", K[0], K[1], K[2], sig, optimize=True)


def lobe_mean_cosine(spec: PhaseSpec) -> float:
    """The phase function's mean cosine where a closed form exists (each lobe
    of a mixture on its own), else 0: the eye lobe then stays isotropic."""
    closed = spec.mean_cosine_closed_form
    if closed is not None:
        return float(closed)
    if spec.type == "mix" and spec.a is not None and spec.b is not None:
        w = float(spec.weight)
        return w * lobe_mean_cosine(spec.a) + (1.0 - w) * lobe_mean_cosine(spec.b)
    return 0.0


#: the deposited sums of a grid set, and of the orders-3+ set of two lobes
GRID_SUMS = ("C", "D", "W2")
UPPER_SUMS = ("C_hi", "D_hi", "W2_hi")


@dataclass
class PhotonGrids:
    """The deposited sums per cell: power ``C`` (gz, gy, gx, 3), power-weighted
    direction ``D`` (gz, gy, gx, 3), squared achromatic power ``W2`` (gz, gy, gx),
    and the cell masses ``M`` (gz, gy, gx); backend arrays or NumPy. With two
    lobes (:class:`PhotonSettings` ``lobes``) ``C, D, W2`` hold the photons'
    2nd collisions and ``C_hi, D_hi, W2_hi`` their 3rd and later (the masses
    are shared); with one they hold every collision and the ``_hi`` are None."""

    C: object
    D: object
    W2: object
    M: object
    C_hi: object = None
    D_hi: object = None
    W2_hi: object = None

    @property
    def lobes(self) -> int:
        return 1 if self.C_hi is None else 2

    def sets(self) -> list:
        """``[(C, D, W2), ...]``: each grid set, order 2 (or all) first."""
        out = [(self.C, self.D, self.W2)]
        if self.C_hi is not None:
            out.append((self.C_hi, self.D_hi, self.W2_hi))
        return out

    def combine(self, terms, lincomb: Callable) -> "PhotonGrids":
        """``sum_k w_k G_k`` per sum of every grid set over ``terms = [(w, G),
        ...]``, by the backend's ``lincomb([(w, array), ...])`` (the masses stay)."""
        names = GRID_SUMS + (UPPER_SUMS if self.C_hi is not None else ())
        return PhotonGrids(M=self.M, **{n: lincomb([(w, getattr(g, n)) for w, g in terms])
                                        for n in names})


def n_subsets(settings: PhotonSettings) -> int:
    """Photon subsets of the temporal scheme: ``1 / refresh``, at most one
    photon each."""
    return max(1, min(int(round(1.0 / settings.refresh)), settings.photons))


@dataclass
class _Entry:
    light_key: tuple
    subsets: list          # PhotonGrids of each subset, each a full estimate
    grids: PhotonGrids     # their mean
    frame: int = 0


@dataclass
class GridCache:
    """Photon grids by medium and settings, each remembering the light it was
    built for. ``builds`` and ``refreshes`` count photon passes (a test counts
    that a moving camera under a still light builds once).

    Elek's temporal scheme: the photons are ``K = 1 / refresh`` subsets, each
    with its own fixed seed; a build traces them all, and each frame under a
    moved light re-traces the next subset in turn with its own random numbers
    (so the noise pattern follows the light instead of flickering) and swaps
    its grid into the mean. Every subset is at most ``K - 1`` frames old."""

    capacity: int = 8
    entries: dict = field(default_factory=dict)
    builds: int = 0
    refreshes: int = 0

    def get(self, key: tuple, light_key: tuple, settings: PhotonSettings,
            trace: Callable[[int, int], PhotonGrids], lincomb: Callable):
        """The grid for ``light_key``: cached if the light is the same; else
        built (``trace(photons, seed)`` per subset) or, for a cached grid under
        a moved light, one subset re-traced. Returns ``(grids, how)`` with
        ``how`` one of ``cached``, ``built``, ``refreshed``."""
        e = self.entries.get(key)
        if e is not None and e.light_key == light_key:
            return e.grids, "cached"
        K = n_subsets(settings)
        sizes = [settings.photons // K + (1 if s < settings.photons % K else 0) for s in range(K)]
        if e is None or K == 1:
            subs = [trace(n, frame_seed(settings.seed, s)) for s, n in enumerate(sizes)]
            grids = subs[0].combine([(1.0 / K, g) for g in subs], lincomb)
            self._store(key, _Entry(light_key, subs, grids))
            self.builds += 1
            return grids, "built"
        s = e.frame % K
        e.frame += 1
        new = trace(sizes[s], frame_seed(settings.seed, s))
        e.grids = e.grids.combine([(1.0, e.grids), (1.0 / K, new), (-1.0 / K, e.subsets[s])],
                                  lincomb)
        e.subsets[s] = new
        e.light_key = light_key
        self.refreshes += 1
        return e.grids, "refreshed"

    def clear(self) -> None:
        """Forget every grid (the counts stay)."""
        self.entries.clear()

    def _store(self, key, entry):
        if key not in self.entries and len(self.entries) >= self.capacity:
            self.entries.pop(next(iter(self.entries)))
        self.entries[key] = entry


def frame_seed(seed: int, frame: int) -> int:
    """A 31-bit seed per (seed, frame): splitmix-style mixing."""
    z = (int(seed) * 0x9E3779B97F4A7C15 + int(frame) * 0xBF58476D1CE4E5B9 + 7) & (2 ** 64 - 1)
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & (2 ** 64 - 1)
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & (2 ** 64 - 1)
    return int((z ^ (z >> 31)) & 0x7FFFFFFF)


def cache_key(scene: Scene, settings: PhotonSettings, backend: str) -> tuple:
    """What the grid depends on besides the medium (whose resident state holds
    the cache) and the light: its optics, the photon settings and the backend
    (the eye-side lobe is not; the lobes a cell, which split the deposits, and
    the eye phase, which weights them, are)."""
    r = scene.render
    return (repr(scene.medium), settings.photons, settings.grid, settings.refresh,
            settings.seed, r.max_depth, backend, settings.lobes, settings.eye_phase)


def view_point(scene: Scene) -> tuple:
    """``(eye, forward, orthographic)`` of the camera, float64: where an exact
    eye phase's deposits look from (towards ``eye``, or against ``forward`` for
    an orthographic camera)."""
    cam = scene.camera
    eye = np.asarray(cam.position, np.float64)
    forward = np.asarray(cam.target, np.float64) - eye
    return eye, forward / np.linalg.norm(forward), cam.type == "orthographic"


def light_key(scene: Scene, settings: Optional[PhotonSettings] = None) -> tuple:
    """What a kept grid is refreshed on: the light, and with an exact eye
    phase the camera's view point too (an orthographic camera's direction only)."""
    key = (tuple(float(v) for v in scene.light.direction),
           tuple(float(v) for v in scene.light.irradiance))
    if settings is None or not settings.exact:
        return key
    eye, forward, ortho = view_point(scene)
    return key + (tuple(forward) if ortho else tuple(eye), ortho)


def check_light(scene: Scene) -> Optional[np.ndarray]:
    """The unit light direction, or None where the sun is dark (no photons)."""
    if not any(e > 0 for e in scene.light.irradiance):
        return None
    return unit_light(scene)
