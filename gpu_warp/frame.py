"""Frame setup of the Warp slicer (mirrors :mod:`cpu_reference.frame`).

:func:`setup_frame` (host) packs :func:`volgi.frame.setup_slicing` and the
scene's light and medium constants into a :class:`gpu_warp.geometry.FrameConsts`;
the per-pixel terms (:class:`EyeRays`: box interval as a slice range, ``h.o``
and ``h.d``, grid and light-buffer coordinates, path length per slice) and the
per-texel terms (:class:`LightTexels`) are computed on the device by
:func:`setup_eye_rays_kernel` and :func:`setup_light_texels_kernel`, in
float64 as the reference does in NumPy.
"""
from typing import Optional

import numpy as np

from volgi.camera import camera_frame
from volgi.frame import SlicingSetup, setup_slicing
from volgi.medium import GridMedium
from volgi.scene import Scene

from .device import init_warp
from .geometry import (FrameConsts, light_rays_on_slice, light_texel_rays,
                       project_to_light_buffer, slice_range)
from .rays import camera_ray, ray_box
from .sampling import world_to_grid

wp = init_warp()


class FrameStage:
    """One frame's :class:`FrameConsts` in host memory, written field by field in
    place and copied to the device in one copy (:meth:`upload`). A renderer keeps
    one per constants array it fills. Warp's struct fields cost about 4 us each to
    set here (59 a frame, with the nested structs and vectors built anew); a
    field of the staged NumPy record 0.6 us."""

    def __init__(self):
        self.host = wp.zeros(1, dtype=FrameConsts, device="cpu")
        self.view = self.host.numpy()            # shares the host array's memory
        self.camera, self.light = self.view["camera"], self.view["light"]
        #: attribute reads on the host (``fc.r_tex``, ``fc.light.du``), live
        self.consts = self.view.view(np.recarray)[0]

    def upload(self, fcs) -> None:
        """Copy the staged constants into the one-element device array ``fcs``."""
        wp.copy(fcs, self.host)


def _stage_camera(c, f) -> None:
    """:func:`gpu_warp.rays.camera_params` (float64) of the camera frame ``f``."""
    c["eye"], c["forward"], c["right"], c["up"] = f.eye, f.forward, f.right, f.up
    c["half_w"], c["half_h"] = f.half_w, f.half_h
    c["width"], c["height"], c["orthographic"] = f.width, f.height, int(f.orthographic)


def _stage_light(p, sl: SlicingSetup) -> None:
    """:class:`gpu_warp.geometry.LightFrameParams` of the slicing's light frame."""
    lf = sl.light
    p["w_l"], p["lu"], p["lv"] = lf.w_l, lf.lu, lf.lv
    p["u_min"], p["v_min"], p["du"], p["dv"] = lf.u_min, lf.v_min, lf.du, lf.dv
    p["res_u"], p["res_v"] = lf.res_u, lf.res_v


def setup_frame(scene: Scene, medium: GridMedium, n_slices: int, slice_dir=None,
                light_pass: bool = True, shadow_planes: tuple = (0.0, 1.0),
                stage: Optional[FrameStage] = None):
    """Host side of the frame setup: returns ``(consts, SlicingSetup)``, the
    constants staged in ``stage`` (a new one if None; :meth:`FrameStage.upload`
    copies them to the device) and read on the host as attributes.

    ``slice_dir`` and ``light_pass`` as :func:`volgi.frame.setup_slicing`;
    ``shadow_planes``: ``(s0, dh)`` of the swept shadow volume the eye pass
    reads (:mod:`gpu_warp.shadow_volume`), plane ``k`` at ``dot(w_l, x) = s0 + k dh``.
    Float32 fields take NumPy's rounding of the float64 values, as the reference's
    upload does.
    """
    stage = FrameStage() if stage is None else stage
    cam = camera_frame(scene.camera)
    sl = setup_slicing(scene, medium, n_slices, slice_dir, light_pass, cam.forward)
    v = stage.view
    _stage_camera(stage.camera, cam)
    _stage_light(stage.light, sl)
    v["h"], v["s_min"], v["dh"] = sl.vectors.h, sl.s_min, sl.dh
    v["n_slices"], v["front_to_back"] = int(n_slices), int(sl.vectors.front_to_back)
    v["ds_light"], v["r_tex"] = sl.ds_light, sl.blur_radius_texels
    v["bmin"], v["bmax"], v["vox"] = medium.box_min, medium.box_max, medium.voxel_size
    v["w_l32"], v["E"] = scene.light.direction, scene.light.irradiance
    v["ambient"], v["background"] = scene.light.ambient, scene.render.background
    v["albedo_const"], v["extinction"] = medium.albedo_const, medium.extinction
    tc = scene.medium.transport_colour
    v["transport"] = 1.0 - np.asarray(tc, np.float32) if tc is not None else 0.0
    em = scene.medium.emission
    v["emission_const"] = em if em is not None else 0.0
    v["surface_weight"] = float(scene.render.surface_shading)
    v["sv_s0"], v["sv_dh"] = float(shadow_planes[0]), float(shadow_planes[1])
    return stage.consts, sl


@wp.struct
class EyeRays:
    """Per-pixel terms of one frame (``P = H * W`` threads)."""

    slice_range: wp.array(dtype=wp.vec2i)   # first and last slice inside the box
    dot_h: wp.array(dtype=wp.vec2d)         # (h.o, h.d)
    g0: wp.array(dtype=wp.vec3)             # grid coordinates of the origin
    gd: wp.array(dtype=wp.vec3)             # their change per unit t
    uv: wp.array(dtype=wp.vec4)             # light-buffer (tu, tv) of the origin, and per unit t
    ds: wp.array(dtype=float)               # eye path length through one slice
    dir: wp.array(dtype=wp.vec3)            # ray direction
    dot_wl: wp.array(dtype=wp.vec2)         # (w_l.o, w_l.d): light-space depth, affine in t


