"""Scene description: frozen dataclasses that every backend reads.

A scene is loaded from TOML by :func:`volgi.scene_io.load_scene`, which
validates every key before anything is allocated. The dataclasses here are the
validated, normalised form: vectors are tuples of floats, directions are unit
length, colours are RGB triples, paths are absolute.

Conventions (``docs/ALGORITHM.md`` section 2): world space is right-handed with
y up; vectors here are ``(x, y, z)``; volume arrays are ``(z, y, x)``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Optional

Vec3 = tuple[float, float, float]


def unit_vector(v) -> tuple[float, float, float]:
    """``v / |v|`` without overflow or underflow: scaled by the power of two
    nearest its largest component first (exact, so a vector of ordinary size
    normalises to the same bits as without), so ``[1e200, 1e200, 0]`` and
    ``[1e-300, 0, 0]`` both work. ``v`` must not be all zeros."""
    exponent = math.frexp(max(abs(c) for c in v))[1]
    s = [math.ldexp(c, -exponent) for c in v]
    n = math.sqrt(sum(c * c for c in s))
    return tuple(c / n for c in s)  # type: ignore[return-value]
RGB = tuple[float, float, float]

BLUR_PLACEMENTS = ("propagate", "lookup")
JITTER_PATTERNS = ("fixed", "blue_noise", "rotated")
INDIRECT_MODELS = ("absorption", "transport")
SAMPLERS = ("array", "texture")
PRECISIONS = ("float32", "float16")
#: density of a label-table entry that gives none
LABEL_DENSITY = 1.0


@dataclass(frozen=True)
class PhaseSpec:
    """A phase function by name.

    ``type`` is one of :data:`volgi.registry.PHASE_TYPES`; ``g`` is the asymmetry parameter of
    ``hg``, ``schlick`` and ``cornette_shanks`` (|g| < 1). ``mix`` is
    ``weight * a + (1 - weight) * b`` (an even mixture unless weighted).
    """

    type: str = "isotropic"
    g: float = 0.0
    weight: float = 0.5
    a: Optional["PhaseSpec"] = None
    b: Optional["PhaseSpec"] = None

    @property
    def is_isotropic(self) -> bool:
        if self.type == "isotropic":
            return True
        if self.type in ("hg", "schlick") and self.g == 0.0:
            return True
        if self.type == "mix":
            return bool(self.a and self.b and self.a.is_isotropic and self.b.is_isotropic)
        return False

    @property
    def mean_cosine_closed_form(self) -> Optional[float]:
        """The mean cosine ``<mu>`` where a closed form exists: 0 (isotropic),
        ``g`` (HG), ``3 g (4 + g^2) / (5 (2 + g^2))`` (Cornette-Shanks) and
        mixtures of those; None otherwise (a quadrature's job)."""
        if self.type == "isotropic":
            return 0.0
        if self.type == "hg":
            return float(self.g)
        if self.type == "cornette_shanks":
            g = float(self.g)
            return 3.0 * g * (4.0 + g * g) / (5.0 * (2.0 + g * g))
        if self.type == "mix" and self.a is not None and self.b is not None:
            ma, mb = self.a.mean_cosine_closed_form, self.b.mean_cosine_closed_form
            if ma is not None and mb is not None:
                w = float(self.weight)
                return w * ma + (1.0 - w) * mb
        return None


@dataclass(frozen=True)
class VolumeSpec:
    """Where the scalar field comes from.

    ``source`` is a built-in procedural name (see :mod:`volgi.volumes`) or a file
    path; ``path`` is that file resolved relative to the scene file (None for a
    procedural source). ``resolution`` is ``(x, y, z)`` voxel counts for
    procedural sources. ``size`` is the world extent ``(x, y, z)`` of the box, or
    None for the default (longest side 2, others by voxel count x spacing).
    ``downsample`` keeps every n-th voxel of a file (or ``frog``) volume along
    each axis (labels) or averages n^3 blocks (densities); 1 keeps all.
    """

    source: str
    path: Optional[Path] = None
    resolution: tuple[int, int, int] = (64, 64, 64)
    size: Optional[Vec3] = None
    array: Optional[str] = None
    seed: int = 0
    downsample: int = 1


@dataclass(frozen=True)
class TransferSpec:
    """Maps from the volume's scalar to medium properties.

    Piecewise-linear maps are tuples of control points sorted by scalar:
    ``density`` holds ``(s, d)``, ``albedo`` and ``emission`` hold
    ``(s, r, g, b)``. Each is None when the map is absent (density then equals
    the scalar; albedo and emission come from ``[medium]``). ``labels`` maps an
    integer label to ``(density, (r, g, b) albedo, (r, g, b) emission)`` for label
    volumes (:data:`LABEL_DENSITY` when an entry gives no density); it excludes
    the piecewise-linear maps. ``preset`` names the
    :data:`volgi.transfer_functions.TRANSFER_PRESETS` entry the maps came from
    (the maps themselves are filled in, and win where the file gives its own).
    """

    density: Optional[tuple[tuple[float, float], ...]] = None
    albedo: Optional[tuple[tuple[float, float, float, float], ...]] = None
    emission: Optional[tuple[tuple[float, float, float, float], ...]] = None
    labels: Optional[dict[int, tuple[float, RGB, RGB]]] = None
    preset: Optional[str] = None


@dataclass(frozen=True)
class MediumSpec:
    """Optical properties.

    ``density_scale`` is sigma_t per world unit at density 1. ``albedo`` is the
    single-scattering albedo (RGB in [0, 1]). ``extinction`` scales sigma_t per
    channel (``(1, 1, 1)``: achromatic). ``indirect`` picks how the indirect
    light of ``multiple`` is attenuated: ``"absorption"`` (sigma_a = (1 - albedo)
    sigma_t) or ``"transport"`` (sigma_t (1 - transport_colour)). ``emission`` is
    emitted radiance (RGB; a sample of opacity alpha adds alpha * emission) or None.
    """

    density_scale: float = 1.0
    albedo: RGB = (1.0, 1.0, 1.0)
    extinction: RGB = (1.0, 1.0, 1.0)
    phase: PhaseSpec = field(default_factory=PhaseSpec)
    indirect: str = "absorption"
    transport_colour: Optional[RGB] = None
    emission: Optional[RGB] = None

    @property
    def chromatic_extinction(self) -> bool:
        return len(set(self.extinction)) > 1


@dataclass(frozen=True)
class LightSpec:
    """A directional light: ``direction`` of travel (unit), ``irradiance`` E
    (RGB) on a plane perpendicular to it, optional constant ``ambient``
    radiance (RGB) from every direction."""

    type: str = "directional"
    direction: Vec3 = (0.0, -1.0, 0.0)
    irradiance: RGB = (1.0, 1.0, 1.0)
    ambient: RGB = (0.0, 0.0, 0.0)

    def __post_init__(self):
        # every consumer takes the direction as a unit vector, also for a
        # scene built in code (a zero or non-finite one is left to the checks)
        d = tuple(float(c) for c in self.direction)
        if all(math.isfinite(c) for c in d) and any(c != 0.0 for c in d):
            object.__setattr__(self, "direction", unit_vector(d))

    @property
    def has_ambient(self) -> bool:
        return any(c > 0.0 for c in self.ambient)


@dataclass(frozen=True)
class CameraSpec:
    """Pinhole ``perspective`` (vertical ``fov`` in degrees) or ``orthographic``
    (``extent`` = world-space height of the view). ``up`` points to image row 0."""

    type: str = "perspective"
    position: Vec3 = (0.0, 0.0, 4.0)
    target: Vec3 = (0.0, 0.0, 0.0)
    up: Vec3 = (0.0, 1.0, 0.0)
    fov: float = 40.0
    extent: float = 2.5
    width: int = 128
    height: int = 128


@dataclass(frozen=True)
class RenderSpec:
    """Method and its knobs.

    ``slices``: slice count of the slicers (and step count of shadow volumes).
    ``light_buffer``: light-buffer side in texels. ``taps``, ``cone_angle``
    (degrees, half angle), ``jitter`` and ``blur`` are the knobs of the indirect
    light of ``multiple``. ``surface_shading`` in [0, 1] blends gradient
    Blinn-Phong into the volume light. ``sampler`` and ``precision`` are the
    Warp knobs. ``spp``, ``max_depth``, ``seed`` are for the ground truth.
    """

    method: str = "shadowed"
    slices: int = 128
    light_buffer: int = 128
    taps: int = 8
    cone_angle: float = 20.0
    jitter: str = "rotated"
    blur: str = "propagate"
    surface_shading: float = 0.0
    background: RGB = (0.0, 0.0, 0.0)
    sampler: str = "array"
    precision: str = "float32"
    spp: int = 64
    max_depth: int = 64
    seed: int = 0
    step: float = 0.0  # ray-march step in world units (0: from the voxel size)
    diffusion_grid: int = 32   # cells along the box's longest side (`diffusion`)
    flux_limiter: str = "wilson"   # `diffusion`'s flux limiter (measured best: bench/results/diffusion)


@dataclass(frozen=True)
class Scene:
    """A validated scene. ``path`` is the TOML file it came from (None when
    built in code); ``name`` is its stem. ``description`` is free text (which
    figure of the seed the scene reproduces)."""

    name: str
    volume: VolumeSpec
    medium: MediumSpec = field(default_factory=MediumSpec)
    light: LightSpec = field(default_factory=LightSpec)
    camera: CameraSpec = field(default_factory=CameraSpec)
    render: RenderSpec = field(default_factory=RenderSpec)
    transfer: TransferSpec = field(default_factory=TransferSpec)
    path: Optional[Path] = None
    description: str = ""

    def with_render(self, **changes) -> "Scene":
        """Copy with ``[render]`` keys changed (validated by the caller)."""
        return replace(self, render=replace(self.render, **changes))

    def with_camera(self, **changes) -> "Scene":
        return replace(self, camera=replace(self.camera, **changes))
