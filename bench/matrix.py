"""The run matrix: scene x method x backend x setting, as :class:`Run` cells.

A sweep (render key -> values) becomes points (every combination, or one key
at a time); each point keeps only the keys that change the method on the
backend (:data:`bench.presets.SWEEP_METHODS`, :data:`~bench.presets.SWEEP_BACKENDS`),
so runs that would render the same image are merged. A method is put only on
the backends its registry entry runs on (the path tracers: Warp's), and the
rival rows (:data:`bench.presets.RIVALS`) take the reference's path depth, so
that their error against it is sampling and denoising error alone.
"""
from __future__ import annotations

import dataclasses
import itertools
from typing import Optional

from volgi import render as vm
from volgi import scene as vs

from .config import BenchConfig, Run, SceneCase
from .peers import PEERS
from .presets import PRIMARY_REFERENCE, RIVALS, SWEEP_BACKENDS, SWEEP_METHODS


def coerce_settings(settings: dict, scene=None) -> dict:
    """Render keys with values of the :class:`~volgi.scene.RenderSpec` field types."""
    spec = scene.render if scene is not None else vs.RenderSpec()
    choices = {"sampler": vs.SAMPLERS, "precision": vs.PRECISIONS, "blur": vs.BLUR_PLACEMENTS,
               "jitter": vs.JITTER_PATTERNS}
    out = {}
    for k, v in settings.items():
        if k == "features":
            out[k] = v
            continue
        if not hasattr(spec, k):
            raise ValueError(f"sweep: {k!r} is not a [render] key (have: "
                           f"{', '.join(f.name for f in dataclasses.fields(spec))})")
        default = getattr(spec, k)
        if isinstance(default, bool):
            v = v if isinstance(v, bool) else str(v).lower() in ("1", "true", "yes", "on")
        elif isinstance(default, int):
            v = int(v)
        elif isinstance(default, float):
            v = float(v)
        elif isinstance(default, tuple):
            v = tuple(float(x) for x in (v if isinstance(v, (list, tuple)) else str(v).split("/")))
        else:
            v = str(v)
        if k in choices and v not in choices[k]:
            raise ValueError(f"sweep: {k} must be one of {', '.join(choices[k])}, got {v!r}")
        out[k] = v
    return out


def sweep_points(sweep: dict, mode: str = "product") -> list[dict]:
    """The settings of a sweep: every combination (``product``) or one key at a
    time around the first values (``axes``). An empty sweep is one empty point."""
    if not sweep:
        return [{}]
    keys = list(sweep)
    values = [list(sweep[k]) for k in keys]
    if mode == "product":
        return [dict(zip(keys, combo)) for combo in itertools.product(*values)]
    if mode != "axes":
        raise ValueError(f"sweep: mode must be product or axes, got {mode!r}")
    base = {k: v[0] for k, v in zip(keys, values)}
    points = [dict(base)]
    for k, vals in zip(keys, values):
        for v in vals[1:]:
            points.append({**base, k: v})
    return points


def applies(key: str, method: str, backend: str) -> bool:
    """Whether sweep key ``key`` changes ``method`` on ``backend``."""
    if key in SWEEP_METHODS and method not in SWEEP_METHODS[key]:
        return False
    if key in SWEEP_BACKENDS and (backend not in SWEEP_BACKENDS[key] or
                                  (method in vm.METHODS and not vm.METHODS[method].is_slicer)):
        return False
    return True


def runs_on(method: str, backend: str, twins: bool = True) -> bool:
    """Whether the registry puts ``method`` on ``backend`` (a name it does not
    know stays in the matrix, to be skipped with its reason); ``twins``: also
    where that entry is a reference twin."""
    info = vm.METHODS.get(method)
    if info is None or backend not in vm.BACKENDS:
        return True
    return backend in info.backends and (twins or vm.BACKENDS[backend].family not in info.twins)


def role_of(method: str) -> str:
    """``rival`` for the low-spp path tracers, else ``mode``."""
    return "rival" if method in RIVALS else "mode"


def build_runs(cases: list[SceneCase], cfg: BenchConfig) -> list[Run]:
    """Stage 2: the matrix, duplicate-free, in scene, method, backend, setting order."""
    runs, seen = [], set()

    def add(run):
        if run not in seen:
            seen.add(run)
            runs.append(run)

    for case in cases:
        for method in cfg.methods:
            role = role_of(method)
            # the reference's path depth, so that depth truncation is no part of the error
            depth = {"max_depth": int(cfg.ref_max_depth)} \
                if role == "rival" and cfg.ref_max_depth else {}
            for backend in (b for b in cfg.backends if runs_on(method, b, cfg.twins)):
                sweep = {**cfg.sweep, **cfg.backend_sweep.get(backend, {})}
                points = [coerce_settings(p, case.scene) for p in sweep_points(sweep, cfg.sweep_mode)]
                first = None
                for p in points:
                    s = tuple(sorted({**depth, **{k: v for k, v in p.items()
                                                  if applies(k, method, backend)}}.items()))
                    first = s if first is None else first
                    add(Run(case.name, method, backend, s, role=role))
                # the full-pipeline baseline is the slicers' (a path tracer plans nothing away)
                if cfg.features_check and role == "mode" and method in vm.METHODS and \
                        first is not None and \
                        (cfg.features_backends is None or backend in cfg.features_backends):
                    add(Run(case.name, method, backend, tuple(sorted(first + (("features", "full"),))),
                            role="full_features"))
        for peer in cfg.peers:
            add(Run(case.name, peer, peer_backend(peer), (), role="peer"))
    return runs


def peer_backend(peer: str) -> str:
    """What a peer's rows name as backend (:attr:`bench.peers.PeerInfo.backend`)."""
    return PEERS[peer].backend if peer in PEERS else peer


def reference_methods(names) -> list[str]:
    """The ground truths a run of methods and peers ``names`` needs: the primary
    reference of each and ``pathtrace``, ``raymarch_single`` first."""
    refs = []
    for m in list(names) + ["pathtrace"]:
        p = PRIMARY_REFERENCE.get(m, "pathtrace")
        if p not in refs:
            refs.append(p)
    return sorted(refs, key=lambda m: (m != "raymarch_single", m))


def unsupported(run: Run) -> Optional[str]:
    """Why the registry cannot run ``run.method`` on ``run.backend`` (None: it can)."""
    if run.method not in vm.METHODS:
        return f"unknown method {run.method!r}"
    try:
        backend = vm.resolve_backend(run.backend)
    except vm.MethodError as exc:
        return str(exc)
    if backend not in vm.METHODS[run.method].backends:
        return f"method {run.method} does not run on {run.backend}"
    return None


def build_seconds(case: SceneCase, run: Run, first) -> Optional[float]:
    """The resident build a method's frames stand on, from its first frame's
    info: the medium's :class:`volgi.render.Renderer` (shared by a case's
    methods) plus what that frame built of its own (majorant, masses, coarse
    medium, renderer); apart from every frame time. None where none is reported."""
    info = first.info or {}
    base = info.get("renderer_build_seconds")
    return None if base is None else float(base + info.get("resident_build_seconds", 0.0))
