"""Lookups per path in a dense medium against a thin one (issue 20's tracking goal).

``python -m bench.dense_tracking [--size 24] [--spp 2] [--modes delta,grid] [--light-z 1]``
renders the 16^3 sphere of ``tests/test_extremes.py`` (albedo 0.9, HG 0.3)
at density 3 (thin, optical diameter ~5) and 3e5 (dense) with ``pathtrace``
for each ``majorant`` mode (``delta``: the majorant grid alone, the tracker
before regular tracking; ``grid``: the default, regular tracking in blocks
denser than ``REGULAR_DEPTH`` per voxel), and the photon pass of
``photon_grid`` on both, and prints lookups per path, the ratio dense/thin,
seconds and the image mean.
"""
from __future__ import annotations

import argparse
import time

import measure  # noqa: F401  (wires the backends)
from volgi.render import render
from volgi.scene import CameraSpec, LightSpec, MediumSpec, PhaseSpec, RenderSpec, Scene, \
    VolumeSpec


def sphere(density: float, size: int, light_z: float = 1.0) -> Scene:
    """``light_z`` 1: the light travels away from the camera side (the issue's
    case: the camera sees the dark side); -1: towards it (the lit side)."""
    return Scene(name="dense_sphere", volume=VolumeSpec(source="sphere", resolution=(16, 16, 16)),
                 medium=MediumSpec(density_scale=density, albedo=(0.9,) * 3,
                                   phase=PhaseSpec("hg", g=0.3)),
                 light=LightSpec(direction=(0.0, 0.0, light_z), irradiance=(1.0, 1.0, 1.0)),
                 render=RenderSpec(slices=64, light_buffer=32),
                 camera=CameraSpec(width=size, height=size))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=24)
    ap.add_argument("--spp", type=int, default=2)
    ap.add_argument("--modes", default="delta,grid")
    ap.add_argument("--photons", type=int, default=4096)
    ap.add_argument("--backend", default="warp-cpu")
    ap.add_argument("--light-z", type=float, default=1.0,
                    help="1: the issue's case, camera on the dark side; -1: on the lit side")
    args = ap.parse_args(argv)
    paths = args.size * args.size * args.spp
    print(f"{'tracker':18s} {'thin':>9s} {'dense':>9s} {'ratio':>7s} {'s thin':>8s} "
          f"{'s dense':>8s}  lookups per path; image mean thin / dense")
    for mode in args.modes.split(","):
        row = []
        for density in (3.0, 3.0e5):
            sc = sphere(density, args.size, args.light_z)
            t0 = time.perf_counter()
            r = render(sc, "pathtrace", args.backend, spp=args.spp, seed=3, majorant=mode,
                       count_lookups=True)
            row.append((r.info["volume_lookups"] / paths, time.perf_counter() - t0,
                        float(r.image.mean())))
        _print(f"pathtrace {mode}", row)
    row = []
    for density in (3.0, 3.0e5):
        t0 = time.perf_counter()
        r = render(sphere(density, args.size, args.light_z), "photon_grid", args.backend,
                   photons=args.photons, count_lookups=True)
        row.append((r.info["photon_lookups"] / args.photons, time.perf_counter() - t0,
                    float(r.image.mean())))
    _print("photons grid", row)
    return 0


def _print(label, row):
    (a, ta, ma), (b, tb, mb) = row
    print(f"{label:18s} {a:9.1f} {b:9.1f} {b / max(a, 1e-9):7.1f} {ta:8.2f} {tb:8.2f}  "
          f"{ma:.4f} / {mb:.4f}")


if __name__ == "__main__":
    raise SystemExit(main())
