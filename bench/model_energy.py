"""How much of the path tracer's light each fast model keeps, per scene.

``python -m bench.model_energy [--scenes NAMES]`` renders every fast
model (``octaves``, ``multiple_ec``, ``two_stream``) and ``shadowed`` on
``warp-cpu`` at the shipped defaults and prints each image's sum over the cached 8192-spp ``pathtrace`` reference's
(:func:`bench.calibration_fit.load_targets`), beside the scene's albedo and
the cosine between the light's travel and the view. Below 1 the model is too
dark: where the eye sees light scattered back towards the light, a buffer
swept only along the light cannot carry it (``two_stream`` sweeps back too).
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

from volgi.registry import KNISS, light_buffer_methods
from volgi.registry import METHODS as REGISTRY
from volgi.render import render
from volgi.scene_stats import view_light_cosine

from .calibrate import DEFAULT_MAX_DEPTH, DEFAULT_SPP, MODELS
from .calibration_fit import load_targets
from .calibration_sets import resolve_groups

#: the fitted models and the single-scattering baseline
METHODS = MODELS + tuple(m for m in light_buffer_methods(KNISS) if not REGISTRY[m].indirect)
DEFAULT_SCENES = ("test00_cloud_front,test04_slab_side,test01_cloud_side,test03_slab_front,"
                  "test06_sphere_front,test07_sphere_side")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.model_energy",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default=DEFAULT_SCENES, help="calib-test scene names")
    args = ap.parse_args(argv)
    wanted = args.scenes.split(",")
    (group, scenes), = resolve_groups("calib-test")
    chosen = sorted((s for s in scenes if s.name in wanted), key=lambda s: wanted.index(s.name))
    targets = load_targets([(group, chosen)], DEFAULT_SPP, DEFAULT_MAX_DEPTH, log=lambda s: None)
    print("| scene | albedo | light vs view cos | " + " | ".join(METHODS) + " |")
    print("|---|---|---|" + "---|" * len(METHODS))
    for t in targets:
        ratios = [render(t.scene, m, "warp-cpu", medium=t.medium).image.sum() / t.reference.sum()
                  for m in METHODS]
        print(f"| {t.scene.name} | {np.mean(t.scene.medium.albedo):.3f} | "
              f"{view_light_cosine(t.scene):.2f} | " + " | ".join(f"{r:.2f}" for r in ratios) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