@wp.struct
class LightTexels:
    """Per-texel terms of one frame (``Q = R * R`` threads)."""

    slice_range: wp.array(dtype=wp.vec2i)   # slices the texel's light ray meets inside the box
    g0: wp.array(dtype=wp.vec3)             # grid coordinates where the ray crosses s = 0
    gs: wp.array(dtype=wp.vec3)             # their change per unit s


def eye_rays(n_pixels: int, device: str) -> EyeRays:
    """Device arrays for :func:`setup_eye_rays_kernel` to fill."""
    e = EyeRays()
    e.slice_range = wp.zeros(n_pixels, dtype=wp.vec2i, device=device)
    e.dot_h = wp.zeros(n_pixels, dtype=wp.vec2d, device=device)
    e.g0, e.gd, e.dir = (wp.zeros(n_pixels, dtype=wp.vec3, device=device) for _ in range(3))
    e.uv = wp.zeros(n_pixels, dtype=wp.vec4, device=device)
    e.ds = wp.zeros(n_pixels, dtype=float, device=device)
    e.dot_wl = wp.zeros(n_pixels, dtype=wp.vec2, device=device)
    return e


def light_texels(n_texels: int, device: str) -> LightTexels:
    """Device arrays for :func:`setup_light_texels_kernel` to fill."""
    t = LightTexels()
    t.slice_range = wp.zeros(n_texels, dtype=wp.vec2i, device=device)
    t.g0, t.gs = (wp.zeros(n_texels, dtype=wp.vec3, device=device) for _ in range(2))
    return t


@wp.kernel
def setup_eye_rays_kernel(fcs: wp.array(dtype=FrameConsts), eye: EyeRays):
    """Per-pixel terms (:func:`cpu_reference.frame.setup_eye_rays`): slice
    range, ``(h.o, h.d)``, grid coordinates ``g0 + t gd``, light-buffer
    coordinates ``l0 + t ld``, eye path length per slice ``ds = dh / |h.d|``,
    direction, and ``(w_l.o, w_l.d)``."""
    p = wp.tid()
    fc = fcs[0]
    row = p // fc.camera.width
    o, d = camera_ray(fc.camera, row, p - row * fc.camera.width)
    t_near, t_far = ray_box(o, d, fc.bmin, fc.bmax)
    o_dot_h = wp.dot(o, fc.h)
    d_dot_h = wp.dot(d, fc.h)
    if wp.abs(d_dot_h) < wp.float64(1.0e-12):
        d_dot_h = wp.float64(1.0e-12)
    r = wp.vec2i(fc.n_slices, -1)
    if t_far > t_near:
        sa = o_dot_h + t_near * d_dot_h
        sb = o_dot_h + t_far * d_dot_h
        r = slice_range(fc, wp.min(sa, sb), wp.max(sa, sb))
    eye.slice_range[p] = r
    eye.dot_h[p] = wp.vec2d(o_dot_h, d_dot_h)
    eye.g0[p] = wp.vec3(world_to_grid(o, fc.bmin, fc.vox))
    eye.gd[p] = wp.vec3(wp.cw_div(d, fc.vox))
    tu, tv = project_to_light_buffer(fc.light, o)
    # the projection is affine: along o + t d the texel coordinates move by d's part
    eye.uv[p] = wp.vec4(float(tu), float(tv), float(wp.dot(d, fc.light.lu) / fc.light.du),
                        float(wp.dot(d, fc.light.lv) / fc.light.dv))
    eye.ds[p] = float(fc.dh / wp.abs(d_dot_h))
    eye.dir[p] = wp.vec3(d)
    eye.dot_wl[p] = wp.vec2(float(wp.dot(o, fc.light.w_l)), float(wp.dot(d, fc.light.w_l)))


@wp.kernel
def setup_light_texels_kernel(fcs: wp.array(dtype=FrameConsts), tex: LightTexels):
    """Per-texel terms (:func:`cpu_reference.frame.setup_light_texels`): the
    light ray of texel ``(a, b)`` crosses slice ``s`` at grid coordinates
    ``g0 + s gs`` (affine in ``s``) and is inside the box for its slice range."""
    q = wp.tid()
    fc = fcs[0]
    lf = fc.light
    b = q // lf.res_u
    u, v = light_texel_rays(lf, q - b * lf.res_u, b)
    hw = wp.dot(fc.h, lf.w_l)
    p0 = light_rays_on_slice(lf, fc.h, u, v, wp.float64(0.0))
    tex.g0[q] = wp.vec3(world_to_grid(p0, fc.bmin, fc.vox))
    tex.gs[q] = wp.vec3(wp.cw_div(lf.w_l / hw, fc.vox))
    start = p0 - wp.float64(1.0e3) * lf.w_l
    t_near, t_far = ray_box(start, lf.w_l, fc.bmin, fc.bmax)
    r = wp.vec2i(fc.n_slices, -1)
    if t_far > t_near:
        base = wp.dot(start, fc.h)
        sa = base + t_near * hw
        sb = base + t_far * hw
        r = slice_range(fc, wp.min(sa, sb), wp.max(sa, sb))
    tex.slice_range[q] = r
