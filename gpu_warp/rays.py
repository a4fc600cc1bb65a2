"""Camera rays and ray-box clipping as Warp functions.

Same pixel convention as :func:`volgi.camera.camera_rays`: pixel
``(row, col)`` looks through its centre, row 0 at the top (towards ``up``),
column 0 at the left; ``d_v`` points from the eye into the scene. All ``vec3``
are world ``(x, y, z)``.
"""
from __future__ import annotations

from volgi.camera import camera_frame
from volgi.scene import CameraSpec

from .device import init_warp

wp = init_warp()


@wp.struct
class CameraParams:
    eye: wp.vec3
    forward: wp.vec3
    right: wp.vec3
    up: wp.vec3
    half_w: float      # tan(half fov) * aspect, or world half width (orthographic)
    half_h: float
    width: int
    height: int
    orthographic: int


def camera_params(cam: CameraSpec) -> CameraParams:
    """The :func:`volgi.camera.camera_frame` of ``cam`` as a Warp struct."""
    f = camera_frame(cam)
    c = CameraParams()
    c.eye = wp.vec3(*f.eye.tolist())
    c.forward = wp.vec3(*f.forward.tolist())
    c.right = wp.vec3(*f.right.tolist())
    c.up = wp.vec3(*f.up.tolist())
    c.half_w, c.half_h = float(f.half_w), float(f.half_h)
    c.width, c.height = int(f.width), int(f.height)
    c.orthographic = 1 if f.orthographic else 0
    return c


@wp.func
def camera_ray(c: CameraParams, row: int, col: int):
    """Origin and unit direction ``d_v`` of the ray through pixel centre ``(row, col)``."""
    x = ((float(col) + 0.5) / float(c.width) * 2.0 - 1.0) * c.half_w
    y = (1.0 - (float(row) + 0.5) / float(c.height) * 2.0) * c.half_h
    offs = x * c.right + y * c.up
    if c.orthographic != 0:
        return c.eye + offs, c.forward
    return c.eye, wp.normalize(c.forward + offs)


@wp.func
def _inv(d: float):
    if d == 0.0:
        return 1.0e30
    return 1.0 / d


@wp.func
def ray_box(o: wp.vec3, d: wp.vec3, box_min: wp.vec3, box_max: wp.vec3):
    """Slab test: ``(t_near, t_far)`` with ``t_near >= 0``; a miss has
    ``t_near >= t_far``."""
    inv = wp.vec3(_inv(d[0]), _inv(d[1]), _inv(d[2]))
    t0 = wp.cw_mul(box_min - o, inv)
    t1 = wp.cw_mul(box_max - o, inv)
    t_near = wp.max(wp.max(wp.min(t0[0], t1[0]), wp.min(t0[1], t1[1])), wp.min(t0[2], t1[2]))
    t_far = wp.min(wp.min(wp.max(t0[0], t1[0]), wp.max(t0[1], t1[1])), wp.max(t0[2], t1[2]))
    return wp.max(t_near, 0.0), t_far
