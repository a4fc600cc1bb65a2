"""What a slicer kernel is specialised on: the build-time constants of one pipeline.

"Model only what a scene requires" is implemented here: :func:`kernel_spec`
reads the :class:`volgi.features.Features` plan (and the scene's settings) into
a frozen :class:`KernelSpec`; every stage's kernel factory (``make_*_kernel``
in the file of its stage) reads the spec's fields with ``wp.static``, so a
branch the scene does not need is not compiled (no light lookup without a light
pass, one channel for achromatic light, no phase evaluation for isotropic
media, no indirect buffer without multiple scattering). The factories are
cached by spec (:func:`build_once`): a spec is compiled once per process.

The light model (its kernel set, :func:`light_model`: Kniss's light buffer
:class:`gpu_warp.light_buffer.LightState`, or one of the fast
multiple-scattering models of :mod:`gpu_warp.light_models` and
:mod:`gpu_warp.two_stream`) and its integer coefficients (the octave count)
are build-time constants too; the models' continuous coefficients are not
(they travel in :class:`ModelParams`, so a new coefficient set does not
recompile).
"""
from __future__ import annotations

import enum
import importlib
import functools
from dataclasses import dataclass
from typing import Any

from volgi.features import Features
from volgi.medium import GridMedium
from volgi.registry import KNISS, METHODS, light_class
from volgi.scene import Scene

from .device import init_warp

wp = init_warp()

BUFFER_DTYPES = {"float32": wp.float32, "float16": wp.float16}


def buffer_dtype(precision: str):
    """Warp dtype of the light and eye buffers for ``scene.render.precision``."""
    if precision not in BUFFER_DTYPES:
        raise ValueError(f"render.precision: expected float32 or float16, got {precision!r}")
    return BUFFER_DTYPES[precision]


#: a light model's coefficients in the order of its table (``ModelParams.coef``)
MAX_COEFFICIENTS = 8
coef_vec = wp.types.vector(length=MAX_COEFFICIENTS, dtype=wp.float32)


@wp.struct
class ModelParams:
    """One frame's coefficients of a light model (:data:`volgi.models.PARAMS`;
    written by its kernel set's ``consts``): every model's in ``coef``, in the
    order of its table (a new model reads them there), and the named fields the
    models here read."""

    coef: coef_vec          # the continuous coefficients, table order (integers too)

    a: float                # octaves: extinction of octave k, a^k
    b: float                # octaves: weight of octave k, b^k
    c: wp.float64           # octaves: anisotropy of octave k, g c^k (formed in float64)
    q: float                # octaves: albedo^(q k)
    gain: float             # multiple_ec, two_stream: share of the scattered light seen
    c_s: float              # multiple_ec: loss in units of sigma_s (1 - g)
    c_r: float              # multiple_ec: blur radius in diffusion lengths
    one_minus_g: float      # 1 - mean cosine, formed in float64
    c_d: float              # two_stream: diffusivity
    c_a: wp.float64         # two_stream: anisotropy the fluxes keep (g c_a)
    peak: float             # two_stream: forward peak f of the delta scaling
    one_minus_g_rest: float # two_stream: 1 - g' of the rest
    back: float             # two_stream: back-scattered share c_b (1 - g') / 2


def light_model(method: str):
    """The Warp kernel set of ``method``'s light model (its registry entry's
    ``light.warp``); Kniss's light buffer for a method without one (its
    kernels then read no light: ``single``, ``emission_absorption``)."""
    info = METHODS[method].light or KNISS
    if info.module:
        importlib.import_module(f"{__package__}.{info.module}")   # its classes register
    return light_class("warp", info)


class Emission(enum.Enum):
    """Where the emitted radiance of a sample comes from."""

    NONE = None
    GRID = "grid"            # a (z, y, x, 3) emission grid, sampled trilinearly
    CONSTANT = "constant"    # the scene's one emission colour


