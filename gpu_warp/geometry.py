"""Geometry of half-angle slicing for the Warp slicer (mirrors
:mod:`cpu_reference.geometry` and the per-pixel part of
:func:`cpu_reference.slicer.setup_frame`).

The per-frame constants (half vector, slice planes, light frame, camera basis)
are a handful of float64 vectors computed on the host *by the reference's own
functions* (:func:`cpu_reference.geometry.calc_vectors`, ``slice_planes``,
``light_frame``, :func:`volgi.camera.camera_frame`), so the two backends cannot
drift. They are packed into one :class:`FrameConsts` struct that lives in a
one-element device array: a captured CUDA graph reads it at run time, so a new
camera or light only rewrites 300-odd bytes and replays the graph.

The per-pixel and per-texel terms (ray origin and direction, box interval,
first and last slice, grid and light-buffer coordinates) are computed by
:func:`setup_frame_kernel` and :func:`setup_light_texels_kernel` in float64,
as the reference does in NumPy.

Warp ``vec3``/``vec3d`` are world ``(x, y, z)``; grid coordinates are
``(gx, gy, gz)``, i.e. (column, row, plane) of the ``(z, y, x)`` arrays.
"""
import math

import numpy as np

from volgi.camera import camera_frame
from volgi.frame import SliceVectors, box_corners, calc_vectors, light_frame, slice_planes

from .device import init_warp

wp = init_warp()


@wp.struct
class FrameConsts:
    """Everything fixed for one frame (float64 where the reference is float64)."""

    # camera (volgi.camera.camera_frame)
    eye: wp.vec3d
    forward: wp.vec3d
    right: wp.vec3d
    up: wp.vec3d
    half_w: wp.float64
    half_h: wp.float64
    width: int
    height: int
    ortho: int
    # slices (calc_vectors, slice_planes)
    h: wp.vec3d
    s_min: wp.float64
    dh: wp.float64
    n_slices: int
    front_to_back: int
    # light frame (light_frame)
    w_l: wp.vec3d
    lu: wp.vec3d
    lv: wp.vec3d
    u_min: wp.float64
    v_min: wp.float64
    du: wp.float64
    dv: wp.float64
    res_u: int
    res_v: int
    ds_light: float
    r_tex: wp.float64          # indirect blur radius in texels
    # box
    bmin: wp.vec3d
    bmax: wp.vec3d
    vox: wp.vec3d
    # light and medium constants (float32, as the reference uploads them)
    w_l32: wp.vec3
    E: wp.vec3
    ambient: wp.vec3
    background: wp.vec3
    albedo_const: wp.vec3
    extinction: wp.vec3
    transport: wp.vec3         # 1 - transport colour
    emission_const: wp.vec3
    g_ref: float
    surface_weight: float
    # shadow-volume lookup: plane k of the swept volume at dot(w_l, x) = sv_s0 + k sv_dh
    sv_s0: float
    sv_dh: float


def _v64(x):
    x = np.asarray(x, np.float64)
    return wp.vec3d(float(x[0]), float(x[1]), float(x[2]))


def _v32(x):
    x = np.asarray(x, np.float32)
    return wp.vec3(float(x[0]), float(x[1]), float(x[2]))


