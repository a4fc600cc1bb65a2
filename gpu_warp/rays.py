"""Camera rays and ray-box clipping as Warp functions: the one ray module of the
Warp backend.

Same pixel convention as :func:`volgi.camera.camera_rays` (the host version,
NumPy): pixel ``(row, col)`` looks through its centre, row 0 at the top
(towards ``up``), column 0 at the left; ``d_v`` points from the eye into the
scene. All ``vec3`` are world ``(x, y, z)``.

The functions are generic over the precision: the ground-truth renderers trace
float32 rays (:class:`CameraParams`), the slicer sets its frame up in float64
(:class:`CameraParams64`) as the reference does in NumPy. One body serves both;
``type(x)(value)`` makes each constant in the precision of the argument.
"""
from __future__ import annotations

from typing import Any

from volgi.camera import camera_frame
from volgi.constants import STEP_SLACK
from volgi.scene import CameraSpec

from .device import init_warp

wp = init_warp()
_SLACK = wp.constant(STEP_SLACK)


@wp.struct
class CameraParams:
    """:class:`volgi.camera.CameraFrame` in float32."""

    eye: wp.vec3
    forward: wp.vec3
    right: wp.vec3
    up: wp.vec3
    half_w: float      # tan(half fov) * aspect, or world half width (orthographic)
    half_h: float
    width: int
    height: int
    orthographic: int


@wp.struct
class CameraParams64:
    """:class:`volgi.camera.CameraFrame` in float64."""

    eye: wp.vec3d
    forward: wp.vec3d
    right: wp.vec3d
    up: wp.vec3d
    half_w: wp.float64
    half_h: wp.float64
    width: int
    height: int
    orthographic: int


def camera_params(cam: CameraSpec, dtype=wp.float32, frame=None):
    """The :func:`volgi.camera.camera_frame` of ``cam`` (or the ``frame``
    already made of it) as a Warp struct: :class:`CameraParams` (``dtype``
    float32) or :class:`CameraParams64`."""
    f = camera_frame(cam) if frame is None else frame
    c = CameraParams64() if dtype == wp.float64 else CameraParams()
    vec = wp.vec3d if dtype == wp.float64 else wp.vec3
    c.eye, c.forward, c.right, c.up = (vec(*v.tolist()) for v in (f.eye, f.forward, f.right, f.up))
    c.half_w, c.half_h = float(f.half_w), float(f.half_h)
    c.width, c.height = int(f.width), int(f.height)
    c.orthographic = 1 if f.orthographic else 0
    return c


@wp.func
def camera_ray(c: Any, row: int, col: int):
    """Origin and unit direction ``d_v`` of the ray through pixel centre
    ``(row, col)``, in the precision of ``c``."""
    half = type(c.half_w)(0.5)
    one = type(c.half_w)(1.0)
    two = type(c.half_w)(2.0)
    x = ((type(c.half_w)(col) + half) / type(c.half_w)(c.width) * two - one) * c.half_w
    y = (one - (type(c.half_w)(row) + half) / type(c.half_w)(c.height) * two) * c.half_h
    offs = x * c.right + y * c.up
    if c.orthographic != 0:
        return c.eye + offs, c.forward
    return c.eye, wp.normalize(c.forward + offs)


@wp.func
def _inverse(d: Any):
    """``1 / d``, with ``d = 0`` taken as ``1e-30`` (a huge finite slope)."""
    if d == type(d)(0.0):
        d = type(d)(1.0e-30)
    return type(d)(1.0) / d


@wp.func
def march_steps(length: float, step: float):
    """Midpoint steps over a chord (:func:`volgi.camera.march_steps`)."""
    return wp.max(int(wp.ceil(length / step - _SLACK)), 1)


@wp.func
def ray_box(o: Any, d: Any, box_min: Any, box_max: Any):
    """Slab test (:func:`volgi.camera.ray_box`): ``(t_near, t_far)`` with
    ``t_near >= 0``; a miss has ``t_near >= t_far``."""
    inv = type(d)(_inverse(d[0]), _inverse(d[1]), _inverse(d[2]))
    t0 = wp.cw_mul(box_min - o, inv)
    t1 = wp.cw_mul(box_max - o, inv)
    t_near = wp.max(wp.max(wp.min(t0[0], t1[0]), wp.min(t0[1], t1[1])), wp.min(t0[2], t1[2]))
    t_far = wp.min(wp.min(wp.max(t0[0], t1[0]), wp.max(t0[1], t1[1])), wp.max(t0[2], t1[2]))
    return wp.max(t_near, type(t_near)(0.0)), t_far