@dataclass(frozen=True)
class KernelSpec:
    """The build-time constants a kernel is specialised on (its cache key)."""

    emission_absorption: bool   # method: local colour only
    scattering: bool
    light: bool                 # read a light buffer (shadowed / multiple / shadow_volume)
    chromatic: bool             # light buffer carries 3 channels
    eye_chromatic: bool         # eye opacity per channel (medium extinction chromatic)
    anisotropic: bool
    emission: Emission
    het_albedo: bool
    surfaces: bool
    indirect: bool
    ambient: bool
    lookup_blur: bool           # blur at lookup (eye pass) instead of while propagating
    blue_noise: bool            # per-texel pattern rotation while propagating
    transport: bool             # indirect attenuation by transport colour
    taps: int
    texture: bool               # sigma_t from a wp.Texture3D
    light_half: bool            # light buffers float16
    eye_half: bool              # eye buffer float16 (version 1)
    shadow_volume: bool         # direct light from a swept (N, R*R, C) volume
    light_model: Any = None     # the light model's kernel set (a class: light_model(method))
    octaves: int = 0            # terms summed at lookup (the kernel set's octaves(params))

    @property
    def light_channels(self) -> int:
        return 3 if self.chromatic else 1

    @property
    def eye_channels(self) -> int:
        return 3 if self.eye_chromatic else 1

    @property
    def n_taps(self) -> int:
        return max(int(self.taps), 1)

    @property
    def sigma_type(self):
        """Kernel argument type of the extinction volume."""
        return wp.Texture3D if self.texture else wp.array3d(dtype=float)

    @property
    def light_dtype(self):
        return wp.float16 if self.light_half else wp.float32

    @property
    def eye_dtype(self):
        return wp.float16 if self.eye_half else wp.float32


def build_once(factory):
    """Cache a factory of specialised Warp functions or kernels: one build per
    argument set (a :class:`KernelSpec`, or the few flags a small function reads)."""
    return functools.lru_cache(maxsize=None)(factory)


def kernel_spec(scene: Scene, medium: GridMedium, method: str, features: Features,
                sampler: str, precision: str, shadow_volume: bool = False,
                params=None) -> KernelSpec:
    """The :class:`KernelSpec` of a scene rendered with ``method`` (mirrors the
    reference's run-time branches in ``draw_slice`` / ``draw_slice_light_view``
    and its choice of light state); ``params``: the light model's coefficients
    (:func:`volgi.models.model_params`; its integer ones are built in)."""
    ea = METHODS[method].kind == "local"
    use_light = features.light_pass
    model = light_model(method if use_light else "single")
    own = model.own_indirect            # its own indirect buffer, always blurred while propagating
    emission = Emission.NONE
    if features.emission and medium.emission is not None:
        emission = Emission.GRID
    elif features.emission and scene.medium.emission is not None:
        emission = Emission.CONSTANT
    r = scene.render
    half = precision == "float16"
    return KernelSpec(
        emission_absorption=ea, scattering=features.scattering and not ea, light=use_light,
        chromatic=features.chromatic and use_light,
        eye_chromatic=len(set(medium.extinction)) > 1, anisotropic=features.anisotropic and not ea,
        emission=emission, het_albedo=(medium.albedo is not None and features.heterogeneous_albedo),
        surfaces=features.surfaces and features.scattering and not ea,
        indirect=(features.indirect and use_light) or own,
        ambient=features.ambient and not ea,
        lookup_blur=r.blur == "lookup" and not own, blue_noise=r.jitter == "blue_noise",
        transport=(scene.medium.indirect == "transport" and not own
                   and scene.medium.transport_colour is not None),
        taps=int(r.taps) if features.indirect or own else 1, texture=sampler == "texture",
        light_half=half and model.half_ok, eye_half=half,
        shadow_volume=shadow_volume, light_model=model,
        octaves=model.octaves(params or {}) if use_light else 0)


def modelled(k: KernelSpec) -> dict:
    """What the built pipeline models (reported in ``RenderResult.info``)."""
    return dict(light_pass=k.light, light_channels=k.light_channels if k.light else 0,
                phase_evaluated=k.anisotropic, indirect_buffer=k.indirect,
                blur=("lookup" if k.lookup_blur else "propagate") if k.indirect else None,
                taps=k.taps if k.indirect else 0, emission=k.emission.value,
                albedo_grid=k.het_albedo, surfaces=k.surfaces, ambient=k.ambient,
                **k.light_model.modelled(k))


@dataclass(frozen=True)
class LightSlots:
    """The buffers a light model's kernels use in one renderer: ``d_slots``
    slots of the direct light ``D`` (traced as ``direct``), ``i_slots`` of the
    three-channel buffer ``I`` (0: a dummy; traced as ``indirect_buffer`` when
    ``traced_indirect``), ``phase_columns`` columns of the per-pixel phase
    table (0: none) and the ``(z, y, x)`` shape of a 3-D grid of ``vec3`` the
    eye pass samples at every sample (``()``: none; a view-independent
    radiance grid, precomputed by ``initial_light``)."""

    direct: str
    d_slots: int
    i_slots: int
    phase_columns: int = 0
    traced_indirect: bool = True
    volume: tuple = ()


