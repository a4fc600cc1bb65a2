"""The fast models against the rival, on one device: who reaches an error first?

``python -m bench.rival_bench --backend warp-cuda --out DIR`` renders every
built-in scene at its own size (or ``--size``) with:

- the converged path tracer (``--ref-spp``, the reference; its noise floor as
  relative L2 is recorded beside every figure),
- the rival: ``pathtrace_oidn`` at 1, 2, 4, 8, 16, 64 spp (path tracing plus
  OIDN's denoiser, on OIDN's CUDA device on a CUDA backend),
- the slicer models (``multiple`` of the seed, ``octaves``, ``multiple_ec``,
  ``two_stream``, the 3-D ``diffusion`` and ``photon_grid``, and ``shadowed``
  for scale; ``--methods`` picks some) at the scene's slices, with
  ``--option METHOD:KEY=VALUE`` settings (``photon_grid:photons=2097152``); a
  method that keeps light state is timed with a new light each call,

timing each as the bench does (one warm-up, then the median of ``--repeat``
synchronised wall-clock calls; the rival's time includes the denoiser), and
writes ``rival.json``: per scene, every row's error and time, and for a target
error (10% relative L2 by default) the fastest setting of each family that
reaches it and the ratio of the rival's time to the best fast model's, and
to the best of the non-fitted ones (the registry's light-state methods: no
coefficient fitted to a reference). A study
of :mod:`bench.study`: one case per scene; the summary is the record's
``meta.report``.
"""
from __future__ import annotations

import json
import math

import numpy as np

from volgi.models import PARAMS as MODEL_PARAMS
from volgi.registry import KNISS, METHODS, SLICER_METHODS, light_buffer_methods
from volgi.render import render, resident_renderer, resolve_backend
from volgi.scene_io import load_scene
from volgi.scenes import builtin_scenes
from volgi.transfer_functions import prepare_medium

from measure.metrics import noise_rel_l2, rel_l2
from measure.timing import WallClock, time_render

from .study import Case, Study, main, parse_options, pick_methods

RIVAL_SPP = (1, 2, 4, 8, 16, 64)
#: the fast multiple-scattering models (every model of volgi.models), the seed's beside
MODELS = tuple(MODEL_PARAMS) + tuple(m for m in light_buffer_methods(KNISS)
                                     if METHODS[m].indirect)
#: the non-fitted fast methods: the 3-D ones, whose light transport is solved, not fitted
UNFITTED = tuple(m for m in SLICER_METHODS if METHODS[m].light_state)
FAST = light_buffer_methods() + UNFITTED


def timed(fn, backend: str, repeat: int) -> tuple:
    t = time_render(fn, repeat, backend, max_s=4.0)
    return t.result, float(np.median(t.times))


def fast_render(sc, method: str, backend: str, med, options: dict):
    """One frame of a fast ``method``: with a new light where it keeps light
    state (the honest cost of reaching its error once)."""
    if METHODS[method].light_state:
        resident_renderer(sc, med, backend).forget_light()
    return render(sc, method, backend, medium=med, **options)


def scene_rows(name: str, backend: str, size, ref_spp: int, repeat: int,
               methods=FAST, options=None) -> dict:
    sc = load_scene(builtin_scenes()[name])
    if size:
        sc = sc.with_camera(width=size, height=size)
    med = prepare_medium(sc)
    ref, ref_s = WallClock()(lambda: render(sc, "pathtrace", backend, medium=med, spp=ref_spp,
                                            seed=12345))
    out = {"reference": {"spp": ref_spp, "seconds": ref_s,
                         "noise_rel_l2": noise_rel_l2(ref.image, ref.std_error)},
           "rows": []}
    for spp in RIVAL_SPP:
        for method in ("pathtrace", "pathtrace_oidn"):
            res, sec = timed(lambda: render(sc, method, backend, medium=med, spp=spp, seed=7),
                             backend, repeat)
            out["rows"].append(dict(method=method, spp=spp, seconds=sec,
                                    rel_l2=rel_l2(ref.image, res.image)))
    for method in methods:
        if backend not in METHODS[method].backends:
            out["rows"].append(dict(method=method, skipped=f"not on {backend}"))
            continue
        opts = (options or {}).get(method, {})
        res, sec = timed(lambda: fast_render(sc, method, backend, med, opts), backend, repeat)
        out["rows"].append(dict(method=method, slices=sc.render.slices, seconds=sec,
                                options=opts, rel_l2=rel_l2(ref.image, res.image)))
    return out


def fastest_within(rows, families, target: float):
    ok = [r for r in rows if r.get("method") in families and r.get("rel_l2", math.inf) <= target]
    return min(ok, key=lambda r: r["seconds"]) if ok else None


def summarise(scenes: dict, target: float) -> dict:
    out = {}
    for name, d in scenes.items():
        rival = fastest_within(d["rows"], ("pathtrace_oidn",), target)
        fast = fastest_within(d["rows"], MODELS + UNFITTED, target)
        unfitted = fastest_within(d["rows"], UNFITTED, target)
        best = {m: min((r["rel_l2"] for r in d["rows"] if r.get("method") == m
                        and "rel_l2" in r), default=None) for m in FAST + ("pathtrace_oidn",)}
        ratio = lambda f: rival["seconds"] / f["seconds"] if rival and f else None  # noqa
        out[name] = dict(target=target, rival=rival, fast=fast, unfitted=unfitted,
                         best_error=best, rival_over_fast=ratio(fast),
                         rival_over_unfitted=ratio(unfitted))
    return out


class RivalBench(Study):
    name = "rival"
    summary = __doc__.splitlines()[0]
    default_out = "out/rival"

    def add_arguments(self, p):
        p.add_argument("--backend", default="warp")
        p.add_argument("--scenes", default=",".join(builtin_scenes()))
        p.add_argument("--size", type=int, default=None, help="image side (default: the scene's)")
        p.add_argument("--ref-spp", type=int, default=4096)
        p.add_argument("--repeat", type=int, default=5)
        p.add_argument("--target", type=float, default=0.10)
        p.add_argument("--methods", default="", help="fast methods, comma-separated "
                       f"(default all: {', '.join(FAST)})")
        p.add_argument("--option", action="append", default=[], metavar="METHOD:KEY=VALUE",
                       help="a fast method's render option (repeatable)")

    def devices(self, args):
        return {"backend": resolve_backend(args.backend)}

    def cases(self, args):
        return [Case(name) for name in args.scenes.split(",") if name]

    def run(self, case, args):
        d = scene_rows(case.key, resolve_backend(args.backend), args.size, args.ref_spp,
                       args.repeat, pick_methods(args.methods, FAST), parse_options(args.option))
        print(case.key, json.dumps(summarise({case.key: d}, args.target)[case.key], default=str),
              flush=True)
        return ([dict(scene=case.key, kind="reference", **d["reference"])]
                + [dict(scene=case.key, kind="render", **r) for r in d["rows"]])

    def report(self, rows, args):
        return summarise(scenes_of(rows), args.target)


def scenes_of(rows: list[dict]) -> dict:
    """The stored rows as :func:`summarise` takes them: per scene, reference and rows."""
    out = {}
    for r in rows:
        d = out.setdefault(r["scene"], {"reference": None, "rows": []})
        body = {k: v for k, v in r.items() if k not in ("scene", "kind", "case", "args", "key",
                                                        "status", "case_s")}
        if r["kind"] == "reference":
            d["reference"] = body
        else:
            d["rows"].append(body)
    return out


STUDY = RivalBench()


if __name__ == "__main__":
    raise SystemExit(main(STUDY))
