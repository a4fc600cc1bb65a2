"""Half-angle slicing in Warp: the stages of :mod:`cpu_reference.slicer` as kernels.

Read side by side with ``cpu_reference/``: every stage has the same name in
the file of the same name (Warp: a ``@wp.func`` of that name, or a kernel
``<name>_kernel``, built by a ``make_*`` factory when it is specialised):

- ``frame.py``: ``setup_frame`` (host, :class:`gpu_warp.geometry.FrameConsts`),
  ``setup_eye_rays_kernel`` (per pixel), ``setup_light_texels_kernel`` (per texel);
- ``slicer.py``: ``draw_slice`` (one pixel of one slice), run by
  ``draw_slice_kernel`` (version 1) and ``draw_slices_kernel`` (version 2);
- ``light_buffer.py``: ``draw_slice_light_view_kernel`` (one texel of one
  slice), ``draw_slice_light_view_direct``, ``blur_light_buffer`` (while
  propagating and at lookup), ``sweep_light_buffer_kernel``, ``lookup_indirect``;
- ``compositing.py``: ``composite_under``, ``composite_over``,
  ``composite_result`` and ``composite_result_kernel``.

Kernel versions (numbered as llm.c numbers its kernels; every version is
validated against the reference before it is timed):

1. *naive port*: per slice, ``draw_slice_kernel`` then
   ``draw_slice_light_view_kernel`` with two ping-pong light buffers, the eye
   buffer in memory. This is the version that records the stage trace.
2. *sweep*: the direct light of texel ``q`` at slice ``i`` depends only on
   texel ``q``'s own light ray, so ``sweep_light_buffer_kernel`` (one thread
   per texel, all slices) writes the light reaching every slice into a
   ``(N + 1, R*R, C)`` light volume; with multiple scattering (the blur needs
   neighbours) the light volume is filled by per-slice
   ``draw_slice_light_view_kernel`` launches instead (slot ``i`` -> ``i+1``).
   Then ``draw_slices_kernel`` (one thread per pixel, all slices) keeps the
   eye accumulation in registers. The numbers are those of version 1 (same
   per-sample functions), only the loop order changes.
3. *scan and fused slices*: the light volume's direct light as a chunked scan
   along each light ray (:mod:`gpu_warp.light_scan`; ``two_stream``'s solve:
   :mod:`gpu_warp.two_stream_scan`), the indirect light ``S`` slices per launch
   (:mod:`gpu_warp.light_fused`); eye pass of version 2.

Specialisation: every kernel is built by the ``make_*`` factory of its stage
from a :class:`gpu_warp.kernel_spec.KernelSpec` and cached by it (see
:mod:`gpu_warp.kernel_spec`).

On CUDA, the whole frame (setup, light and eye passes, per-slice loop
included) is captured once as a CUDA graph (``wp.ScopedCapture``) and
replayed; the frame constants live in a device array the graph reads, so a
moving camera or light only rewrites them (:class:`HalfAngleRenderer`).
"""
import math
from typing import Optional

import numpy as np

from volgi.features import Features
from volgi.medium import GridMedium
from volgi.models import PARAMS, build_key, has_params, model_params
from volgi.scene import Scene

from .compositing import (composite_over, composite_result, composite_under,
                          make_composite_result_kernel, make_eye_buffer_access)
from .device import init_warp
from .frame import (EyeRays, FrameStage, eye_rays, light_texels, setup_eye_rays_kernel,
                    setup_frame, setup_light_texels_kernel)
from .geometry import (FrameConsts, eye_rays_on_slice, pixel_cosine_terms, ray_forward,
                       slice_offset)
from .kernel_spec import (Emission, KernelSpec, ModelParams, build_once, buffer_dtype,
                          kernel_spec, modelled)
from .light_buffer import TapTables
from .light_pass import LightPass
from .medium_grid import MediumGrid, sigma_sampler
from .frame_image import DeviceImage
from .resident import resident_for
from .methods import StageRecorder, render_with_renderer, unchecked_frame
from .phase import PhaseParams, phase_eval_terms, phase_params
from .sampling import make_sample_albedo, sample_sigma, trilinear
from .shading import P_INDIRECT, surface_shading
from .transfer import make_slice_opacity

wp = init_warp()

