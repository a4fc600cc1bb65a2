"""Coefficients of the light models, and where they come from.

Each model's coefficient table, their ranges and its calibration prior are part
of its registry entry (:class:`volgi.registry.LightModelInfo`, the ``light`` of
a :class:`volgi.registry.MethodInfo`); the shipped defaults are in
``volgi/data/model_params.toml`` (written by ``volgi calibrate``, which records
how they were fitted). :data:`PARAMS` and :data:`PRIORS` are live views of the
registry, keyed by method: a method registered later (a test's toy method) is
in them at once. :func:`model_params` merges a caller's overrides (floats, or
Torch tensors when a calibration differentiates through the CPU reference) into
the defaults.
"""
from __future__ import annotations

import tomllib
from collections.abc import Mapping
from importlib import resources
from typing import Optional

from .errors import MethodError
from .registry import METHODS, ParamInfo

__all__ = ["ParamInfo", "PARAMS", "PRIORS", "model_params", "load_defaults", "build_key",
           "has_params"]


def has_params(method: str) -> bool:
    """Whether ``method``'s light model has coefficients."""
    m = METHODS.get(method)
    return m is not None and m.light is not None and bool(m.light.params)


class _RegistryView(Mapping):
    """``{method: what(light model)}`` over the methods whose light model has
    coefficients, in registry order, read from :data:`volgi.registry.METHODS`
    on every access."""

    def __init__(self, what):
        self._what = what

    def _names(self):
        return [n for n in METHODS if has_params(n)]

    def __getitem__(self, method):
        if not has_params(method):
            raise KeyError(method)
        return self._what(METHODS[method].light)

    def __iter__(self):
        return iter(self._names())

    def __len__(self):
        return len(self._names())


#: method -> its coefficient table (tuple of :class:`ParamInfo`)
PARAMS: Mapping = _RegistryView(lambda light: light.params)
#: method -> where its calibration starts
PRIORS: Mapping = _RegistryView(lambda light: dict(light.prior))


def defaults_path():
    return resources.files("volgi") / "data" / "model_params.toml"


def load_defaults(path=None) -> dict:
    """Every model's shipped coefficients, ``{model: {name: value}}``."""
    src = defaults_path() if path is None else path
    with open(src, "rb") as f:
        data = tomllib.load(f)
    return {m: {p.name: data.get(m, {}).get(p.name) for p in ps} for m, ps in PARAMS.items()}


_DEFAULTS: dict = {}


def _defaults(method: str) -> dict:
    """The shipped defaults of ``method`` (read once per method: a method
    registered after the first read still finds its table)."""
    if method not in _DEFAULTS:
        _DEFAULTS.update(load_defaults())
    return _DEFAULTS.get(method, {})


def model_params(method: str, overrides: Optional[Mapping] = None) -> dict:
    """The coefficients ``method`` renders with: the shipped defaults with
    ``overrides`` on top. Floats are range-checked; tensors pass through;
    integer coefficients are ints."""
    if method not in PARAMS:
        raise MethodError(f"params: {method} has no model coefficients "
                          f"(models: {', '.join(PARAMS)})")
    out = dict(_defaults(method))
    infos = {p.name: p for p in PARAMS[method]}
    for key, value in (overrides or {}).items():
        if key not in infos:
            raise MethodError(f"params: {method} has no coefficient {key!r} "
                              f"(expected one of {', '.join(infos)})")
        out[key] = value
    for key, info in infos.items():
        v = out[key]
        if v is None:
            raise MethodError(f"params: {method}.{key}: no value (volgi/data/model_params.toml "
                              f"has no [{method}] {key})")
        if isinstance(v, (int, float)) and not (info.lo <= v <= info.hi):
            raise MethodError(f"params: {method}.{key}: expected {info.lo} <= value <= "
                              f"{info.hi}, got {v}")
        if info.integer:
            out[key] = int(v)
    return out


def build_key(method: str, params: Optional[Mapping] = None) -> tuple:
    """The build-time constants of ``method``'s coefficients (its integer ones,
    such as the octave count): what a compiled kernel is specialised on."""
    if not has_params(method):
        return ()
    P = model_params(method, params)
    return tuple(P[p.name] for p in PARAMS[method] if p.integer)
