"""Elek's temporal scheme for a moving light: error, lag and flicker per frame.

``python -m bench.photon_grid_temporal [--scene sphere] [--frames 12] [--size 64]
[--photons 65536] [--degrees 1]`` turns the light ``--degrees`` a frame about
the vertical axis and renders each frame with ``photon_grid`` at ``refresh`` 1
(every photon re-shot), 0.5 and 0.25 (that share re-shot and blended into the
grid). Each frame is scored by relative L2 against the same frame at refresh 1
with 16x the photons (a converged grid that follows the light), and the flicker
is the relative L2 between consecutive frames over the reference's own
change between them. Prints one row per refresh fraction and writes
``temporal.json`` under ``--out``.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np
from skimage.metrics import normalized_root_mse

import gpu_warp.photon_grid as pg
from measure.environment import run_record
from volgi.render import render
from volgi.scene_io import load_scene
from volgi.scenes import builtin_scenes


def _turned(scene, degrees):
    a = np.radians(degrees)
    x, y, z = scene.light.direction
    d = (x * np.cos(a) + z * np.sin(a), y, -x * np.sin(a) + z * np.cos(a))
    return dataclasses.replace(scene, light=dataclasses.replace(scene.light, direction=d))


def sequence(scenes, photons, refresh, backend):
    pg.CACHE.entries.clear()
    imgs, secs = [], []
    for sc in scenes:
        r = render(sc, "photon_grid", backend, photons=photons, refresh=refresh)
        imgs.append(r.image)
        secs.append(r.info["photon_seconds"])
    return imgs, secs


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="sphere")
    ap.add_argument("--frames", type=int, default=12)
    ap.add_argument("--size", type=int, default=64)
    ap.add_argument("--photons", type=int, default=1 << 16)
    ap.add_argument("--degrees", type=float, default=1.0)
    ap.add_argument("--backend", default="warp-cpu")
    ap.add_argument("--out", default="bench/results/photon_grid")
    args = ap.parse_args(argv)
    base = load_scene(builtin_scenes()[args.scene]).with_camera(width=args.size, height=args.size)
    scenes = [_turned(base, k * args.degrees) for k in range(args.frames)]
    ref, _ = sequence(scenes, 16 * args.photons, 1.0, args.backend)
    rows = []
    print(f"{args.scene}, light turning {args.degrees} deg a frame, {args.frames} frames, "
          f"{args.photons} photons; error against 16x photons at refresh 1")
    for refresh in (1.0, 0.5, 0.25):
        t0 = time.perf_counter()
        imgs, secs = sequence(scenes, args.photons, refresh, args.backend)
        wall = time.perf_counter() - t0
        err = [normalized_root_mse(r, i) for r, i in zip(ref, imgs)]
        flick = [normalized_root_mse(imgs[k - 1], imgs[k]) /
                 max(normalized_root_mse(ref[k - 1], ref[k]), 1e-12) for k in range(2, len(imgs))]
        rows.append(dict(refresh=refresh, error_mean=float(np.mean(err[1:])), error=err,
                         flicker_mean=float(np.mean(flick)), photon_ms_per_frame=1e3 * float(
                             np.mean(secs[1:])), wall_s=wall))
        print(f"refresh {refresh:4.2f}: error {rows[-1]['error_mean']:.4f} (frames 1..), flicker "
              f"{rows[-1]['flicker_mean']:.2f}x the reference's change, photon pass "
              f"{rows[-1]['photon_ms_per_frame']:.0f} ms a frame", flush=True)
    Path(args.out).mkdir(parents=True, exist_ok=True)
    (Path(args.out) / "temporal.json").write_text(json.dumps(dict(
        environment=run_record("bench.photon_grid_temporal", argv), args=vars(args), rows=rows),
        indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
