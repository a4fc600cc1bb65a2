"""Frame setup shared by both backends: half vector, slice planes, light frame,
blur radius and tap pattern (``docs/ALGORITHM.md`` section 3).

The words follow the half-angle vocabulary: :func:`calc_vectors` finds the
half vector and whether the eye composites front to back; :func:`slice_planes`
spaces planes perpendicular to it in the order the light meets them;
:func:`light_frame` sets up the orthographic light buffer of a directional
light; :func:`setup_slicing` puts them together for one frame (with the slice
direction overridden for view- or light-aligned slicing, as the shadow-volume
baseline needs), with the light's path through one slice and the blur radius.
Everything here is a handful of small vectors computed once per frame in
float64 NumPy on the host; the per-pixel and per-texel arrays are made by each
backend (:func:`cpu_reference.frame.setup_frame`, :func:`gpu_warp.frame.setup_frame`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from .camera import camera_frame, cross3
from .constants import GOLDEN_ANGLE
from .medium import GridMedium
from .scene import Scene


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
    lu = cross3(a, w)
    lu /= np.linalg.norm(lu)
    lv = cross3(w, lu)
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


@dataclass(frozen=True)
class SlicingSetup:
    """The host-side constants of one frame (:func:`setup_slicing`).

    ``vectors``: the slice normal and compositing order; ``s``: ``(N,)`` slice
    offsets in light order, spacing ``dh`` along ``h`` (``s_i = s_min + (i +
    0.5) dh``); ``light``: the
    light-buffer frame; ``ds_light``: a light ray's path through one slice;
    ``blur_radius_texels``: the indirect blur radius ``ds_light tan(cone)`` in
    texels of the light buffer.
    """

    vectors: SliceVectors
    s: np.ndarray
    dh: float
    s_min: float
    light: LightFrame
    ds_light: float
    blur_radius_texels: float


def slice_vectors(scene: Scene, slice_dir=None, d_v=None) -> SliceVectors:
    """:func:`calc_vectors` for the scene's camera and light, or, with
    ``slice_dir`` given, slices perpendicular to it (view- or light-aligned);
    ``d_v``: the camera's forward vector, where the caller has its frame."""
    d_v = camera_frame(scene.camera).forward if d_v is None else d_v
    w_l = np.asarray(scene.light.direction, np.float64)
    if slice_dir is None:
        return calc_vectors(d_v, w_l)
    h = np.asarray(slice_dir, np.float64) / np.linalg.norm(slice_dir)
    return SliceVectors(h, float(h @ d_v) >= 0.0, abs(float(h @ d_v)), float(h @ w_l))


def setup_slicing(scene: Scene, medium: GridMedium, n_slices: int, slice_dir=None,
                  light_pass: bool = True, d_v=None) -> SlicingSetup:
    """Slice planes, light frame and blur radius of one frame.

    ``light_pass`` False (no light is propagated slice by slice, e.g. the eye
    pass of the shadow-volume baseline): the light's path through one slice is
    measured along the slice normal's angle to the light, ``ds / |cos_light|``,
    rather than through the light frame.
    """
    vec = slice_vectors(scene, slice_dir, d_v)
    s, dh = slice_planes(vec.h, medium.box_min, medium.box_max, n_slices)
    s_min = float((box_corners(medium.box_min, medium.box_max) @ vec.h).min())
    lf = light_frame(scene.light.direction, medium.box_min, medium.box_max,
                     scene.render.light_buffer)
    if light_pass:
        ds_light = dh / max(float(vec.h @ lf.w_l), 1e-12)
    else:
        ds_light = dh / max(abs(vec.cos_light), 1e-12)
    r = ds_light * math.tan(math.radians(scene.render.cone_angle))
    return SlicingSetup(vec, s, float(dh), s_min, lf, float(ds_light),
                        float(r / min(lf.du, lf.dv)))


# --- the blur's tap pattern ---------------------------------------------------


def tap_pattern(taps: int) -> np.ndarray:
    """``(K, 2)`` offsets in the unit disk: a Vogel (golden-angle) spiral, even in
    area. ``K = 1`` is the centre alone (no blur)."""
    if taps <= 1:
        return np.zeros((1, 2))
    k = np.arange(taps)
    r = np.sqrt((k + 0.5) / taps)
    phi = k * GOLDEN_ANGLE
    return np.stack([r * np.cos(phi), r * np.sin(phi)], axis=1)


def pattern_rotation(jitter: str, slice_index: int, res_v: int, res_u: int):
    """Rotation angle of the tap pattern: one angle per slice (``fixed``: 0,
    ``rotated``: golden-angle steps per slice) or, for ``blue_noise``, one per
    texel from interleaved gradient noise (a cheap blue-ish noise), ``(res_v, res_u)``."""
    if jitter == "fixed":
        return 0.0
    if jitter == "rotated":
        return (slice_index * GOLDEN_ANGLE) % (2.0 * math.pi)
    if jitter == "blue_noise":
        a = np.arange(res_u)[None, :] + 5.588238 * slice_index
        b = np.arange(res_v)[:, None] + 5.588238 * slice_index
        ign = np.mod(52.9829189 * np.mod(0.06711056 * a + 0.00583715 * b, 1.0), 1.0)
        return 2.0 * math.pi * ign
    raise ValueError(f"render.jitter: expected fixed, rotated or blue_noise, got {jitter!r}")
