"""What a bench run is made of: its configuration, its scenes and its cells.

:class:`BenchConfig` (built by the CLI from a :class:`~bench.presets.Preset`
and flags), :class:`SceneCase` (a scene as the bench renders it) and
:class:`Run` (one cell of the matrix) are shared by the stages
(:mod:`bench.cases`, :mod:`bench.matrix`, :mod:`bench.runner`); they live here,
below all of them, so that every import among the stages points one way.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

from .presets import Preset


@dataclass
class BenchConfig:
    """Everything a bench run needs (the CLI builds it from a preset and flags).

    ``scenes`` holds names of built-in scenes, TOML paths or
    :class:`volgi.scene.Scene` objects. See :class:`bench.presets.Preset` for
    the other fields.
    """

    out: Path
    scenes: list = field(default_factory=list)
    max_scenes: Optional[int] = None
    methods: tuple = ()
    backends: tuple = ()
    sweep: dict = field(default_factory=dict)
    sweep_mode: str = "product"
    fixed: dict = field(default_factory=dict)
    repeat: int = 3
    max_repeat_s: Optional[float] = None
    width: Optional[int] = None
    height: Optional[int] = None
    volume_max: Optional[int] = None
    ref_spp: int = 64
    ref_error: Optional[float] = None
    ref_max_depth: Optional[int] = None
    peers: tuple = ()
    features_check: bool = True
    features_backends: Optional[tuple] = None
    backend_sweep: dict = field(default_factory=dict)
    threads: Optional[int] = None
    twins: bool = True
    async_scoring: bool = True
    #: :data:`bench.scoring.METRICS_ENGINES`; worker threads scoring GPU rows
    #: (NumPy engine only: ``torch-cuda`` scores on the main thread).
    metrics_engine: str = "auto"
    score_workers: int = 2
    resume: bool = True
    progress: bool = True
    images: bool = True
    plots: bool = True
    preset: str = "custom"
    command: str = ""

    @classmethod
    def from_preset(cls, preset: Preset, out, **overrides) -> "BenchConfig":
        """The preset's fields (``name`` as ``preset``, containers copied), then
        the ``overrides`` that are not None."""
        kw = {f.name: getattr(preset, f.name) for f in dataclasses.fields(preset)
              if f.name != "name"}
        kw.update(scenes=list(preset.scenes), sweep=dict(preset.sweep),
                  fixed=dict(preset.fixed), backend_sweep=dict(preset.backend_sweep),
                  preset=preset.name)
        kw.update({k: v for k, v in overrides.items() if v is not None})
        return cls(out=Path(out), **kw)

    def as_meta(self) -> dict:
        """The configuration as JSON-ready values (scenes by name, tuples as lists)."""
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name == "scenes":
                v = [getattr(s, "name", str(s)) for s in v]
            elif isinstance(v, Path):
                v = str(v)
            elif isinstance(v, dict):
                v = {k: list(x) if isinstance(x, tuple) else x for k, x in v.items()}
            elif isinstance(v, tuple):
                v = list(v)
            out[f.name] = v
        return out


# Every preset field but ``name`` is a config field of the same name, so that
# ``from_preset`` carries it over (the two keep their own defaults: a preset's
# are a bench run's, a bare ``BenchConfig``'s run nothing it was not given).
assert {f.name for f in dataclasses.fields(Preset)} - {"name"} <= \
    {f.name for f in dataclasses.fields(BenchConfig)}, "Preset field missing from BenchConfig"


@dataclass
class SceneCase:
    """A scene as the bench renders it (after overrides) and its prepared medium."""

    name: str
    scene: Any
    scene_hash: str
    medium: Any = None
    medium_error: Optional[str] = None
    notes: list = field(default_factory=list)


@dataclass(frozen=True)
class Run:
    """One cell of the matrix. ``settings`` are render keys (plus ``features:
    full`` for the full-pipeline baseline); ``role`` is ``mode``,
    ``full_features`` or ``peer``."""

    scene: str
    method: str
    backend: str
    settings: tuple  # sorted (key, value) pairs, hashable
    role: str = "mode"

    @property
    def settings_dict(self) -> dict:
        return dict(self.settings)

    @property
    def render_settings(self) -> dict:
        return {k: v for k, v in self.settings if k != "features"}
