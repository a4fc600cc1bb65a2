"""Model only what a scene requires (``docs/ALGORITHM.md`` section 8).

:func:`plan_features` reads a scene and a method and returns the smallest set
of pipeline features that renders it. Both backends build their pipeline from
this plan: the NumPy reference skips the stages it turns off, the Warp backend
specialises its kernels on it when they are built.
"""
from __future__ import annotations

from dataclasses import dataclass, fields

from .registry import METHODS
from .scene import Scene


@dataclass(frozen=True)
class Features:
    """What a pipeline models.

    Attributes
    ----------
    scattering : bool
        Light is scattered towards the eye: albedo > 0, a lit method and a
        source that reaches the medium (sun, ambient, or emission for a
        method that carries scattered light).
    light_pass : bool
        Light is attenuated through the volume (a light buffer / shadow volume).
    chromatic : bool
        The light buffer needs three channels (chromatic extinction) instead of one.
    anisotropic : bool
        The phase function must be evaluated (False: a constant 1 / (4 pi)).
    emission : bool
        Emission is added.
    heterogeneous_albedo : bool
        Albedo varies in space (an RGB albedo volume is sampled).
    surfaces : bool
        Gradient surface shading is blended in.
    indirect : bool
        An indirect (multiple-scattering) light buffer is carried.
    ambient : bool
        Constant ambient light is added.
    """

    scattering: bool
    light_pass: bool
    chromatic: bool
    anisotropic: bool
    emission: bool
    heterogeneous_albedo: bool
    surfaces: bool
    indirect: bool
    ambient: bool

    def as_dict(self) -> dict:
        # not dataclasses.asdict: its deep copy is most of a slicer frame's host time
        return {name: getattr(self, name) for name in FEATURE_NAMES}

    def key(self) -> str:
        """A short stable string naming the feature set (kernel cache key)."""
        return "".join("1" if getattr(self, n) else "0" for n in FEATURE_NAMES)

    def __and__(self, other: "Features") -> "Features":
        return Features(*(getattr(self, n) and getattr(other, n) for n in FEATURE_NAMES))

    def describe(self) -> str:
        on = [k for k, v in self.as_dict().items() if v]
        return ", ".join(on) if on else "absorption only"


FEATURE_NAMES = tuple(f.name for f in fields(Features))


def full_features() -> Features:
    """The unspecialised pipeline that models everything (the bench's baseline)."""
    return Features(True, True, True, True, True, True, True, True, True)


def method_features(method: str) -> Features:
    """The most a method can model: ``single`` has no light pass, only
    ``multiple`` and ``pathtrace`` carry indirect light, ``emission_absorption``
    no lighting at all. A forced feature set is intersected with this."""
    info = METHODS[method]
    if not info.lit:
        return Features(False, False, False, False, True, True, False, False, False)
    return Features(True, info.light_pass, info.light_pass, True, True, True, True,
                    info.indirect, True)


def plan_features(scene: Scene, method: str | None = None, medium=None) -> Features:
    """Derive the smallest pipeline for ``scene`` rendered with ``method``.

    Parameters
    ----------
    scene : Scene
    method : str, optional
        Defaults to ``scene.render.method``.
    medium : GridMedium, optional
        When given, a spatially varying albedo or emission grid turns the
        matching features on.
    """
    method = method or scene.render.method
    info = METHODS[method]
    med = scene.medium
    albedo_zero = all(a == 0.0 for a in med.albedo) and (medium is None or medium.albedo is None)
    lit = info.lit
    sun = any(e > 0 for e in scene.light.irradiance)
    emission = med.emission is not None or (medium is not None and medium.emission is not None)
    # light reaches a scattering medium from every source: the sun, ambient
    # light and, for a method that carries scattered light, emission
    sources = sun or scene.light.has_ambient or (emission and info.full_transport)
    scattering = lit and not albedo_zero and sources
    # only the sun is attenuated slice by slice: ambient light is unshadowed
    light_pass = scattering and info.light_pass and (sun or info.full_transport)
    chromatic = light_pass and med.chromatic_extinction
    indirect = scattering and info.indirect and (sun or info.full_transport)
    return Features(
        scattering=scattering,
        light_pass=light_pass,
        chromatic=chromatic,
        anisotropic=scattering and not med.phase.is_isotropic,
        emission=emission,
        # emission_absorption's local colour reads the albedo too, lit or not
        heterogeneous_albedo=(scattering or not lit) and medium is not None
        and medium.albedo is not None,
        surfaces=lit and scene.render.surface_shading > 0.0,
        indirect=indirect,
        ambient=lit and scene.light.has_ambient,
    )
