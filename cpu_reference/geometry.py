"""Geometry of half-angle slicing (``docs/ALGORITHM.md`` section 3).

The words follow the half-angle vocabulary: :func:`calc_vectors` finds the
half vector and whether the eye composites front to back; :func:`slice_planes`
spaces planes perpendicular to it in the order the light meets them;
:func:`light_frame` sets up the orthographic light buffer of a directional
light; the two intersection functions place eye and light samples on a slice.
Everything here is a handful of small vectors computed once per frame in
float64 NumPy; per-pixel arrays are made by the slicer in its own backend.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SliceVectors:
    """Result of :func:`calc_vectors`.

    ``h``: unit normal of the slices; ``front_to_back``: True when the light is
    behind the viewer (eye composites with the under operator), False when it
    faces the viewer (over operator, back to front); ``cos_eye`` = |h . d_v|
    and ``cos_light`` = h . w_l (equal by construction: both rays cross a slice
    at the same angle theta/2).
    """

    h: np.ndarray
    front_to_back: bool
    cos_eye: float
    cos_light: float


def calc_vectors(d_v, w_l) -> SliceVectors:
    """Half vector between the view direction ``d_v`` and light travel ``w_l``.

    If ``dot(d_v, w_l) >= 0`` (light behind the viewer) ``h = normalize(d_v + w_l)``
    and the eye goes front to back; otherwise ``h = normalize(w_l - d_v)`` (the
    *inverted* view) and the eye goes back to front. In both cases
    ``dot(h, w_l) > 0``, so slices sorted by ``dot(h, x)`` are met by the light
    first to last.
    """
    d_v = np.asarray(d_v, dtype=np.float64)
    w_l = np.asarray(w_l, dtype=np.float64)
    d_v = d_v / np.linalg.norm(d_v)
    w_l = w_l / np.linalg.norm(w_l)
    front = float(np.dot(d_v, w_l)) >= 0.0
    h = d_v + w_l if front else w_l - d_v
    h = h / np.linalg.norm(h)
    return SliceVectors(h, front, abs(float(np.dot(h, d_v))), float(np.dot(h, w_l)))


def box_corners(box_min, box_max) -> np.ndarray:
    """The 8 corners of a box, ``(8, 3)`` world ``(x, y, z)``."""
    lo, hi = np.asarray(box_min, np.float64), np.asarray(box_max, np.float64)
    return np.array([[(lo, hi)[a][0], (lo, hi)[b][1], (lo, hi)[c][2]]
                     for a in (0, 1) for b in (0, 1) for c in (0, 1)])


def slice_planes(h, box_min, box_max, n_slices: int) -> tuple[np.ndarray, float]:
    """Offsets ``s_i`` (``dot(h, x) = s_i``) of ``n_slices`` planes spanning the
    box, at the centres of ``n_slices`` equal intervals, ascending (light
    order), and their spacing ``dh``."""
    s = box_corners(box_min, box_max) @ np.asarray(h)
    s_min, s_max = float(s.min()), float(s.max())
    dh = (s_max - s_min) / n_slices
    return s_min + (np.arange(n_slices) + 0.5) * dh, dh


@dataclass(frozen=True)
class LightFrame:
    """Orthographic frame of a directional light.

    Texel ``(a, b)`` of the ``(res_v, res_u)`` light buffer is the light ray
    ``x(tau) = u_a * lu + v_b * lv + tau * w_l`` with
    ``u_a = u_min + (a + 0.5) * du``; the buffer covers the box's shadow.
    """

    w_l: np.ndarray
    lu: np.ndarray
    lv: np.ndarray
    u_min: float
    v_min: float
    du: float
    dv: float
    res_u: int
    res_v: int


def orthonormal_basis(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors perpendicular to ``w`` and to each other
    (``lu x lv = w``), chosen without a singularity."""
    a = np.array([0.0, 1.0, 0.0]) if abs(w[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    lu = np.cross(a, w)
    lu /= np.linalg.norm(lu)
    lv = np.cross(w, lu)
    return lu, lv


def light_frame(w_l, box_min, box_max, resolution: int, pad_texels: float = 1.0) -> LightFrame:
    """Fit a ``resolution`` x ``resolution`` light buffer to the box's shadow,
    with ``pad_texels`` of margin so bilinear lookups at the rim stay inside."""
    w_l = np.asarray(w_l, np.float64)
    w_l = w_l / np.linalg.norm(w_l)
    lu, lv = orthonormal_basis(w_l)
    c = box_corners(box_min, box_max)
    u, v = c @ lu, c @ lv
    res = int(resolution)
    du = (u.max() - u.min()) / max(res - 2 * pad_texels, 1.0)
    dv = (v.max() - v.min()) / max(res - 2 * pad_texels, 1.0)
    du = du if du > 0 else 1.0
    dv = dv if dv > 0 else 1.0
    return LightFrame(w_l, lu, lv, float(u.min() - pad_texels * du),
                      float(v.min() - pad_texels * dv), float(du), float(dv), res, res)


def light_texel_rays(frame: LightFrame) -> tuple[np.ndarray, np.ndarray]:
    """World-space ``(u, v)`` of every texel centre, each ``(res_v, res_u)``."""
    u = frame.u_min + (np.arange(frame.res_u) + 0.5) * frame.du
    v = frame.v_min + (np.arange(frame.res_v) + 0.5) * frame.dv
    return np.broadcast_to(u[None, :], (frame.res_v, frame.res_u)), \
        np.broadcast_to(v[:, None], (frame.res_v, frame.res_u))


def light_rays_on_slice(frame: LightFrame, h, u, v, s_i):
    """Where each light ray ``(u, v)`` crosses the plane ``dot(h, x) = s_i``.

    Solves ``u (h.lu) + v (h.lv) + tau (h.w_l) = s_i`` for ``tau`` and returns
    world ``(x, y, z)`` arrays. ``h . w_l > 0`` always (see :func:`calc_vectors`).
    """
    h = np.asarray(h)
    tau = (s_i - u * float(h @ frame.lu) - v * float(h @ frame.lv)) / float(h @ frame.w_l)
    return tuple(u * frame.lu[a] + v * frame.lv[a] + tau * frame.w_l[a] for a in range(3))


def eye_rays_on_slice(o_dot_h, d_dot_h, s_i):
    """Ray parameter ``t`` where each eye ray ``o + t d`` crosses the plane
    ``dot(h, x) = s_i``; ``o_dot_h`` and ``d_dot_h`` are per-pixel ``h . o``
    and ``h . d`` (``|h . d|`` is bounded away from 0 by the half-angle
    construction for every ray within 90 degrees of the view direction)."""
    return (s_i - o_dot_h) / d_dot_h


def project_to_light_buffer(frame: LightFrame, p_x, p_y, p_z):
    """Texel coordinates ``(tu, tv)`` (texel ``a`` centred at ``tu = a``) of world
    points in the light buffer: the orthographic projection along ``w_l``."""
    u = p_x * frame.lu[0] + p_y * frame.lu[1] + p_z * frame.lu[2]
    v = p_x * frame.lv[0] + p_y * frame.lv[1] + p_z * frame.lv[2]
    return (u - frame.u_min) / frame.du - 0.5, (v - frame.v_min) / frame.dv - 0.5
