"""What a slicer kernel is specialised on: the build-time constants of one pipeline.

"Model only what a scene requires" is implemented here: :func:`kernel_spec`
reads the :class:`volgi.features.Features` plan (and the scene's settings) into
a frozen :class:`KernelSpec`; every stage's kernel factory (``make_*_kernel``
in the file of its stage) reads the spec's fields with ``wp.static``, so a
branch the scene does not need is not compiled (no light lookup without a light
pass, one channel for achromatic light, no phase evaluation for isotropic
media, no indirect buffer without multiple scattering). The factories are
cached by spec (:func:`build_once`): a spec is compiled once per process.

The light model (:class:`LightModel`: Kniss's light buffer, or one of the fast
multiple-scattering models of :mod:`gpu_warp.light_models`) and the octave
count are build-time constants too; the models' continuous coefficients are
not (they travel in :class:`gpu_warp.light_models.ModelParams`, so a new
coefficient set does not recompile).
"""
from __future__ import annotations

import enum
import functools
from dataclasses import dataclass

from volgi.features import Features
from volgi.medium import GridMedium
from volgi.scene import Scene

from .device import init_warp

wp = init_warp()

BUFFER_DTYPES = {"float32": wp.float32, "float16": wp.float16}


def buffer_dtype(precision: str):
    """Warp dtype of the light and eye buffers for ``scene.render.precision``."""
    if precision not in BUFFER_DTYPES:
        raise ValueError(f"render.precision: expected float32 or float16, got {precision!r}")
    return BUFFER_DTYPES[precision]


class LightModel(enum.Enum):
    """What the light buffer carries (the reference's light-state classes)."""

    KNISS = "kniss"             # LightState: direct (and Kniss's indirect) light
    OCTAVES = "octaves"         # OctaveLight: optical depth; N octaves summed at lookup
    SCATTERED = "scattered"     # ScatteredLight: direct + light scattered out of it
    TWO_STREAM = "two_stream"   # TwoStreamLight: direct, its forward peak, two diffuse fluxes


#: method -> its light model (every other slicer method: Kniss's light buffer)
LIGHT_MODELS = {"octaves": LightModel.OCTAVES, "multiple_ec": LightModel.SCATTERED,
                "two_stream": LightModel.TWO_STREAM}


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
    light_model: LightModel = LightModel.KNISS
    octaves: int = 0            # octaves summed at lookup (LightModel.OCTAVES)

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
                octaves: int = 0) -> KernelSpec:
    """The :class:`KernelSpec` of a scene rendered with ``method`` (mirrors the
    reference's run-time branches in ``draw_slice`` / ``draw_slice_light_view``
    and its choice of light state); ``octaves``: the octave count of ``octaves``."""
    ea = method == "emission_absorption"
    use_light = features.light_pass
    model = LIGHT_MODELS.get(method, LightModel.KNISS) if use_light else LightModel.KNISS
    scattered = model == LightModel.SCATTERED   # always blurs while propagating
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
        indirect=(features.indirect and use_light) or scattered,
        ambient=features.ambient and not ea,
        lookup_blur=r.blur == "lookup" and not scattered, blue_noise=r.jitter == "blue_noise",
        transport=(scene.medium.indirect == "transport" and not scattered
                   and scene.medium.transport_colour is not None),
        taps=int(r.taps) if features.indirect or scattered else 1, texture=sampler == "texture",
        # two_stream's flux slots carry the solve's U and Rt between its sweeps:
        # rounded to float16, 1 - R Rt is another number on the way back
        light_half=half and model != LightModel.TWO_STREAM, eye_half=half,
        shadow_volume=shadow_volume, light_model=model,
        octaves=int(octaves) if model == LightModel.OCTAVES else 0)


def modelled(k: KernelSpec) -> dict:
    """What the built pipeline models (reported in ``RenderResult.info``)."""
    return dict(light_pass=k.light, light_channels=k.light_channels if k.light else 0,
                phase_evaluated=k.anisotropic, indirect_buffer=k.indirect,
                blur=("lookup" if k.lookup_blur else "propagate") if k.indirect else None,
                taps=k.taps if k.indirect else 0, emission=k.emission.value,
                albedo_grid=k.het_albedo, surfaces=k.surfaces, ambient=k.ambient,
                light_model=k.light_model.value if k.light else None,
                octaves=k.octaves if k.light_model == LightModel.OCTAVES else 0)
