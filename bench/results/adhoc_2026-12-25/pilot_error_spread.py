"""How far a pilot error moves with its truth's noise, against the spread it states.

``python bench/results/adhoc_2026-12-25/pilot_error_spread.py [--budget 0.05]``: for
every ``calib-test`` scene at its planner pilot size, two pilot truths traced
to the budget's floor target at two seeds of the truth (independent chunks),
and for a few slicer plans the debiased pilot error against each
(:func:`volgi.pilots.pilot_error`). Prints per (scene, plan) the two errors,
their stated sds of log, and ``z = (log e_A - log e_B) / sqrt(sd_A^2 + sd_B^2)``;
then the RMS of z (1 where the stated spread is right).
"""
from __future__ import annotations

import argparse
import math

import numpy as np

import measure  # noqa: F401  (registers the backends)
import volgi.pilot_truth as pt
from bench.calibration_sets import resolve_groups
from volgi.pilots import TRUTH_FRACTION, level_sides, pilot_error, pilot_size
from volgi.render import resident_renderer
from volgi.transfer_functions import prepare_medium

PLANS = (("single", 64), ("shadowed", 32), ("multiple", 32), ("multiple_ec", 32))


def truth_at(rd, sc, size, floor, seed):
    old, pt.TRUTH_SEED = pt.TRUTH_SEED, seed
    try:
        return pt.TruthPool(rd, sc).truth(size, floor)
    finally:
        pt.TRUTH_SEED = old


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--budget", type=float, default=0.05)
    ap.add_argument("--group", default="calib-test")
    a = ap.parse_args()
    (_, scenes), = resolve_groups(a.group)
    zs = []
    for sc in scenes:
        med = prepare_medium(sc)
        rd = resident_renderer(sc, med, "warp-cpu")
        size = pilot_size(sc, level_sides(sc)[-1])
        ta, tb = (truth_at(rd, sc, size, a.budget * TRUTH_FRACTION, s)
                  for s in (pt.TRUTH_SEED, pt.TRUTH_SEED + 7_777_777))
        for m, n in PLANS:
            img = rd.render(m, scene=sc.with_camera(width=size[0], height=size[1])
                            .with_render(slices=n)).image
            (_, ea, sa), (_, eb, sb) = pilot_error(ta, img), pilot_error(tb, img)
            z = (math.log(ea) - math.log(eb)) / math.sqrt(sa * sa + sb * sb)
            zs.append(z)
            print(f"{sc.name:26s} {m:12s} {n:4d} {size[0]}x{size[1]} truth {ta.spp}/{tb.spp} spp "
                  f"floor {ta.floor:.4f}/{tb.floor:.4f}  e {ea:.4f} / {eb:.4f}  "
                  f"sd_log {sa:.3f} / {sb:.3f}  z {z:+.2f}", flush=True)
    z = np.asarray(zs)
    print(f"RMS z over {len(z)}: {float(np.sqrt(np.mean(z * z))):.2f} "
          f"(|z| > 2: {int(np.sum(np.abs(z) > 2))}, > 3: {int(np.sum(np.abs(z) > 3))})")


if __name__ == "__main__":
    main()
