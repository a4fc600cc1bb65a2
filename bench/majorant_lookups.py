"""Volume lookups per path-traced sample with the majorant grid and without.

``python -m bench.majorant_lookups [--size 32] [--spp 32] [--backend warp-cpu]``
renders every built-in scene with ``majorant="global"`` (one majorant, the
densest voxel's) and ``"grid"`` (per block of ``gpu_warp.majorant.DEFAULT_BLOCK``
voxels) at the same seed, counting every lookup of free flight and next-event
estimation, and prints lookups per sample, the image means (the same estimator:
they agree within noise) and the relative error reported for each.
"""
from __future__ import annotations

import argparse

from volgi.render import render
from volgi.scene_io import load_scene
from volgi.scenes import builtin_scenes
from volgi.transfer_functions import prepare_medium


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=32)
    ap.add_argument("--spp", type=int, default=32)
    ap.add_argument("--backend", default="warp-cpu")
    args = ap.parse_args(argv)
    samples = args.size * args.size * args.spp
    print(f"{'scene':10s} {'global':>8s} {'grid':>8s}  lookups per sample; image mean global / grid")
    for name, path in builtin_scenes().items():
        sc = load_scene(path).with_camera(width=args.size, height=args.size)
        med = prepare_medium(sc)
        out = {}
        for majorant in ("global", "grid"):
            r = render(sc, "pathtrace", args.backend, medium=med, spp=args.spp, seed=3,
                       majorant=majorant, count_lookups=True)
            out[majorant] = (r.info["volume_lookups"] / samples, float(r.image.mean()),
                             r.info["rel_error"])
        g, b = out["global"], out["grid"]
        print(f"{name:10s} {g[0]:8.1f} {b[0]:8.1f}  {g[1]:.4f} / {b[1]:.4f} "
              f"(rel. error {g[2]:.2f} / {b[2]:.2f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
