"""The methods on the held-out calibration scenes, against their committed references.

``python -m bench.heldout [--backend warp-cpu] [--methods a,b] [--rival-spp 4,16]
[--option METHOD:KEY=VALUE ...] [--out DIR]`` renders each of the 15 ``calib-test`` scenes
(:mod:`bench.calibration_sets`: clouds, slabs, spheres, wax blocks and a head
phantom, albedo 0.5-0.999, g -0.5-0.9, optical thickness 0.1-50, lit from the
front, the side and behind; 32x32 pixels, 128 slices, 32^3 voxels) with every
method of the registry that carries multiply scattered light on the backend
(default; ``--methods`` picks), and the rival ``pathtrace_oidn`` at each of
``--rival-spp``. Each image is measured against the scene's 8192-spp
``pathtrace`` reference that ``volgi calibrate`` rendered and committed in
``bench/results/calibration/references.npz``, beside that reference's noise
floor. No method was fitted to these scenes: the fitted models were fitted to
``calib-train``, the 3-D methods to nothing.

One row per scene and method: relative L2, the floor, the seconds of one
frame (a warm-up first: kernels compiled, light state forgotten before the
timed call, so a method that keeps its light solves it anew). A study of
:mod:`bench.study`; the report prints the mean per method and how many scenes
are within 0.10.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from measure.metrics import noise_rel_l2, rel_l2
from measure.timing import WallClock, backend_sync
from volgi.registry import METHODS, forget_light_state
from volgi.render import render, resolve_backend
from volgi.transfer_functions import prepare_medium

from .calibration_sets import generated_set
from .study import Case, Study, main, parse_options, pick_methods

REFERENCES = Path(__file__).resolve().parent / "results" / "calibration" / "references.npz"
RIVAL = "pathtrace_oidn"
GOAL = 0.10


def heldout_methods(backend: str) -> tuple[str, ...]:
    """Every approximation on ``backend`` that carries multiply scattered light."""
    return tuple(n for n, m in METHODS.items()
                 if m.is_slicer and m.indirect and backend in m.backends)


def _scenes() -> dict:
    return {sc.name: sc for sc in generated_set("test")}


def _reference(name: str):
    with np.load(REFERENCES) as z:
        return z[f"{name}__image"], z[f"{name}__std_error"]


class Heldout(Study):
    name = "heldout"
    summary = __doc__.splitlines()[0]
    default_out = "out/heldout"

    def add_arguments(self, p):
        p.add_argument("--backend", default="warp-cpu")
        p.add_argument("--methods", default="", help="comma-separated (default: every "
                       "approximation that carries multiply scattered light)")
        p.add_argument("--rival-spp", default="4,16", help="pathtrace_oidn's spp, comma-separated")
        p.add_argument("--option", action="append", default=[], metavar="METHOD:KEY=VALUE",
                       help="a method's render option (repeatable), part of the case key: "
                       "the settings a planner would choose, e.g. photon_grid:photons=2097152; "
                       "render:KEY=VALUE sets a scene [render] key for every method run "
                       "(render:light_buffer=128)")

    def devices(self, args):
        return {"backend": resolve_backend(args.backend)}

    def _methods(self, args) -> tuple[str, ...]:
        return pick_methods(args.methods, heldout_methods(resolve_backend(args.backend)))

    def cases(self, args):
        spps = [int(s) for s in args.rival_spp.split(",") if s]
        opts = parse_options(args.option)
        scene_keys = opts.pop("render", {})
        methods = self._methods(args)
        bad = sorted(set(opts) - set(methods))
        if bad:
            raise ValueError(f"--option: {', '.join(bad)} is not among the methods run")
        runs = [(m, opts.get(m, {})) for m in methods] + [(RIVAL, {"spp": s}) for s in spps]
        tail = "".join(f"+render.{k}={v}" for k, v in scene_keys.items())
        return [Case(f"{name}/{m}" + "".join(f"+{k}={v}" for k, v in o.items()) + tail,
                     dict(scene=name, method=m, options=o, render=scene_keys))
                for name in _scenes() for m, o in runs]

    def run(self, case, args):
        p = case.params
        backend = resolve_backend(args.backend)
        scene = _scenes()[p["scene"]].with_render(**p.get("render", {}))
        ref, se = _reference(p["scene"])
        opts = dict(p["options"], medium=prepare_medium(scene))
        render(scene, p["method"], backend, **{**opts, **({"seed": 7} if "spp" in opts else {})})
        forget_light_state()
        res, seconds = WallClock(backend_sync(backend))(
            lambda: render(scene, p["method"], backend, **opts))
        err = rel_l2(ref, np.asarray(res.image, np.float64))
        return [dict(scene=p["scene"], method=p["method"], backend=backend,
                     options={**p["options"], **{f"render.{k}": v
                                                 for k, v in p.get("render", {}).items()}},
                     rel_l2=float(err), noise_floor=noise_rel_l2(ref, se), seconds=seconds,
                     within_goal=bool(err <= GOAL))]

    def report(self, rows, args):
        by: dict = {}
        for r in rows:
            label = r["method"] + "".join(f" {v} {k}" for k, v in r["options"].items())
            by.setdefault(label, []).append(r)
        out = {}
        print(f"{'method':24s} {'mean rel L2':>11s} {'within 0.10':>11s} {'mean s':>8s}")
        for label, rs in by.items():
            out[label] = dict(mean_rel_l2=float(np.mean([r["rel_l2"] for r in rs])),
                              within=sum(r["within_goal"] for r in rs), scenes=len(rs),
                              mean_seconds=float(np.mean([r["seconds"] for r in rs])))
            o = out[label]
            print(f"{label:24s} {o['mean_rel_l2']:11.3f} {o['within']:>7d}/{o['scenes']:<3d}"
                  f" {o['mean_seconds']:8.3f}")
        return out


STUDY = Heldout()

if __name__ == "__main__":
    raise SystemExit(main(STUDY))
