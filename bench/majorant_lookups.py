"""Volume lookups per path-traced sample, and seconds, for each majorant mode.

``python -m bench.majorant_lookups [--size 32] [--spp 32] [--backend warp-cpu]
[--scenes a,b] [--volume N] [--max-depth D] [--time] [--out DIR]`` renders
every built-in scene (or ``--scenes``, volumes regenerated at ``N^3`` with
``--volume``) in each of ``gpu_warp.pathtrace.MAJORANT_MODES`` at the same seed:
``global`` (one majorant, the densest voxel's), ``grid`` (per block of
``gpu_warp.majorant.DEFAULT_BLOCK`` voxels, regular tracking in dense blocks),
``delta`` (blocks, delta tracking everywhere) and ``regular`` (every non-empty
block tracked cell by cell). It counts every lookup of free flight and
next-event estimation and prints lookups per sample, the image means (the same
estimator: they agree within noise) and the relative error reported for each;
``--time`` also times each mode without the counter (one warm-up, one call on
a wall clock synchronised on the backend), which is how a slower mode with
fewer lookups shows. A study of :mod:`bench.study`: one case per scene, rows in
``DIR/majorant_lookups.json``.
"""
from __future__ import annotations

from dataclasses import replace

from gpu_warp.pathtrace import MAJORANT_MODES
from measure.timing import time_render
from volgi.render import render
from volgi.scene_io import load_scene
from volgi.scenes import builtin_scenes
from volgi.transfer_functions import prepare_medium

from .study import Case, Study, main

MAJORANTS = tuple(MAJORANT_MODES)


class MajorantLookups(Study):
    name = "majorant_lookups"
    summary = __doc__.splitlines()[0]

    def add_arguments(self, p):
        p.add_argument("--size", type=int, default=32)
        p.add_argument("--spp", type=int, default=32)
        p.add_argument("--backend", default="warp-cpu")
        p.add_argument("--scenes", default="", help="comma-separated built-ins (default all)")
        p.add_argument("--volume", type=int, default=None, help="regenerate volumes at N^3")
        p.add_argument("--max-depth", type=int, default=None, help="path depth (the scene's)")
        p.add_argument("--time", action="store_true", help="also time each mode")

    def cases(self, args):
        wanted = [s for s in args.scenes.split(",") if s]
        return [Case(name, {"scene": name, "path": str(path), "volume": args.volume})
                for name, path in builtin_scenes().items() if not wanted or name in wanted]

    def run(self, case, args):
        sc = load_scene(case.params["path"]).with_camera(width=args.size, height=args.size)
        if args.volume and sc.volume.path is None:
            sc = replace(sc, volume=replace(sc.volume, resolution=(args.volume,) * 3))
        med = prepare_medium(sc)
        samples = args.size * args.size * args.spp
        kw = {"spp": args.spp, "seed": 3}
        if args.max_depth is not None:
            kw["max_depth"] = args.max_depth
        rows = []
        for majorant in MAJORANTS:
            r = render(sc, "pathtrace", args.backend, medium=med, majorant=majorant,
                       count_lookups=True, **kw)
            row = dict(scene=case.key, majorant=majorant, backend=args.backend,
                       size=args.size, spp=args.spp, volume=list(med.shape_xyz),
                       max_depth=args.max_depth, lookups_per_sample=r.info["volume_lookups"] / samples,
                       image_mean=float(r.image.mean()), rel_error=r.info["rel_error"])
            if args.time:
                t = time_render(lambda: render(sc, "pathtrace", args.backend, medium=med,
                                               majorant=majorant, **kw), 1, args.backend)
                row.update(seconds=t.times[0], msamples_per_s=samples / t.times[0] / 1e6)
            rows.append(row)
        return rows

    def report(self, rows, args):
        print(f"{'scene':10s} {'majorant':8s} {'look/spl':>9s} {'mean':>8s} {'rel.err':>7s}"
              f" {'s':>8s} {'Msamp/s':>8s}")
        for r in rows:
            t = f" {r['seconds']:8.3f} {r['msamples_per_s']:8.2f}" if "seconds" in r else ""
            print(f"{r['scene']:10s} {r['majorant']:8s} {r['lookups_per_sample']:9.2f} "
                  f"{r['image_mean']:8.4f} {r['rel_error']:7.3f}{t}")


STUDY = MajorantLookups()

if __name__ == "__main__":
    raise SystemExit(main(STUDY))
