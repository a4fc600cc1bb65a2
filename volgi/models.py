"""Coefficients of the fast multiple-scattering models, and where they come from.

Each model's defaults ship in ``volgi/data/model_params.toml`` (written by
``volgi calibrate``, which records how they were fitted). :data:`PARAMS`
describes every coefficient: its range and what it means physically.
:func:`model_params` merges a caller's overrides (floats, or Torch tensors when
a calibration differentiates through the CPU reference) into the defaults.
"""
from __future__ import annotations

import tomllib
from dataclasses import dataclass
from importlib import resources
from typing import Mapping, Optional

from .errors import MethodError


@dataclass(frozen=True)
class ParamInfo:
    name: str
    lo: float
    hi: float
    meaning: str
    integer: bool = False


PARAMS: dict[str, tuple[ParamInfo, ...]] = {
    "octaves": (
        ParamInfo("a", 0.0, 1.0, "extinction of octave k relative to the last (sigma_t a^k)"),
        ParamInfo("b", 0.0, 1.0, "weight of octave k relative to the last (b^k)"),
        ParamInfo("c", 0.0, 1.0, "anisotropy of octave k relative to the last (g c^k)"),
        ParamInfo("q", 0.0, 4.0, "albedo power per order: octave k scatters albedo^(q k)"),
        ParamInfo("octaves", 1, 16, "how many octaves are summed", integer=True),
    ),
    "multiple_ec": (
        ParamInfo("gain", 0.0, 10.0, "share of the light scattered out of the direct beam "
                  "that the indirect buffer carries on (and the eye sees of it)"),
        ParamInfo("c_s", 0.0, 10.0, "indirect loss to scattering, in units of the reduced "
                  "scattering coefficient sigma_s (1 - g)"),
        ParamInfo("c_r", 0.0, 10.0, "blur radius in units of the diffusion length "
                  "sqrt(2 ds / (3 sigma_s (1 - g))) per slice"),
    ),
    "two_stream": (
        ParamInfo("gain", 0.0, 10.0, "share of the diffuse fluxes' in-scattering the eye "
                  "sees ((F+ + F-) / (2 pi) at 1)"),
        ParamInfo("c_d", 0.1, 10.0, "diffusivity: the diffuse fluxes' path length per unit "
                  "depth (2 for a hemisphere of isotropic radiance)"),
        ParamInfo("c_b", 0.0, 1.0, "share of the direct light's scattering sent back, in units "
                  "of (1 - g) / 2"),
        ParamInfo("c_a", 0.0, 1.0, "anisotropy the diffuse fluxes keep: the eye sees each "
                  "through the phase function with g c_a"),
    ),
}


def defaults_path():
    return resources.files("volgi") / "data" / "model_params.toml"


def load_defaults(path=None) -> dict:
    """Every model's shipped coefficients, ``{model: {name: value}}``."""
    src = defaults_path() if path is None else path
    with open(src, "rb") as f:
        data = tomllib.load(f)
    return {m: {p.name: data.get(m, {}).get(p.name) for p in ps} for m, ps in PARAMS.items()}


_DEFAULTS: Optional[dict] = None


def model_params(method: str, overrides: Optional[Mapping] = None) -> dict:
    """The coefficients ``method`` renders with: the shipped defaults with
    ``overrides`` on top. Floats are range-checked; tensors pass through."""
    global _DEFAULTS
    if method not in PARAMS:
        raise MethodError(f"params: {method} has no model coefficients "
                          f"(models: {', '.join(PARAMS)})")
    if _DEFAULTS is None:
        _DEFAULTS = load_defaults()
    out = dict(_DEFAULTS[method])
    infos = {p.name: p for p in PARAMS[method]}
    for key, value in (overrides or {}).items():
        if key not in infos:
            raise MethodError(f"params: {method} has no coefficient {key!r} "
                              f"(expected one of {', '.join(infos)})")
        out[key] = value
    for key, info in infos.items():
        v = out[key]
        if isinstance(v, (int, float)) and not (info.lo <= v <= info.hi):
            raise MethodError(f"params: {method}.{key}: expected {info.lo} <= value <= "
                              f"{info.hi}, got {v}")
    out["octaves"] = int(out["octaves"]) if "octaves" in out else None
    if out["octaves"] is None:
        out.pop("octaves")
    return out
