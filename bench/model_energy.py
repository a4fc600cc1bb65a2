"""How much of the path tracer's light each fast model keeps, per scene.

``python -m bench.model_energy [--scenes NAMES] [--out DIR]`` renders every
fast model (``octaves``, ``multiple_ec``, ``two_stream``) and ``shadowed`` on
``warp-cpu`` at the shipped defaults and prints each image's sum over the
cached 8192-spp ``pathtrace`` reference's
(:func:`bench.calibration_fit.load_targets`), beside the scene's albedo and
the cosine between the light's travel and the view. Below 1 the model is too
dark: where the eye sees light scattered back towards the light, a buffer
swept only along the light cannot carry it (``two_stream`` sweeps back too).
A study of :mod:`bench.study`: one case per scene.
"""
from __future__ import annotations

import numpy as np

from volgi.registry import KNISS, light_buffer_methods
from volgi.registry import METHODS as REGISTRY
from volgi.render import render
from volgi.scene_stats import view_light_cosine

from .calibrate import DEFAULT_MAX_DEPTH, DEFAULT_SPP, MODELS
from .calibration_fit import load_targets
from .calibration_sets import resolve_groups
from .study import Case, Study, main

#: the fitted models and the single-scattering baseline
METHODS = MODELS + tuple(m for m in light_buffer_methods(KNISS) if not REGISTRY[m].indirect)
DEFAULT_SCENES = ("test00_cloud_front,test04_slab_side,test01_cloud_side,test03_slab_front,"
                  "test06_sphere_front,test07_sphere_side")


class ModelEnergy(Study):
    name = "model_energy"
    summary = __doc__.splitlines()[0]

    def add_arguments(self, p):
        p.add_argument("--scenes", default=DEFAULT_SCENES, help="calib-test scene names")

    def cases(self, args):
        return [Case(name) for name in args.scenes.split(",") if name]

    def run(self, case, args):
        (group, scenes), = resolve_groups("calib-test")
        chosen = [s for s in scenes if s.name == case.key]
        if not chosen:
            raise ValueError(f"--scenes: {case.key} is not a calib-test scene")
        t, = load_targets([(group, chosen)], DEFAULT_SPP, DEFAULT_MAX_DEPTH, log=lambda s: None)
        ratios = {m: float(render(t.scene, m, "warp-cpu", medium=t.medium).image.sum()
                           / t.reference.sum()) for m in METHODS}
        return [dict(scene=case.key, albedo=float(np.mean(t.scene.medium.albedo)),
                     light_view_cos=float(view_light_cosine(t.scene)), **ratios)]

    def report(self, rows, args):
        print("| scene | albedo | light vs view cos | " + " | ".join(METHODS) + " |")
        print("|---|---|---|" + "---|" * len(METHODS))
        for r in rows:
            print(f"| {r['scene']} | {r['albedo']:.3f} | {r['light_view_cos']:.2f} | "
                  + " | ".join(f"{r[m]:.2f}" for m in METHODS) + " |")


STUDY = ModelEnergy()

if __name__ == "__main__":
    raise SystemExit(main(STUDY))
