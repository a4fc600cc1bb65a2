"""Frame setup of the reference slicer (mirrors :mod:`gpu_warp.frame`).

:func:`setup_frame` puts together what is fixed for one frame:
:func:`volgi.frame.setup_slicing` (slice planes, light frame, blur radius, on
the host), the per-pixel terms of the eye rays (:func:`setup_eye_rays`), the
per-texel terms of the light rays (:func:`setup_light_texels`) and the uploaded
medium (:func:`cpu_reference.medium_grid.upload_medium`). Rays are set up in
float64 NumPy and uploaded as backend arrays, flattened over pixels
(``P = H * W``) or texels (``Q = R * R``).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from volgi.camera import camera_rays, ray_box
from volgi.features import Features
from volgi.frame import LightFrame, SlicingSetup, setup_slicing
from volgi.medium import GridMedium
from volgi.scene import Scene

from .backend import Backend
from .geometry import light_rays_on_slice, light_texel_rays, project_to_light_buffer
from .medium_grid import MediumArrays, upload_medium
from .phase import phase_eval_directions
from .sampling import world_to_grid


@dataclass(frozen=True)
class EyeRays:
    """Per-pixel terms of the eye rays ``o + t d`` (backend arrays, ``(P,)`` each)."""

    s_lo: object       # first and last slice offset inside the box (inf, -inf: a miss)
    s_hi: object
    o_dot_h: object    # h . o, float64
    d_dot_h: object    # h . d, float64 (bounded away from 0)
    g0: tuple          # 3 x (P,) grid coordinates of the origin
    gd: tuple          # 3 x (P,) their change per unit t
    uv0: tuple         # 2 x (P,) light-buffer texel coordinates of the origin, or Nones
    duv: tuple         # 2 x (P,) their change per unit t, or Nones
    ds: object         # eye path length through one slice, dh / |h . d|
    dot_wl: tuple      # 2 x (P,) (w_l . o, w_l . d): light-space depth, or None
    phase: object      # (P, 1) phase value, or None (isotropic)
    dir: object        # (P, 3) ray direction (surface shading only), or None


@dataclass(frozen=True)
class LightTexels:
    """Per-texel terms of the light rays (backend arrays, ``(Q,)`` each)."""

    s_lo: object       # first and last slice offset inside the box
    s_hi: object
    g0: tuple          # 3 x (Q,) grid coordinates where the ray crosses s = 0
    gs: tuple          # 3 x (Q,) their change per unit s
    uv: tuple          # 2 x (Q,) texel-centre coordinates (tu, tv)


@dataclass(frozen=True)
class Frame:
    """Everything fixed for one frame."""

    slicing: SlicingSetup        # vectors, s (N,), dh, ds_light, blur radius
    light: Optional[LightFrame]  # None without a light buffer
    eye: EyeRays
    texels: Optional[LightTexels]  # None without a light pass
    medium: MediumArrays
    E: object                    # (3,)
    ambient: object              # (3,)
    background: object           # (3,)
    shape_hw: tuple


def _interval_in_s(o_dot_h, d_dot_h, t_near, t_far):
    """Per-ray ``[s_lo, s_hi]`` of slice offsets met inside the box (inf, -inf
    for rays that miss)."""
    sa, sb = o_dot_h + t_near * d_dot_h, o_dot_h + t_far * d_dot_h
    lo, hi = np.minimum(sa, sb), np.maximum(sa, sb)
    miss = ~(t_far > t_near)
    lo[miss], hi[miss] = np.inf, -np.inf
    return lo, hi


def setup_eye_rays(B: Backend, scene: Scene, medium: GridMedium, features: Features,
                   slicing: SlicingSetup, light: Optional[LightFrame]) -> EyeRays:
    """Per-pixel terms: box interval in slice offsets, ``h . o`` and ``h . d``,
    grid and light-buffer coordinates affine in ``t``, path length per slice,
    and what shading needs (phase value, direction)."""
    up = B.asarray                                # upload in the working precision
    o, d = camera_rays(scene.camera)              # (H, W, 3) each, float64
    o, d = o.reshape(-1, 3), d.reshape(-1, 3)     # (P, 3)
    t_near, t_far = ray_box(o, d, medium.box_min, medium.box_max)
    h = slicing.vectors.h
    o_dot_h, d_dot_h = o @ h, d @ h
    d_dot_h = np.where(np.abs(d_dot_h) < 1e-12, 1e-12, d_dot_h)
    s_lo, s_hi = _interval_in_s(o_dot_h, d_dot_h, t_near, t_far)
    vox = np.asarray(medium.voxel_size, np.float64)
    g0 = world_to_grid(o[:, 0], o[:, 1], o[:, 2], medium.box_min, vox)
    uv0 = duv = (None, None)
    dot_wl = None
    if light is not None:
        # the projection is affine, so along a ray o + t d the texel coordinates
        # are uv0 + t duv with uv0 the origin's projection and duv the direction's part
        uv0 = project_to_light_buffer(light, o[:, 0], o[:, 1], o[:, 2])
        o1 = o + d                                # (P, 3) the point at t = 1
        uv1 = project_to_light_buffer(light, o1[:, 0], o1[:, 1], o1[:, 2])
        duv = (up(uv1[0] - uv0[0]), up(uv1[1] - uv0[1]))
        uv0 = (up(uv0[0]), up(uv0[1]))
        dot_wl = (up(o @ light.w_l), up(d @ light.w_l))
    phase = None
    if features.anisotropic:
        # the angle from the two directions, 1 - mu formed without cancellation
        w_l = np.asarray(scene.light.direction, np.float64)
        w_l = w_l / np.linalg.norm(w_l)          # a Scene built in code may not be unit
        phase = up(phase_eval_directions(scene.medium.phase, w_l[None, :], d)[:, None])
    return EyeRays(
        s_lo=up(s_lo, np.float64), s_hi=up(s_hi, np.float64),
        o_dot_h=up(o_dot_h, np.float64), d_dot_h=up(d_dot_h, np.float64),
        g0=tuple(up(x) for x in g0), gd=tuple(up(d[:, k] / vox[k]) for k in range(3)),
        uv0=uv0, duv=duv, ds=up(slicing.dh / np.abs(d_dot_h)), dot_wl=dot_wl, phase=phase,
        dir=up(d) if features.surfaces else None)


def setup_light_texels(B: Backend, medium: GridMedium, slicing: SlicingSetup) -> LightTexels:
    """Per-texel terms: the light ray of a texel, ``x = u lu + v lv + tau w_l``,
    crosses ``dot(h, x) = s`` at ``tau = (s - u h.lu - v h.lv) / h.w_l``, so its
    grid coordinates are affine in ``s``; and its slice interval inside the box."""
    up = B.asarray
    lf, h = slicing.light, slicing.vectors.h
    u, v = light_texel_rays(lf)
    u, v = u.reshape(-1), v.reshape(-1)                                 # (Q,)
    hw = float(h @ lf.w_l)
    p0 = np.stack(light_rays_on_slice(lf, h, u, v, 0.0), axis=1)       # (Q, 3) at s = 0
    vox = np.asarray(medium.voxel_size, np.float64)
    g0 = world_to_grid(p0[:, 0], p0[:, 1], p0[:, 2], medium.box_min, vox)
    gs = lf.w_l / hw / vox                                              # (3,)
    start = p0 - 1e3 * lf.w_l
    t_near, t_far = ray_box(start, np.broadcast_to(lf.w_l, p0.shape), medium.box_min,
                            medium.box_max)
    base = start @ h
    s_lo, s_hi = _interval_in_s(base, np.full_like(base, hw), t_near, t_far)
    tu = np.broadcast_to(np.arange(lf.res_u, dtype=np.float64)[None, :], (lf.res_v, lf.res_u))
    tv = np.broadcast_to(np.arange(lf.res_v, dtype=np.float64)[:, None], (lf.res_v, lf.res_u))
    return LightTexels(s_lo=up(s_lo, np.float64), s_hi=up(s_hi, np.float64),
                       g0=tuple(up(x) for x in g0),
                       gs=tuple(up(np.full(p0.shape[0], gs[k])) for k in range(3)),
                       uv=(up(tu.reshape(-1)), up(tv.reshape(-1))))


def setup_frame(B: Backend, scene: Scene, medium: GridMedium, features: Features,
                n_slices: int, slice_dir: Optional[np.ndarray] = None,
                light_buffer: bool = True, light_pass: bool = True) -> Frame:
    """The frame constants of half-angle slicing (or, with ``slice_dir`` given,
    of plain view- or light-aligned slicing).

    ``light_buffer``: eye samples read a light buffer (project into the light
    frame); ``light_pass``: light is propagated slice by slice on these slices
    (the shadow-volume eye pass reads a light buffer but has no light pass).
    """
    light_pass = light_buffer and light_pass
    slicing = setup_slicing(scene, medium, n_slices, slice_dir, light_pass)
    light = slicing.light if light_buffer else None
    up = B.asarray
    return Frame(
        slicing=slicing, light=light,
        eye=setup_eye_rays(B, scene, medium, features, slicing, light),
        texels=setup_light_texels(B, medium, slicing) if light_pass else None,
        medium=upload_medium(B, medium, features),
        E=up(np.asarray(scene.light.irradiance)), ambient=up(np.asarray(scene.light.ambient)),
        background=up(np.asarray(scene.render.background)),
        shape_hw=(scene.camera.height, scene.camera.width))