@build_once
def make_draw_slice(k: KernelSpec):
    """Build ``draw_slice``: one eye sample of :func:`cpu_reference.slicer.draw_slice`."""
    LDT = k.light_dtype
    slice_opacity = make_slice_opacity(k.eye_chromatic)
    sample_albedo = make_sample_albedo(k.het_albedo)
    direct = k.light_model.direct(k)
    in_scattered = k.light_model.in_scattered(k)
    scatters = k.scattering and not k.emission_absorption

    @wp.func
    def draw_slice(fc: FrameConsts, mp: ModelParams, i: int, slot: int, t: float, g: wp.vec3,
                   ds: float, uv: wp.vec4, dot_wl: wp.vec2, d: wp.vec3, p_phase: float,
                   phase_table: wp.array2d(dtype=float), p: int, forward: int,
                   sigma: k.sigma_type, medium: MediumGrid, D: wp.array3d(dtype=LDT),
                   I: wp.array3d(dtype=LDT), tap_lookup: wp.array3d(dtype=float),
                   volume: wp.array3d(dtype=wp.vec3), C: wp.vec3, T: wp.vec3):
        """Sample slice ``i`` at ray parameter ``t`` (grid coordinates ``g``),
        shade with the light that reached the slice (slot ``slot``), composite
        into the eye buffer ``(C, T)``; returns the new ``(C, T)``. ``uv``:
        light-buffer coordinates of the ray at ``t = 0`` and their change per
        unit ``t``; ``dot_wl``: ``(w_l.o, w_l.d)``; ``p``: the pixel (its row of
        the light model's ``phase_table``); ``volume``: the light model's 3-D
        grid (:class:`gpu_warp.kernel_spec.LightSlots`)."""
        sig = sample_sigma(sigma, g[0], g[1], g[2])
        alpha = slice_opacity(sig, ds, fc.extinction)
        albedo = sample_albedo(medium.albedo, fc.albedo_const, g)
        s = wp.vec3(0.0)
        if wp.static(k.emission_absorption):
            # local colour only: unshadowed light, sun and ambient, scattered isotropically
            s = wp.cw_mul(albedo, fc.E * P_INDIRECT + fc.ambient)
        if wp.static(scatters):
            tu = uv[0] + t * uv[2]
            tv = uv[1] + t * uv[3]
            L_direct = direct(fc, D, slot, t, tu, tv, dot_wl)
            s_vol = in_scattered(fc, mp, D, I, slot, i, tu, tv, L_direct, albedo, p_phase,
                                 phase_table, p, tap_lookup, g, volume)
            s = wp.cw_mul(wp.cw_mul(albedo, fc.E), s_vol)
            if wp.static(k.ambient):
                s = s + wp.cw_mul(albedo, fc.ambient)
            if wp.static(k.surfaces):
                s = surface_shading(trilinear(medium.grad, g[0], g[1], g[2]), medium.g_ref,
                                    fc.w_l32, d, albedo, fc.E, L_direct, fc.surface_weight, s,
                                    fc.ambient)
        if wp.static(k.emission == Emission.GRID):
            s = s + trilinear(medium.emission, g[0], g[1], g[2])
        if wp.static(k.emission == Emission.CONSTANT):
            s = s + fc.emission_const
        c = wp.cw_mul(alpha, s)                                        # premultiplied
        C_new = C
        T_new = T
        # per ray: a ray that meets the slices (light order) front to back
        # composites under; one that meets them back to front (a wide-angle
        # view from inside the volume) composites over
        if forward != 0:
            C_new, T_new = composite_under(C, T, c, alpha)
        else:
            C_new, T_new = composite_over(C, T, c, alpha)
        return C_new, T_new

    return draw_slice


@build_once
def make_pixel_phase(anisotropic: bool):
    """Build ``pixel_phase``: the phase value of pixel ``p``'s ray (isotropic: a constant)."""

    @wp.func
    def pixel_phase(fc: FrameConsts, phase: PhaseParams, p: int):
        if wp.static(anisotropic):
            mu, one_minus_mu, one_plus_mu = pixel_cosine_terms(fc, p)
            return phase_eval_terms(phase, mu, one_minus_mu, one_plus_mu)
        return P_INDIRECT

    return pixel_phase


