"""Cheap statistics of a scene that say how hard its light transport is.

Computed from the prepared medium and the light in milliseconds, before
anything is rendered (the inputs an error predictor needs, issue 14):

- optical thickness through the volume along the light and along the view,
  as percentiles over the rays that meet the medium (``tau_light``, ``tau_view``),
  by a midpoint march over the extinction grid;
- the single-scattering albedo (extinction-weighted mean) and the phase
  function's mean cosine ``g``;
- the similarity-relation optical thickness ``(1 - albedo g) tau`` and the
  scattering thickness ``albedo (1 - g) tau`` along the light: where the
  latter passes about 1, light scatters many times and multiple scattering
  matters;
- the fraction of the image the medium covers;
- the cosine between the light's travel and the view direction (+1: lit from
  behind the camera; -1: lit from behind the medium, towards the eye);
- from a pilot path trace (:mod:`volgi.pilot`, which renders, so it is not part
  of this leaf module): the share of the light that scattered more than once
  (``1 - single / all``, from a second pilot with one scattering event), and
  the path tracer's relative noise at one sample per pixel
  (``rms(std error) / mean`` times ``sqrt(spp)``), which sets what a low-spp
  path tracer costs.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .camera import camera_rays, ray_box
from .medium import GridMedium
from .scene import PhaseSpec, Scene

PERCENTILES = (10, 50, 90)
#: a ray meets the medium where it crosses more optical thickness than this
#: (0.1% attenuation): empty parts of the box do not count
TAU_MIN = 1e-3


@dataclass(frozen=True)
class SceneStats:
    tau_light: tuple      # optical thickness along the light, percentiles PERCENTILES
    tau_view: tuple       # along the eye rays that hit the box
    albedo: float         # extinction-weighted single-scattering albedo (mean of RGB)
    g: float              # mean cosine of the phase function
    tau_similar: float    # (1 - albedo g) tau_light, median
    tau_scatter: float    # albedo (1 - g) tau_light, median
    coverage: float       # fraction of pixels whose ray meets the medium
    cos_view_light: float = 0.0   # dot(light travel, view direction)
    ms_fraction: float = 0.0      # pilot: share of the light scattered more than once
    path_noise: float = 0.0       # pilot: relative noise of one sample per pixel


def _mean_cosine(spec: PhaseSpec) -> float:
    """The closed form where one exists, each lobe of a mixture on its own,
    else 0: a statistic, not a renderer's input."""
    closed = spec.mean_cosine_closed_form
    if closed is not None:
        return closed
    if spec.type == "mix" and spec.a is not None and spec.b is not None:
        w = float(spec.weight)
        return w * _mean_cosine(spec.a) + (1.0 - w) * _mean_cosine(spec.b)
    return 0.0


def optical_thickness(medium: GridMedium, origins: np.ndarray, dirs: np.ndarray,
                      steps: int = 64) -> np.ndarray:
    """``int sigma_t dt`` through the box along each ray ``(N, 3)``, by a
    midpoint rule of ``steps`` samples with nearest-voxel lookups (exact for
    a homogeneous medium); NaN for rays that miss."""
    t0, t1 = ray_box(origins, dirs, medium.box_min, medium.box_max)
    hit = t1 > t0
    out = np.full(origins.shape[0], np.nan)
    if not hit.any():
        return out
    o, d, a, b = origins[hit], dirs[hit], t0[hit], t1[hit]
    ts = a[:, None] + (b - a)[:, None] * (np.arange(steps) + 0.5)[None, :] / steps   # (N, S)
    p = o[:, None, :] + ts[..., None] * d[:, None, :]                                # (N, S, 3)
    nz, ny, nx = medium.sigma_t.shape
    rel = (p - np.asarray(medium.box_min)) / (np.asarray(medium.box_max)
                                               - np.asarray(medium.box_min))
    ix = np.clip((rel[..., 0] * nx).astype(int), 0, nx - 1)
    iy = np.clip((rel[..., 1] * ny).astype(int), 0, ny - 1)
    iz = np.clip((rel[..., 2] * nz).astype(int), 0, nz - 1)
    sigma = medium.sigma_t[iz, iy, ix].astype(np.float64) * max(medium.extinction)
    out[hit] = sigma.mean(axis=1) * (b - a)
    return out


def light_rays(medium: GridMedium, w_l, n: int = 32) -> tuple[np.ndarray, np.ndarray]:
    """``n x n`` parallel rays along the light direction covering the box's shadow."""
    w = np.asarray(w_l, np.float64) / np.linalg.norm(w_l)
    a = np.array([0.0, 1.0, 0.0]) if abs(w[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = np.cross(a, w)
    u /= np.linalg.norm(u)
    v = np.cross(w, u)
    lo, hi = np.asarray(medium.box_min), np.asarray(medium.box_max)
    centre, r = 0.5 * (lo + hi), 0.5 * np.linalg.norm(hi - lo)
    s = np.linspace(-r, r, n)
    uu, vv = np.meshgrid(s, s)
    o = centre + uu.reshape(-1, 1) * u + vv.reshape(-1, 1) * v - 2.0 * r * w
    return o, np.broadcast_to(w, o.shape).copy()


def view_light_cosine(scene: Scene) -> float:
    cam = scene.camera
    v = np.asarray(cam.target, float) - np.asarray(cam.position, float)
    w = np.asarray(scene.light.direction, float)
    return float(v @ w / (np.linalg.norm(v) * np.linalg.norm(w)))


def scene_stats(scene: Scene, medium: GridMedium, n: int = 32) -> SceneStats:
    """The statistics of the module docstring (``n`` rays a side for the light,
    the camera's own pixels, subsampled to about ``n x n``, for the view), the
    pilot's left at 0 (:func:`volgi.pilot.planning_stats` adds them)."""
    tl = optical_thickness(medium, *light_rays(medium, scene.light.direction, n))
    o, d = camera_rays(scene.camera)
    step = max(1, int(np.sqrt(o.shape[0] * o.shape[1] / (n * n))))
    o, d = o[::step, ::step].reshape(-1, 3), d[::step, ::step].reshape(-1, 3)
    tv = optical_thickness(medium, o, d)
    sig = medium.sigma_t.astype(np.float64)
    if medium.albedo is not None and sig.sum() > 0:
        albedo = float((sig[..., None] * medium.albedo).sum() / (3.0 * sig.sum()))
    else:
        albedo = float(np.mean(medium.albedo_const))
    g = _mean_cosine(scene.medium.phase)
    tl_hit = tl[np.isfinite(tl) & (tl > TAU_MIN)]
    meets = np.isfinite(tv) & (tv > TAU_MIN)
    tv_hit = tv[meets]
    pct = lambda x: tuple(float(v) for v in np.percentile(x, PERCENTILES)) if x.size \
        else (0.0,) * len(PERCENTILES)  # noqa: E731
    tau_med = float(np.median(tl_hit)) if tl_hit.size else 0.0
    return SceneStats(tau_light=pct(tl_hit), tau_view=pct(tv_hit), albedo=albedo, g=g,
                      tau_similar=(1.0 - albedo * g) * tau_med,
                      tau_scatter=albedo * (1.0 - g) * tau_med,
                      coverage=float(meets.mean()), cos_view_light=view_light_cosine(scene))
