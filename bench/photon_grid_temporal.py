"""Elek's temporal scheme for a moving light: error, lag and flicker per frame.

``python -m bench.photon_grid_temporal [--scene sphere] [--frames 12] [--size 64]
[--photons 65536] [--degrees 1] [--out DIR]`` turns the light ``--degrees`` a
frame about the vertical axis and renders each frame with ``photon_grid`` at
``refresh`` 1 (every photon re-shot), 0.5 and 0.25 (that share re-shot and
blended into the grid). Each frame is scored by relative L2 against the same
frame at refresh 1 with 16x the photons (a converged grid that follows the
light), and the flicker is the relative L2 between consecutive frames over the
reference's own change between them. A study of :mod:`bench.study`: one case
per refresh fraction, rows in ``DIR/photon_grid_temporal.json`` (the reference
sequence is rendered once per run and shared by the cases).
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np
from skimage.metrics import normalized_root_mse

from volgi.render import Renderer
from volgi.scene_io import load_scene
from volgi.scenes import builtin_scenes

from .study import Case, Study, main

REFRESH = (1.0, 0.5, 0.25)
_REFERENCES: dict = {}


def _turned(scene, degrees):
    a = np.radians(degrees)
    x, y, z = scene.light.direction
    d = (x * np.cos(a) + z * np.sin(a), y, -x * np.sin(a) + z * np.cos(a))
    return dataclasses.replace(scene, light=dataclasses.replace(scene.light, direction=d))


def sequence(scenes, photons, refresh, backend):
    """Every frame in order on one resident medium, from no kept grid: images
    and photon-pass seconds."""
    rd = Renderer(scenes[0], backend)
    imgs, secs = [], []
    for sc in scenes:
        r = rd.render("photon_grid", scene=sc, photons=photons, refresh=refresh)
        imgs.append(r.image)
        secs.append(r.info["photon_seconds"])
    return imgs, secs


def _scenes(args) -> list:
    base = load_scene(builtin_scenes()[args.scene]).with_camera(width=args.size, height=args.size)
    return [_turned(base, k * args.degrees) for k in range(args.frames)]


def _reference(args) -> list:
    key = (args.scene, args.frames, args.size, args.photons, args.degrees, args.backend)
    if key not in _REFERENCES:
        _REFERENCES[key] = sequence(_scenes(args), 16 * args.photons, 1.0, args.backend)[0]
    return _REFERENCES[key]


class PhotonGridTemporal(Study):
    name = "photon_grid_temporal"
    summary = __doc__.splitlines()[0]
    default_out = "out/photon_grid_temporal"

    def add_arguments(self, p):
        p.add_argument("--scene", default="sphere")
        p.add_argument("--frames", type=int, default=12)
        p.add_argument("--size", type=int, default=64)
        p.add_argument("--photons", type=int, default=1 << 16)
        p.add_argument("--degrees", type=float, default=1.0)
        p.add_argument("--backend", default="warp-cpu")

    def cases(self, args):
        if args.scene not in builtin_scenes():
            raise ValueError(f"--scene: no built-in scene {args.scene} "
                             f"(expected {', '.join(builtin_scenes())})")
        return [Case(f"refresh={r:g}", {"refresh": r}) for r in REFRESH]

    def run(self, case, args):
        ref = _reference(args)
        t0 = time.perf_counter()
        imgs, secs = sequence(_scenes(args), args.photons, case.params["refresh"], args.backend)
        wall = time.perf_counter() - t0
        err = [normalized_root_mse(r, i) for r, i in zip(ref, imgs)]
        flick = [normalized_root_mse(imgs[k - 1], imgs[k]) /
                 max(normalized_root_mse(ref[k - 1], ref[k]), 1e-12) for k in range(2, len(imgs))]
        return [dict(refresh=case.params["refresh"], error_mean=float(np.mean(err[1:])),
                     error=[float(e) for e in err], flicker_mean=float(np.mean(flick)),
                     photon_ms_per_frame=1e3 * float(np.mean(secs[1:])), wall_s=wall)]

    def report(self, rows, args):
        print(f"{args.scene}, light turning {args.degrees} deg a frame, {args.frames} frames, "
              f"{args.photons} photons; error against 16x photons at refresh 1")
        for r in sorted(rows, key=lambda r: -r["refresh"]):
            print(f"refresh {r['refresh']:4.2f}: error {r['error_mean']:.4f} (frames 1..), "
                  f"flicker {r['flicker_mean']:.2f}x the reference's change, photon pass "
                  f"{r['photon_ms_per_frame']:.0f} ms a frame")


STUDY = PhotonGridTemporal()

if __name__ == "__main__":
    raise SystemExit(main(STUDY))