@build_once
def make_draw_slice_kernel(k: KernelSpec):
    """Build ``draw_slice_kernel`` (version 1): the eye pass of one slice."""
    LDT, EDT = k.light_dtype, k.eye_dtype
    draw_slice = make_draw_slice(k)
    pixel_phase = make_pixel_phase(k.anisotropic)
    load_eye_buffer, store_eye_buffer = make_eye_buffer_access(k)

    @wp.kernel(enable_backward=False, module="unique")
    def draw_slice_kernel(fcs: wp.array(dtype=FrameConsts), phase: PhaseParams, slice_i: int,
                          read_slot: int, sigma: k.sigma_type, medium: MediumGrid, eye: EyeRays,
                          D: wp.array3d(dtype=LDT), I: wp.array3d(dtype=LDT),
                          tap_lookup: wp.array3d(dtype=float), models: wp.array(dtype=ModelParams),
                          phase_table: wp.array2d(dtype=float),
                          volume: wp.array3d(dtype=wp.vec3),
                          C: wp.array2d(dtype=EDT), T: wp.array2d(dtype=EDT)):
        """Eye pass of slice ``slice_i``: one thread per pixel, eye buffer
        ``(C, T)`` read and written in memory."""
        p = wp.tid()
        rng = eye.slice_range[p]
        if slice_i < rng[0] or slice_i > rng[1]:
            return
        fc = fcs[0]
        dot_h = eye.dot_h[p]
        t = float(eye_rays_on_slice(dot_h[0], dot_h[1], slice_offset(fc, slice_i)))
        Cv, Tv = load_eye_buffer(C, T, p)
        Cv, Tv = draw_slice(fc, models[0], slice_i, read_slot, t, eye.g0[p] + t * eye.gd[p],
                            eye.ds[p], eye.uv[p], eye.dot_wl[p], eye.dir[p],
                            pixel_phase(fc, phase, p), phase_table, p, ray_forward(dot_h),
                            sigma, medium, D, I, tap_lookup, volume, Cv, Tv)
        store_eye_buffer(C, T, p, Cv, Tv)

    return draw_slice_kernel


@build_once
def make_draw_slices_kernel(k: KernelSpec):
    """Build ``draw_slices_kernel`` (version 2): the eye pass of every slice."""
    LDT = k.light_dtype
    draw_slice = make_draw_slice(k)
    pixel_phase = make_pixel_phase(k.anisotropic)

    @wp.kernel(enable_backward=False, module="unique")
    def draw_slices_kernel(fcs: wp.array(dtype=FrameConsts), phase: PhaseParams,
                           sigma: k.sigma_type, medium: MediumGrid, eye: EyeRays,
                           D: wp.array3d(dtype=LDT), I: wp.array3d(dtype=LDT),
                           tap_lookup: wp.array3d(dtype=float), models: wp.array(dtype=ModelParams),
                           phase_table: wp.array2d(dtype=float),
                           volume: wp.array3d(dtype=wp.vec3), image: wp.array(dtype=wp.vec3)):
        """One thread per pixel walks all its slices in light order, reading
        slot ``i`` of the light volume; the eye buffer stays in registers;
        writes the composited image (``composite_result``)."""
        p = wp.tid()
        fc = fcs[0]
        rng = eye.slice_range[p]
        dot_h = eye.dot_h[p]
        g0 = eye.g0[p]
        gd = eye.gd[p]
        uv = eye.uv[p]
        dot_wl = eye.dot_wl[p]
        d = eye.dir[p]
        ds = eye.ds[p]
        ph = pixel_phase(fc, phase, p)
        forward = ray_forward(dot_h)
        mp = models[0]
        C = wp.vec3(0.0)
        T = wp.vec3(1.0)                                   # transmittance
        for i in range(rng[0], rng[1] + 1):
            t = float(eye_rays_on_slice(dot_h[0], dot_h[1], slice_offset(fc, i)))
            C, T = draw_slice(fc, mp, i, i, t, g0 + t * gd, ds, uv, dot_wl, d, ph, phase_table, p,
                              forward, sigma, medium, D, I, tap_lookup, volume, C, T)
        image[p] = composite_result(C, T, fc.background)

    return draw_slices_kernel


