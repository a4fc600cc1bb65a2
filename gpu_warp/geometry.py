"""Geometry of half-angle slicing, per thread (mirrors :mod:`cpu_reference.geometry`).

The frame's few vectors (half vector, slice planes, light frame, camera basis)
are set up on the host by :func:`volgi.frame.setup_slicing` for both backends
and packed by :func:`gpu_warp.frame.setup_frame` into one :class:`FrameConsts`
struct that lives in a one-element device array: a captured CUDA graph reads
it at run time, so a new camera or light only rewrites a few hundred bytes and
replays the graph. The functions here place eye and light samples on a slice
and project them into the light buffer, in float64 as the reference does in
NumPy, one ray per thread.

Warp ``vec3``/``vec3d`` are world ``(x, y, z)``; grid coordinates are
``(gx, gy, gz)``, i.e. (column, row, plane) of the ``(z, y, x)`` arrays.
"""
from .device import init_warp
from .rays import CameraParams64, camera_ray

wp = init_warp()


@wp.struct
class LightFrameParams:
    """:class:`volgi.frame.LightFrame`: texel ``(a, b)`` is the light ray
    ``u_a lu + v_b lv + tau w_l`` with ``u_a = u_min + (a + 0.5) du``."""

    w_l: wp.vec3d
    lu: wp.vec3d
    lv: wp.vec3d
    u_min: wp.float64
    v_min: wp.float64
    du: wp.float64
    dv: wp.float64
    res_u: int
    res_v: int


@wp.struct
class FrameConsts:
    """Everything fixed for one frame (float64 where the reference is float64)."""

    camera: CameraParams64      # volgi.camera.camera_frame
    # slices (volgi.frame.calc_vectors, slice_planes): s_i = s_min + (i + 0.5) dh
    h: wp.vec3d
    s_min: wp.float64
    dh: wp.float64              # spacing of the slice planes along h
    n_slices: int
    front_to_back: int
    light: LightFrameParams     # volgi.frame.light_frame
    ds_light: float             # a light ray's path through one slice
    r_tex: wp.float64           # indirect blur radius in texels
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
    transport: wp.vec3          # 1 - transport colour
    emission_const: wp.vec3
    surface_weight: float
    # shadow-volume lookup: plane k of the swept volume at dot(w_l, x) = sv_s0 + k sv_dh
    sv_s0: float
    sv_dh: float


@wp.func
def slice_offset(fc: FrameConsts, i: int):
    """Offset ``s_i`` of slice ``i`` (``dot(h, x) = s_i``), as
    :func:`volgi.frame.slice_planes` lays them out."""
    return fc.s_min + (wp.float64(i) + wp.float64(0.5)) * fc.dh


@wp.func
def slice_range(fc: FrameConsts, lo: wp.float64, hi: wp.float64):
    """First and last slice ``i`` with ``lo <= s_i <= hi``; empty range
    ``(n, -1)`` when none."""
    n = fc.n_slices
    if not (hi >= lo):
        return wp.vec2i(n, -1)
    i0 = int(wp.max(wp.float64(0.0), wp.min(wp.float64(n),
                                            wp.ceil((lo - fc.s_min) / fc.dh - wp.float64(0.5)))))
    while i0 > 0 and slice_offset(fc, i0 - 1) >= lo:
        i0 = i0 - 1
    while i0 < n and slice_offset(fc, i0) < lo:
        i0 = i0 + 1
    i1 = int(wp.max(wp.float64(-1.0), wp.min(wp.float64(n - 1),
                                             wp.floor((hi - fc.s_min) / fc.dh - wp.float64(0.5)))))
    while i1 < n - 1 and slice_offset(fc, i1 + 1) <= hi:
        i1 = i1 + 1
    while i1 >= 0 and slice_offset(fc, i1) > hi:
        i1 = i1 - 1
    return wp.vec2i(i0, i1)


@wp.func
def light_texel_rays(lf: LightFrameParams, a: int, b: int):
    """World-space ``(u, v)`` of the centre of texel ``(a, b)``."""
    u = lf.u_min + (wp.float64(a) + wp.float64(0.5)) * lf.du
    v = lf.v_min + (wp.float64(b) + wp.float64(0.5)) * lf.dv
    return u, v


@wp.func
def light_rays_on_slice(lf: LightFrameParams, h: wp.vec3d, u: wp.float64, v: wp.float64,
                        s_i: wp.float64):
    """Where the light ray ``(u, v)`` crosses the plane ``dot(h, x) = s_i``:
    ``u (h.lu) + v (h.lv) + tau (h.w_l) = s_i`` solved for ``tau``."""
    tau = (s_i - u * wp.dot(h, lf.lu) - v * wp.dot(h, lf.lv)) / wp.dot(h, lf.w_l)
    return u * lf.lu + v * lf.lv + tau * lf.w_l


@wp.func
def eye_rays_on_slice(o_dot_h: wp.float64, d_dot_h: wp.float64, s_i: wp.float64):
    """Ray parameter ``t`` where the eye ray ``o + t d`` crosses ``dot(h, x) = s_i``."""
    return (s_i - o_dot_h) / d_dot_h


@wp.func
def project_to_light_buffer(lf: LightFrameParams, p: wp.vec3d):
    """Texel coordinates ``(tu, tv)`` (texel ``a`` centred at ``tu = a``) of the
    world point ``p``: the orthographic projection along ``w_l``."""
    tu = (wp.dot(p, lf.lu) - lf.u_min) / lf.du - wp.float64(0.5)
    tv = (wp.dot(p, lf.lv) - lf.v_min) / lf.dv - wp.float64(0.5)
    return tu, tv


@wp.func
def pixel_cosine_terms(fc: FrameConsts, p: int):
    """``(mu, 1 - mu, 1 + mu)`` of pixel ``p``'s ray, ``mu = dot(w_l, -d)``: the
    last two from the float64 directions, without cancellation, before
    anything is rounded to float32 (:func:`cpu_reference.phase.cosine_terms`)."""
    row = p // fc.camera.width
    o, d = camera_ray(fc.camera, row, p - row * fc.camera.width)
    s = fc.light.w_l + d
    t = fc.light.w_l - d
    one_minus_mu = wp.float64(0.5) * wp.dot(s, s)
    one_plus_mu = wp.float64(0.5) * wp.dot(t, t)
    mu = wp.clamp(wp.float64(0.5) * (one_plus_mu - one_minus_mu), wp.float64(-1.0),
                  wp.float64(1.0))
    return float(mu), float(one_minus_mu), float(one_plus_mu)


@wp.func
def ray_forward(dot_h: wp.vec2d):
    """1 where the eye ray ``o + t d`` meets the slices, taken in light order,
    front to back (``h . d > 0``), else 0: the compositing operator per ray
    (:func:`cpu_reference.geometry.ray_forward`)."""
    if dot_h[1] > wp.float64(0.0):
        return 1
    return 0