def frame_consts(scene, medium, n_slices: int, slice_dir=None, with_light: bool = True):
    """Host side of ``setup_frame``: returns ``(FrameConsts, SliceVectors, s)``
    with ``s`` the ``(N,)`` float64 slice offsets (light order)."""
    cam = scene.camera
    cf = camera_frame(cam)
    w_l = np.asarray(scene.light.direction, np.float64)
    vec = calc_vectors(cf.forward, w_l)
    if slice_dir is not None:
        h = np.asarray(slice_dir, np.float64) / np.linalg.norm(slice_dir)
        vec = SliceVectors(h, float(h @ cf.forward) >= 0.0, abs(float(h @ cf.forward)),
                           float(h @ w_l))
    s, dh = slice_planes(vec.h, medium.box_min, medium.box_max, n_slices)
    fc = FrameConsts()
    fc.eye, fc.forward, fc.right, fc.up = (_v64(cf.eye), _v64(cf.forward), _v64(cf.right),
                                           _v64(cf.up))
    fc.half_w, fc.half_h = float(cf.half_w), float(cf.half_h)
    fc.width, fc.height, fc.ortho = int(cf.width), int(cf.height), int(cf.orthographic)
    fc.h = _v64(vec.h)
    # s_min exactly as slice_planes finds it, so s_min + (i + 0.5) dh is its s[i]
    fc.s_min = float((box_corners(medium.box_min, medium.box_max) @ vec.h).min())
    fc.dh = float(dh)
    fc.n_slices = int(n_slices)
    fc.front_to_back = int(vec.front_to_back)
    ds_light = dh / max(abs(vec.cos_light), 1e-12)
    res = int(scene.render.light_buffer)
    lf = light_frame(w_l, medium.box_min, medium.box_max, res)
    fc.w_l, fc.lu, fc.lv = _v64(lf.w_l), _v64(lf.lu), _v64(lf.lv)
    fc.u_min, fc.v_min, fc.du, fc.dv = lf.u_min, lf.v_min, lf.du, lf.dv
    fc.res_u, fc.res_v = lf.res_u, lf.res_v
    if with_light:
        ds_light = dh / max(float(vec.h @ lf.w_l), 1e-12)
    fc.ds_light = float(ds_light)
    r = ds_light * math.tan(math.radians(scene.render.cone_angle))
    fc.r_tex = float(r / min(lf.du, lf.dv))
    fc.bmin, fc.bmax = _v64(medium.box_min), _v64(medium.box_max)
    fc.vox = _v64(medium.voxel_size)
    fc.w_l32 = _v32(scene.light.direction)
    fc.E = _v32(scene.light.irradiance)
    fc.ambient = _v32(scene.light.ambient)
    fc.background = _v32(scene.render.background)
    fc.albedo_const = _v32(medium.albedo_const)
    fc.extinction = _v32(medium.extinction)
    tc = scene.medium.transport_colour
    fc.transport = _v32(1.0 - np.asarray(tc, np.float32)) if tc is not None else _v32((0, 0, 0))
    em = scene.medium.emission
    fc.emission_const = _v32(em if em is not None else (0, 0, 0))
    fc.g_ref = 1.0
    fc.surface_weight = float(scene.render.surface_shading)
    fc.sv_s0, fc.sv_dh = 0.0, 1.0
    return fc, vec, s, lf


@wp.func
def ray_box(o: wp.vec3d, d: wp.vec3d, bmin: wp.vec3d, bmax: wp.vec3d):
    """Slab test (:func:`volgi.camera.ray_box`): ``(t_near, t_far)``, ``t_near >= 0``."""
    t_near = wp.float64(-1.0e300)
    t_far = wp.float64(1.0e300)
    for a in range(3):
        da = d[a]
        if da == wp.float64(0.0):
            da = wp.float64(1.0e-30)
        inv = wp.float64(1.0) / da
        t0 = (bmin[a] - o[a]) * inv
        t1 = (bmax[a] - o[a]) * inv
        t_near = wp.max(t_near, wp.min(t0, t1))
        t_far = wp.min(t_far, wp.max(t0, t1))
    return wp.vec2d(wp.max(t_near, wp.float64(0.0)), t_far)


@wp.func
def slice_range(fc: FrameConsts, lo: wp.float64, hi: wp.float64):
    """First and last slice ``i`` with ``lo <= s_i <= hi`` (``s_i = s_min +
    (i + 0.5) dh``, as :func:`cpu_reference.geometry.slice_planes`); empty
    range ``(n, -1)`` when none."""
    n = fc.n_slices
    if not (hi >= lo):
        return wp.vec2i(n, -1)
    half = wp.float64(0.5)
    i0 = int(wp.max(wp.float64(0.0), wp.min(wp.float64(n), wp.ceil((lo - fc.s_min) / fc.dh - half))))
    while i0 > 0 and fc.s_min + (wp.float64(i0 - 1) + half) * fc.dh >= lo:
        i0 = i0 - 1
    while i0 < n and fc.s_min + (wp.float64(i0) + half) * fc.dh < lo:
        i0 = i0 + 1
    i1 = int(wp.max(wp.float64(-1.0), wp.min(wp.float64(n - 1), wp.floor((hi - fc.s_min) / fc.dh - half))))
    while i1 < n - 1 and fc.s_min + (wp.float64(i1 + 1) + half) * fc.dh <= hi:
        i1 = i1 + 1
    while i1 >= 0 and fc.s_min + (wp.float64(i1) + half) * fc.dh > hi:
        i1 = i1 - 1
    return wp.vec2i(i0, i1)


@wp.func
def camera_ray(fc: FrameConsts, row: int, col: int):
    """Origin and unit direction of pixel ``(row, col)`` (:func:`volgi.camera.camera_rays`)."""
    x = ((wp.float64(col) + wp.float64(0.5)) / wp.float64(fc.width) * wp.float64(2.0)
         - wp.float64(1.0)) * fc.half_w
    y = (wp.float64(1.0) - (wp.float64(row) + wp.float64(0.5)) / wp.float64(fc.height)
         * wp.float64(2.0)) * fc.half_h
    offs = x * fc.right + y * fc.up
    o = fc.eye
    d = fc.forward
    if fc.ortho != 0:
        o = fc.eye + offs
    else:
        d = fc.forward + offs
        d = d / wp.sqrt(wp.dot(d, d))
    return o, d