class LightKernels:
    """The Warp interface of a light model, with the defaults of a light
    buffer swept slice by slice (Kniss's); each model's kernel set is a
    subclass named as its reference light state, in the file of the same name
    (:class:`gpu_warp.light_buffer.LightState`, ...).

    The stages of :data:`volgi.registry.LIGHT_MODEL_STAGES`, each built for a
    :class:`KernelSpec` (``build_once``): ``initial_light(rd)`` (host: the
    light before the first slice in renderer ``rd``'s buffers), ``next_slice(k)``
    (the kernel of one slice's light pass, ``src`` slot to ``dst``; None when
    ``initial_light`` solves every slice), ``direct(k)`` and ``in_scattered(k)``
    (the ``wp.func`` the eye pass calls per sample), ``slots(k, n, version)``
    (:class:`LightSlots`) and ``modelled(k)``; ``precompute(rd)`` fills a
    model's 3-D grid every frame. The versions' light passes use
    ``sweep(k)`` (version 2 without an indirect buffer), ``light_step(k)``
    (version 3's scan) and ``indirect_step(k)`` (version 3's fused indirect
    pass); ``light_cost`` is its part of the bench's floors.
    """

    name = "kniss"
    #: its buffers may be stored in float16
    half_ok = True
    #: it carries its own indirect buffer (always on, blurred while propagating,
    #: not Kniss's lookup blur or transport colour)
    own_indirect = False
    #: ``initial_light`` fills every slot (no light pass per slice)
    solved_whole = False
    #: kernel version 3 of a model solved whole: ``(rd, chunk) ->`` an object
    #: with ``launch()`` and ``launches`` that fills the slots in its stead
    #: (None: ``initial_light`` in every version)
    whole_scan = None
    #: the light before the first slice: direct and indirect buffers
    direct_start = 1.0
    indirect_start = 1.0

    @staticmethod
    def octaves(params) -> int:
        """Terms summed at lookup, built in (:attr:`KernelSpec.octaves`)."""
        return 0

    @classmethod
    def slots(cls, k: KernelSpec, n: int, version: int, shape: tuple) -> LightSlots:
        """A ping-pong pair (version 1), or one slot per slice plus the light
        that leaves the last (versions 2 and 3); ``shape``: the medium's ``(z,
        y, x)`` (for a model's 3-D grid)."""
        s = 2 if version == 1 else n + 1
        return LightSlots("light_buffer", s, s if k.indirect else 0)

    @staticmethod
    def slice_slots(i: int, version: int):
        """The slots slice ``i``'s light pass reads and writes."""
        return (i % 2, 1 - i % 2) if version == 1 else (i, i + 1)

    @classmethod
    def modelled(cls, k: KernelSpec) -> dict:
        return {"light_model": cls.name if k.light else None, "octaves": k.octaves}

    @classmethod
    def initial_light(cls, rd) -> None:
        """Every slot of ``rd``'s buffers at the light before the first slice."""
        if not rd.spec.light:
            return
        rd.D.fill_(cls.direct_start)
        if rd.spec.indirect:
            rd.I.fill_(cls.indirect_start)

    @staticmethod
    def precompute(rd) -> None:
        """Enqueue, every frame and in every kernel version, what the model
        computes before the eye pass besides the light buffers: its 3-D grid
        ``rd.volume`` (:attr:`LightSlots.volume`; none here)."""

    @staticmethod
    def consts(method: str, params, phase) -> ModelParams:
        """The frame's :class:`ModelParams` (a model without coefficients: zeros)."""
        return ModelParams()

    @staticmethod
    def phase_table(rd) -> None:
        """Fill ``rd.phase_table`` once per frame (a model with ``phase_columns``)."""

    @staticmethod
    def tap_radius(fc) -> float:
        """What the unit tap table is scaled by while propagating (Kniss: the
        frame's blur radius in texels)."""
        return fc.r_tex

    @staticmethod
    def blur_unit(k: KernelSpec, fc, params) -> float:
        """How far, in texels, a tap of the tap table at unit offset reaches
        while propagating (0: no blur while propagating)."""
        return 0.0 if (k.lookup_blur or k.n_taps == 1) else 1.0

    @staticmethod
    def light_cost(rd, version: int, lb: int):
        """Bytes the light pass must move in one frame (the light volume written
        and read once in versions 2 and 3, the ping-pong buffers per slice in
        version 1) and its launches (version 1: per slice, and the initial
        fills)."""
        k, n = rd.spec, rd.n
        if not k.light:
            return 0, 0
        per_slot = rd.Q * (rd.CH + (3 if k.indirect else 0)) * lb
        if version > 1:
            return per_slot * (n + 1) * 2, rd.light_pass.launches()
        return per_slot * 2 * n, n + 1 + int(k.indirect)