class HalfAngleRenderer:
    """Half-angle slicing of one medium on one Warp device, reusable across frames.

    Build once per (medium, method, features, settings); call :meth:`render`
    with scenes that differ only in camera or light. On CUDA the frame is a
    captured graph replayed per call (captured on the first call).

    Parameters
    ----------
    version : int
        1 (naive per-slice port, records traces), 2 (sweeps; default) or 3
        (scan and fused slices: ``fuse`` and ``scan_chunk`` as
        :class:`gpu_warp.light_pass.LightPass`).
    params : dict, optional
        Coefficients of a fast multiple-scattering model over its shipped
        defaults (:func:`volgi.models.model_params`); the octave count is built
        in, the others may change per :meth:`render`.
    """

    #: direct light read from a swept shadow volume
    #: (:class:`gpu_warp.shadow_volume.ShadowVolumeRenderer`)
    shadow_volume = False

    def __init__(self, scene: Scene, medium: GridMedium, method: str, device: str,
                 features: Features, version: int = 2, graph: bool = True, params=None,
                 fuse=(16, 8), scan_chunk=None, state=None):
        self.method, self.device, self.features = method, device, features
        self.version = int(version)
        if self.version not in (1, 2, 3):
            raise ValueError(f"version: expected 1, 2 or 3, got {version!r}")
        r = scene.render
        self.n = int(r.slices)
        self.sampler, self.precision = r.sampler, r.precision
        self.params = model_params(method, params) if has_params(method) else None
        self.spec = k = kernel_spec(scene, medium, method, features, r.sampler, r.precision,
                                    shadow_volume=self.shadow_volume, params=self.params)
        self.model = k.light_model                # the light model's kernel set
        self.kernels = dict(draw_slice=make_draw_slice_kernel(k),
                            draw_slices=make_draw_slices_kernel(k),
                            composite_result=make_composite_result_kernel(k))
        if k.light:
            self.kernels.update(next_slice=self.model.next_slice and self.model.next_slice(k),
                                sweep=self.model.sweep and self.model.sweep(k))
        state = resident_for(medium, device, state)
        self.grid = state.grid(features)
        self.sigma, self.sampler_note = sigma_sampler(self.grid, state, device, r.sampler)
        self.medium, self.scene = medium, scene
        self.phase = phase_params(scene.medium.phase) if k.anisotropic else PhaseParams()
        H, W = scene.camera.height, scene.camera.width
        self.P, self.hw = H * W, (H, W)
        self.Q = int(r.light_buffer) ** 2
        self.CH, self.CHE = k.light_channels, k.eye_channels
        self.fcs = wp.zeros(1, dtype=FrameConsts, device=device)
        self.stage = FrameStage()           # the frame constants, staged on the host
        self.eye = eye_rays(self.P, device)
        self.texels = light_texels(self.Q, device)
        self._allocate_buffers(buffer_dtype(r.precision))
        self.light_pass = LightPass(self, scene, fuse, scan_chunk) if self.version > 1 else None
        self.use_graph = graph and wp.get_device(device).is_cuda
        self.graph = None
        self._fc_host = None

    def _light_slots(self) -> int:
        """Slots of the direct light buffer (the light model's ``slots``)."""
        return self.slots.d_slots

    def _allocate_buffers(self, dtype):
        z = lambda shape, dt: wp.zeros(shape, dtype=dt, device=self.device)  # noqa: E731
        K, n = self.spec.taps, max(self.n, 1)
        self.slots = sl = self.model.slots(self.spec, self.n, self.version,
                                           self.medium.sigma_t.shape)
        d_slots = self._light_slots()          # a renderer may keep another count (shadow volume)
        self.tap_prop = z((n, K, 2), float)                 # (N, K, 2) blur offsets, texels
        self.taps = TapTables(self.scene.render.jitter, self.n, K)
        self.tap_lookup = z((n, K, 2), float)
        ldt = self.spec.light_dtype
        self.D = z((d_slots, self.Q, self.CH), ldt) if self.spec.light else z((1, 1, 1), ldt)
        self.I = z((sl.i_slots, self.Q, 3), ldt) if sl.i_slots and self.spec.light \
            else z((1, 1, 3), ldt)
        self.models = z(1, ModelParams)                    # the model's coefficients
        # (P, columns): the light model's phase per pixel (octaves, fluxes)
        self.phase_table = z((self.P, sl.phase_columns) if self._pixel_phases() else (1, 1),
                             float)
        self.volume = z(sl.volume if sl.volume and self.spec.light else (1, 1, 1), wp.vec3)
        self.C = z((self.P, 3), dtype)                     # eye colour
        self.T = z((self.P, self.CHE), dtype)              # eye transmittance
        self.image = z(self.P, wp.vec3)

    def _pixel_phases(self) -> bool:
        """A per-pixel phase table (the light model's ``phase_columns``)."""
        return self.spec.anisotropic and self.spec.light and self.slots.phase_columns > 0

    # -- per frame -----------------------------------------------------------

    def _update_frame(self, scene: Scene):
        """Host: the frame constants (:func:`gpu_warp.frame.setup_frame`) and
        the model's coefficients (:func:`gpu_warp.light_models.model_consts`)."""
        fc, _ = setup_frame(scene, self.medium, self.n, light_pass=self.spec.light,
                            stage=self.stage)
        self.stage.upload(self.fcs)
        if self.params is not None:
            mc = self.model.consts(self.method, self.params, scene.medium.phase)
            self.models.fill_(mc)   # a struct fill: no host array made
        if self.spec.indirect:
            prop = self.tap_table(scene, fc)
            self.tap_prop.assign(prop)
            self.tap_lookup.assign(self.taps.lookup(fc.r_tex))
            if self.light_pass is not None and self.light_pass.update(fc, prop):
                self.graph = None                      # another launch sequence: capture again
        self._fc_host = fc

    def tap_table(self, scene: Scene, fc: FrameConsts):
        """The ``(N, K, 2)`` tap table while propagating (scaled by the light
        model's ``tap_radius``)."""
        return self.taps.propagate(self.model.tap_radius(fc))

    def _eye_args(self):
        return [self.sigma, self.grid, self.eye, self.D, self.I, self.tap_lookup, self.models,
                self.phase_table, self.volume]

    def light_args(self, i, src, dst):
        """The arguments of the light model's ``next_slice`` kernel."""
        return [self.fcs, i, src, dst, self.sigma, self.grid, self.texels, self.D, self.I,
                self.tap_prop, self.models]

    def _setup_eye_rays(self):
        wp.launch(setup_eye_rays_kernel, dim=self.P, device=self.device,
                  inputs=[self.fcs, self.eye])
        if self._pixel_phases():
            self.model.phase_table(self)

    def _launch_frame(self, recorder=None):
        """Every launch of one frame (captured as a graph on CUDA)."""
        self._setup_eye_rays()
        if self.spec.light:
            wp.launch(setup_light_texels_kernel, dim=self.Q, device=self.device,
                      inputs=[self.fcs, self.texels])
            self.model.precompute(self)
        if self.version == 1:
            self._launch_per_slice(recorder)
        else:
            self._launch_sweeps()

    def _launch_per_slice(self, recorder=None, light_pass: bool = True):
        """Version 1: eye pass then light pass, slice by slice, the slots of the
        light model's ``slice_slots`` (``light_pass`` False: the light was
        swept before, slot 0 holds it)."""
        kn, dev, model = self.kernels, self.device, self.model
        light_pass = light_pass and self.spec.light
        self.C.zero_()
        self.T.fill_(1.0)
        if light_pass:
            model.initial_light(self)
        I_traced = self.I if self.slots.traced_indirect else None
        for i in range(self.n):
            src, dst = model.slice_slots(i, 1) if light_pass else (0, 0)
            wp.launch(kn["draw_slice"], dim=self.P, device=dev,
                      inputs=[self.fcs, self.phase, i, src] + self._eye_args() + [self.C, self.T])
            if recorder is not None:
                recorder.eye(self.C, self.T)
            if light_pass:
                if kn["next_slice"] is not None:
                    wp.launch(kn["next_slice"], dim=self.Q, device=dev,
                              inputs=self.light_args(i, src, dst))
                if recorder is not None:
                    recorder.light(self.D, I_traced, dst)
        wp.launch(kn["composite_result"], dim=self.P, device=dev,
                  inputs=[self.fcs, self.C, self.T, self.image])

    def _launch_sweeps(self):
        """Versions 2 and 3: the light volume (:class:`gpu_warp.light_pass.LightPass`),
        then one eye sweep."""
        self.light_pass.launch()
        self._launch_eye_sweep()

    def _launch_eye_sweep(self):
        wp.launch(self.kernels["draw_slices"], dim=self.P, device=self.device,
                  inputs=[self.fcs, self.phase] + self._eye_args() + [self.image])

    def modelled(self) -> dict:
        return modelled(self.spec)

    def render(self, scene: Optional[Scene] = None, trace: Optional[set] = None, params=None):
        """Render a frame; ``scene`` may differ from the built one only in camera
        (same image size) and light; ``params``: the model's coefficients over
        its defaults (None: as last time). Returns ``(image (H, W, 3) float32, trace)``."""
        img, tr = self.render_device(scene, trace, params)
        return img.fetch(), tr

    def render_device(self, scene: Optional[Scene] = None, trace: Optional[set] = None,
                      params=None):
        """:meth:`render` with the image left on the device: ``(image, trace)``,
        the image a :class:`gpu_warp.frame_image.DeviceImage`."""
        scene = scene or self.scene
        if params is not None and self.params is not None:
            new = model_params(self.method, params)
            # the integer coefficients are built in (a renderer without a light
            # pass builds none)
            if self.spec.light and build_key(self.method, new) != build_key(self.method,
                                                                            self.params):
                bad = {p.name: new[p.name] for p in PARAMS[self.method] if p.integer}
                raise ValueError(f"params: this renderer has {build_key(self.method, self.params)}"
                                 f" built in ({', '.join(bad)}), got {bad}")
            self.params = new
        self._update_frame(scene)
        rec = None
        if trace:
            if self.version != 1:
                raise ValueError("trace: recorded by kernel version 1 (naive port) only")
            lf = self._fc_host.light
            rec = StageRecorder(trace, self.hw, lf.res_v, lf.res_u, self.slots.direct)
            self._launch_frame(rec)
        else:
            self._replay()
        return self.frame_image(), (rec.out if rec else None)

    def frame_image(self):
        """This frame's image as a :class:`gpu_warp.frame_image.DeviceImage`:
        a device copy (the next frame reuses the buffer), checked for finite
        values there, read back only when asked for."""
        return DeviceImage(wp.clone(self.image), self.hw)

    def launch(self, scene: Optional[Scene] = None):
        """Enqueue one frame without reading it back (for timing)."""
        if scene is not None:
            self._update_frame(scene)
        self._replay()

    def _replay(self):
        """One frame: replay the captured graph on CUDA (capture on first use,
        after one uncaptured frame that compiles and loads every kernel)."""
        if not self.use_graph:
            self._launch_frame()
            return
        if self.graph is None:
            self._launch_frame()
            with wp.ScopedCapture(device=self.device) as cap:
                self._launch_frame()
            self.graph = cap.graph
        wp.capture_launch(self.graph)

    def light_volume(self) -> np.ndarray:
        """Version 2: the ``(N + 1, R, R, C)`` direct light reaching each slice."""
        R = int(math.isqrt(self.Q))
        return self.D.numpy().astype(np.float32).reshape(self.D.shape[0], R, R, -1)

    def indirect_volume(self) -> np.ndarray:
        R = int(math.isqrt(self.Q))
        return self.I.numpy().astype(np.float32).reshape(self.I.shape[0], R, R, 3)


def render_half_angle(scene: Scene, medium: GridMedium, device: str, features: Features, *,
                      method: str, trace=None, progress=False, params=None, state=None,
                      **options):
    """Render one frame by half-angle slicing (the ``warp`` entry of the slicer
    methods; mirrors :func:`cpu_reference.slicer.render_half_angle`, whose
    signature it has, the Warp ``device`` for the array backend); ``params``:
    the coefficients of the method's light model over its defaults."""
    return render_with_renderer(HalfAngleRenderer, scene, medium, device, features,
                                method=method, trace=trace, progress=progress, params=params,
                                state=state, **options)


def render_half_angle_part(scene: Scene, medium: GridMedium, device: str, features: Features,
                           *, method: str, trace=None, state=None, **options):
    """:func:`render_half_angle`'s frame left unchecked, as a part of a method
    that checks its own sum (:func:`gpu_warp.methods.unchecked_frame`)."""
    return unchecked_frame(HalfAngleRenderer, scene, medium, device, features, method=method,
                           trace=trace, state=state, **options)
