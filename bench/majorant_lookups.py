"""Volume lookups per path-traced sample with the majorant grid and without.

``python -m bench.majorant_lookups [--size 32] [--spp 32] [--backend warp-cpu]
[--out DIR]`` renders every built-in scene with ``majorant="global"`` (one
majorant, the densest voxel's) and ``"grid"`` (per block of
``gpu_warp.majorant.DEFAULT_BLOCK`` voxels) at the same seed, counting every
lookup of free flight and next-event estimation, and prints lookups per sample,
the image means (the same estimator: they agree within noise) and the relative
error reported for each. A study of :mod:`bench.study`: one case per scene,
rows in ``DIR/majorant_lookups.json``.
"""
from __future__ import annotations

from volgi.render import render
from volgi.scene_io import load_scene
from volgi.scenes import builtin_scenes
from volgi.transfer_functions import prepare_medium

from .study import Case, Study, main

MAJORANTS = ("global", "grid")


class MajorantLookups(Study):
    name = "majorant_lookups"
    summary = __doc__.splitlines()[0]

    def add_arguments(self, p):
        p.add_argument("--size", type=int, default=32)
        p.add_argument("--spp", type=int, default=32)
        p.add_argument("--backend", default="warp-cpu")

    def cases(self, args):
        return [Case(name, {"scene": name, "path": str(path)})
                for name, path in builtin_scenes().items()]

    def run(self, case, args):
        sc = load_scene(case.params["path"]).with_camera(width=args.size, height=args.size)
        med = prepare_medium(sc)
        samples = args.size * args.size * args.spp
        rows = []
        for majorant in MAJORANTS:
            r = render(sc, "pathtrace", args.backend, medium=med, spp=args.spp, seed=3,
                       majorant=majorant, count_lookups=True)
            rows.append(dict(scene=case.key, majorant=majorant, backend=args.backend,
                             size=args.size, spp=args.spp,
                             lookups_per_sample=r.info["volume_lookups"] / samples,
                             image_mean=float(r.image.mean()), rel_error=r.info["rel_error"]))
        return rows

    def report(self, rows, args):
        print(f"{'scene':10s} {'global':>8s} {'grid':>8s}  lookups per sample; "
              "image mean global / grid")
        by = {(r["scene"], r["majorant"]): r for r in rows}
        for scene in dict.fromkeys(r["scene"] for r in rows):
            g, b = by.get((scene, "global")), by.get((scene, "grid"))
            if g and b:
                print(f"{scene:10s} {g['lookups_per_sample']:8.1f} {b['lookups_per_sample']:8.1f}"
                      f"  {g['image_mean']:.4f} / {b['image_mean']:.4f} "
                      f"(rel. error {g['rel_error']:.2f} / {b['rel_error']:.2f})")


STUDY = MajorantLookups()

if __name__ == "__main__":
    raise SystemExit(main(STUDY))
