"""Lookups per path in a dense medium against a thin one (issue 20's tracking goal).

``python -m bench.dense_tracking [--size 24] [--spp 2] [--modes delta,grid]
[--light-z 1] [--out DIR]`` renders the 16^3 sphere of ``tests/test_extremes.py``
(albedo 0.9, HG 0.3) at density 3 (thin, optical diameter ~5) and 3e5 (dense)
with ``pathtrace`` for each ``majorant`` mode (``delta``: the majorant grid
alone, the tracker before regular tracking; ``grid``: the default, regular
tracking in blocks denser than ``REGULAR_DEPTH`` per voxel), and the photon
pass of ``photon_grid`` on both, and prints lookups per path, the ratio
dense/thin, seconds and the image mean. A study of :mod:`bench.study`: one
case per tracker and density, rows in ``DIR/dense_tracking.json``.
"""
from __future__ import annotations

import time

from volgi.render import render
from volgi.scene import CameraSpec, LightSpec, MediumSpec, PhaseSpec, RenderSpec, Scene, \
    VolumeSpec

from .study import Case, Study, main

DENSITIES = (3.0, 3.0e5)
PHOTONS = "photons"


def sphere(density: float, size: int, light_z: float = 1.0) -> Scene:
    """``light_z`` 1: the light travels away from the camera side (the issue's
    case: the camera sees the dark side); -1: towards it (the lit side)."""
    return Scene(name="dense_sphere", volume=VolumeSpec(source="sphere", resolution=(16, 16, 16)),
                 medium=MediumSpec(density_scale=density, albedo=(0.9,) * 3,
                                   phase=PhaseSpec("hg", g=0.3)),
                 light=LightSpec(direction=(0.0, 0.0, light_z), irradiance=(1.0, 1.0, 1.0)),
                 render=RenderSpec(slices=64, light_buffer=32),
                 camera=CameraSpec(width=size, height=size))


def _lookups(tracker: str, density: float, args) -> tuple[float, float, float]:
    """``(lookups a path, seconds, image mean)``; a photon is a path."""
    sc = sphere(density, args.size, args.light_z)
    t0 = time.perf_counter()
    if tracker == PHOTONS:
        r = render(sc, "photon_grid", args.backend, photons=args.photons, count_lookups=True)
        per = r.info["photon_lookups"] / args.photons
    else:
        r = render(sc, "pathtrace", args.backend, spp=args.spp, seed=3, majorant=tracker,
                   count_lookups=True)
        per = r.info["volume_lookups"] / (args.size * args.size * args.spp)
    return per, time.perf_counter() - t0, float(r.image.mean())


class DenseTracking(Study):
    name = "dense_tracking"
    summary = __doc__.splitlines()[0]
    default_out = "out/dense_tracking"

    def add_arguments(self, p):
        p.add_argument("--size", type=int, default=24)
        p.add_argument("--spp", type=int, default=2)
        p.add_argument("--modes", default="delta,grid")
        p.add_argument("--photons", type=int, default=4096)
        p.add_argument("--backend", default="warp-cpu")
        p.add_argument("--light-z", type=float, default=1.0,
                       help="1: the issue's case, camera on the dark side; -1: on the lit side")

    def cases(self, args):
        trackers = [m for m in args.modes.split(",") if m] + [PHOTONS]
        return [Case(f"{t}/{d:g}", {"tracker": t, "density": d})
                for t in trackers for d in DENSITIES]

    def run(self, case, args):
        p = case.params
        per, seconds, mean = _lookups(p["tracker"], p["density"], args)
        return [dict(tracker=p["tracker"], density=p["density"], lookups_per_path=per,
                     seconds=seconds, image_mean=mean, backend=args.backend)]

    def report(self, rows, args):
        print(f"{'tracker':18s} {'thin':>9s} {'dense':>9s} {'ratio':>7s} {'s thin':>8s} "
              f"{'s dense':>8s}  lookups per path; image mean thin / dense")
        by = {(r["tracker"], r["density"]): r for r in rows}
        out = {}
        for t in dict.fromkeys(r["tracker"] for r in rows):
            a, b = by.get((t, DENSITIES[0])), by.get((t, DENSITIES[1]))
            if not (a and b):
                continue
            ratio = b["lookups_per_path"] / max(a["lookups_per_path"], 1e-9)
            out[t] = ratio
            label = "photons grid" if t == PHOTONS else f"pathtrace {t}"
            print(f"{label:18s} {a['lookups_per_path']:9.1f} {b['lookups_per_path']:9.1f} "
                  f"{ratio:7.1f} {a['seconds']:8.2f} {b['seconds']:8.2f}  "
                  f"{a['image_mean']:.4f} / {b['image_mean']:.4f}")
        return {"dense_over_thin": out}


STUDY = DenseTracking()

if __name__ == "__main__":
    raise SystemExit(main(STUDY))
