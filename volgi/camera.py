"""Camera rays in the spec's conventions (``docs/ALGORITHM.md`` section 2).

Pixel ``(row, col)`` looks through its centre; row 0 is at the top (the
camera's ``up`` points there) and column 0 at the left. ``d_v`` points from the
eye into the scene. All vectors are world ``(x, y, z)``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .constants import STEP_SLACK
from .scene import CameraSpec


@dataclass(frozen=True)
class CameraFrame:
    """Orthonormal camera basis and the image-plane half extents.

    For a perspective camera ``half_h``/``half_w`` are tangents of the half
    field of view; for an orthographic one they are world half extents.
    """

    eye: np.ndarray      # (3,) x, y, z
    forward: np.ndarray  # (3,) unit, into the scene
    right: np.ndarray    # (3,) unit, towards column W-1
    up: np.ndarray       # (3,) unit, towards row 0
    half_w: float
    half_h: float
    width: int
    height: int
    orthographic: bool


def cross3(a, b) -> np.ndarray:
    """``a x b`` of two 3-vectors, the products and differences of ``np.cross``
    (equal to it bit for bit) without its axis handling, which costs a frame
    set-up more than the rest of its arithmetic."""
    a0, a1, a2 = (float(v) for v in a)
    b0, b1, b2 = (float(v) for v in b)
    return np.array((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0))


def camera_frame(cam: CameraSpec) -> CameraFrame:
    eye = np.asarray(cam.position, dtype=np.float64)
    forward = np.asarray(cam.target, dtype=np.float64) - eye
    forward /= np.linalg.norm(forward)
    right = cross3(forward, cam.up)
    right /= np.linalg.norm(right)
    up = cross3(right, forward)
    aspect = cam.width / cam.height
    if cam.type == "orthographic":
        half_h = 0.5 * cam.extent
    else:
        half_h = math.tan(math.radians(cam.fov) * 0.5)
    return CameraFrame(eye, forward, right, up, half_h * aspect, half_h,
                       cam.width, cam.height, cam.type == "orthographic")


def camera_rays(cam: CameraSpec) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel ray origins and unit directions, each ``(H, W, 3)`` float64."""
    f = camera_frame(cam)
    x = ((np.arange(f.width) + 0.5) / f.width * 2.0 - 1.0) * f.half_w    # (W,)
    y = (1.0 - (np.arange(f.height) + 0.5) / f.height * 2.0) * f.half_h  # (H,)
    offs = x[None, :, None] * f.right + y[:, None, None] * f.up          # (H, W, 3)
    if f.orthographic:
        origins = f.eye + offs
        dirs = np.broadcast_to(f.forward, offs.shape).copy()
    else:
        origins = np.broadcast_to(f.eye, offs.shape).copy()
        dirs = f.forward + offs
        dirs /= np.linalg.norm(dirs, axis=-1, keepdims=True)
    return origins, dirs


def march_steps(length, step):
    """Midpoint steps over chords ``length`` (array): ``ceil(length / step -
    STEP_SLACK)``, at least 1 (``gpu_warp.raymarch.march_steps`` is the twin)."""
    n = np.ceil(np.asarray(length, np.float64) / step - STEP_SLACK)
    return np.maximum(n, 1).astype(np.int64)


def ray_box(origins: np.ndarray, dirs: np.ndarray, box_min, box_max):
    """Slab test: ``(t_near, t_far)`` per ray, ``t_near >= 0`` (camera inside the
    box starts at 0); rays that miss get ``t_near > t_far``."""
    bmin = np.asarray(box_min, dtype=np.float64)
    bmax = np.asarray(box_max, dtype=np.float64)
    # components under 1e-30 (0, or a denormal left by normalising a direction
    # such as (1e-320, -1, 0)) count as 1e-30: 1 / d stays finite (no overflow
    # warning, no 0 * inf = NaN below) and the slab is as good as parallel
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / np.where(np.abs(dirs) < 1e-30, np.copysign(1e-30, dirs), dirs)
    t0 = (bmin - origins) * inv
    t1 = (bmax - origins) * inv
    t_near = np.maximum(np.minimum(t0, t1).max(axis=-1), 0.0)
    t_far = np.maximum(t0, t1).min(axis=-1)
    return t_near, t_far