@wp.kernel
def setup_frame_kernel(fcs: wp.array(dtype=FrameConsts),
                       pix_range: wp.array(dtype=wp.vec2i), pix_oh: wp.array(dtype=wp.vec2d),
                       pix_g0: wp.array(dtype=wp.vec3), pix_gd: wp.array(dtype=wp.vec3),
                       pix_l: wp.array(dtype=wp.vec4), pix_ds: wp.array(dtype=float),
                       pix_dir: wp.array(dtype=wp.vec3), pix_wl: wp.array(dtype=wp.vec2)):
    """Per-pixel terms of ``setup_frame``: slice range, ``(h.o, h.d)``, grid
    coordinates ``g0 + t gd``, light-buffer coordinates ``l0 + t ld``, eye path
    length per slice ``ds = dh / |h.d|``, direction, and ``(w_l.o, w_l.d)``."""
    p = wp.tid()
    fc = fcs[0]
    row = p // fc.width
    col = p - row * fc.width
    o, d = camera_ray(fc, row, col)
    tt = ray_box(o, d, fc.bmin, fc.bmax)
    oh = wp.dot(o, fc.h)
    dh_ = wp.dot(d, fc.h)
    if wp.abs(dh_) < wp.float64(1.0e-12):
        dh_ = wp.float64(1.0e-12)
    r = wp.vec2i(fc.n_slices, -1)
    if tt[1] > tt[0]:
        sa = oh + tt[0] * dh_
        sb = oh + tt[1] * dh_
        r = slice_range(fc, wp.min(sa, sb), wp.max(sa, sb))
    pix_range[p] = r
    pix_oh[p] = wp.vec2d(oh, dh_)
    g0 = wp.vec3d(0.0, 0.0, 0.0)
    gd = wp.vec3d(0.0, 0.0, 0.0)
    for a in range(3):
        g0[a] = (o[a] - fc.bmin[a]) / fc.vox[a] - wp.float64(0.5)
        gd[a] = d[a] / fc.vox[a]
    pix_g0[p] = wp.vec3(g0)
    pix_gd[p] = wp.vec3(gd)
    l0u = (wp.dot(o, fc.lu) - fc.u_min) / fc.du - wp.float64(0.5)
    l0v = (wp.dot(o, fc.lv) - fc.v_min) / fc.dv - wp.float64(0.5)
    pix_l[p] = wp.vec4(float(l0u), float(l0v), float(wp.dot(d, fc.lu) / fc.du),
                       float(wp.dot(d, fc.lv) / fc.dv))
    pix_ds[p] = float(fc.dh / wp.abs(dh_))
    pix_dir[p] = wp.vec3(d)
    pix_wl[p] = wp.vec2(float(wp.dot(o, fc.w_l)), float(wp.dot(d, fc.w_l)))


@wp.kernel
def setup_light_texels_kernel(fcs: wp.array(dtype=FrameConsts), tex_range: wp.array(dtype=wp.vec2i),
                              tex_g0: wp.array(dtype=wp.vec3), tex_gs: wp.array(dtype=wp.vec3)):
    """Per-texel terms: the light ray of texel ``(a, b)`` crosses slice ``s``
    at grid coordinates ``g0 + s gs`` (affine in ``s``) and is inside the box
    for slices ``tex_range``."""
    q = wp.tid()
    fc = fcs[0]
    b = q // fc.res_u
    a = q - b * fc.res_u
    u = fc.u_min + (wp.float64(a) + wp.float64(0.5)) * fc.du
    v = fc.v_min + (wp.float64(b) + wp.float64(0.5)) * fc.dv
    hw = wp.dot(fc.h, fc.w_l)
    tau0 = -(u * wp.dot(fc.h, fc.lu) + v * wp.dot(fc.h, fc.lv)) / hw
    p0 = u * fc.lu + v * fc.lv + tau0 * fc.w_l
    g0 = wp.vec3d(0.0, 0.0, 0.0)
    gs = wp.vec3d(0.0, 0.0, 0.0)
    for k in range(3):
        g0[k] = (p0[k] - fc.bmin[k]) / fc.vox[k] - wp.float64(0.5)
        gs[k] = fc.w_l[k] / hw / fc.vox[k]
    tex_g0[q] = wp.vec3(g0)
    tex_gs[q] = wp.vec3(gs)
    start = p0 - wp.float64(1.0e3) * fc.w_l
    tt = ray_box(start, fc.w_l, fc.bmin, fc.bmax)
    r = wp.vec2i(fc.n_slices, -1)
    if tt[1] > tt[0]:
        base = wp.dot(start, fc.h)
        sa = base + tt[0] * hw
        sb = base + tt[1] * hw
        r = slice_range(fc, wp.min(sa, sb), wp.max(sa, sb))
    tex_range[q] = r
