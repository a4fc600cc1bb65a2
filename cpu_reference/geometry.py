"""Geometry of half-angle slicing, per ray (``docs/ALGORITHM.md`` section 3).

The frame's few vectors (half vector, slice planes, light frame) are set up on
the host by :mod:`volgi.frame` for both backends; the functions here place eye
and light samples on a slice and project them into the light buffer, over
arrays of rays. ``gpu_warp/geometry.py`` has the same stages per thread.
"""
from __future__ import annotations

import numpy as np

from volgi.frame import (LightFrame, SliceVectors, box_corners, calc_vectors,  # noqa: F401
                         light_frame, orthonormal_basis, slice_planes)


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


def ray_forward(d_dot_h):
    """Whether each eye ray ``o + t d`` meets the slices, taken in light order
    (increasing ``h . x``), front to back: ``h . d > 0``. Such a ray composites
    with the under operator, the others with over. Within 90 degrees of the
    view direction every ray agrees with the half-angle choice; a wide-angle
    view from inside the volume has rays of both kinds."""
    return d_dot_h > 0
