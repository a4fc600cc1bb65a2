"""How far a pilot error moves with its truth's noise, against the spread it states.

``python -m bench.pilot_spread [--budget 0.05] [--group calib-test] [--out DIR]``:
for every scene of the group (a case), at its planner pilot size, two pilot
truths are traced to the budget's floor target at two seeds of the truth
(independent chunks). A few slicer plans (:data:`PLANS`) each get their
debiased pilot error against both truths (:func:`volgi.pilots.pilot_error`).
A row per (scene, plan) holds the two errors, their stated sds of log, and
``z = (log e_A - log e_B) / sqrt(sd_A^2 + sd_B^2)``; the report gives the RMS
of z, which is 1 where the stated spread is right.
"""
from __future__ import annotations

import math

import numpy as np

import volgi.pilot_truth as pt
from volgi.pilots import TRUTH_FRACTION, level_sides, pilot_error, pilot_size
from volgi.render import resident_renderer
from volgi.transfer_functions import prepare_medium

from .calibration_sets import resolve_groups
from .study import Case, Study, main

PLANS = (("single", 64), ("shadowed", 32), ("multiple", 32), ("multiple_ec", 32))
#: the second truth's seed, over the first's
OTHER_SEED = 7_777_777


def truth_at(rd, scene, size, floor, seed):
    """The pilot truth of :class:`volgi.pilot_truth.TruthPool` at another seed."""
    old, pt.TRUTH_SEED = pt.TRUTH_SEED, seed
    try:
        return pt.TruthPool(rd, scene).truth(size, floor)
    finally:
        pt.TRUTH_SEED = old


class PilotSpread(Study):
    name = "pilot_spread"
    summary = __doc__.splitlines()[0]
    default_out = "out/pilot_spread"

    def add_arguments(self, p):
        p.add_argument("--budget", type=float, default=0.05)
        p.add_argument("--group", default="calib-test")

    def cases(self, args):
        (_, scenes), = resolve_groups(args.group)
        return [Case(sc.name, {"scene": sc}) for sc in scenes]

    def run(self, case, args):
        sc = case.params["scene"]
        rd = resident_renderer(sc, prepare_medium(sc), "warp-cpu")
        size = pilot_size(sc, level_sides(sc)[-1])
        floor = args.budget * TRUTH_FRACTION
        ta, tb = (truth_at(rd, sc, size, floor, s) for s in (pt.TRUTH_SEED,
                                                              pt.TRUTH_SEED + OTHER_SEED))
        rows = []
        for m, n in PLANS:
            img = rd.render(m, scene=sc.with_camera(width=size[0], height=size[1])
                            .with_render(slices=n)).image
            (_, ea, sa), (_, eb, sb) = pilot_error(ta, img), pilot_error(tb, img)
            rows.append({"scene": sc.name, "method": m, "slices": n, "size": list(size),
                         "truth_spp": [ta.spp, tb.spp], "floor": [ta.floor, tb.floor],
                         "e": [ea, eb], "sd_log": [sa, sb],
                         "z": (math.log(ea) - math.log(eb)) / math.hypot(sa, sb)})
        return rows

    def report(self, rows, args):
        for r in rows:
            print(f"{r['scene']:26s} {r['method']:12s} {r['slices']:4d} "
                  f"{r['size'][0]}x{r['size'][1]}  e {r['e'][0]:.4f} / {r['e'][1]:.4f}  "
                  f"sd_log {r['sd_log'][0]:.3f} / {r['sd_log'][1]:.3f}  z {r['z']:+.2f}")
        z = np.array([r["z"] for r in rows])
        if len(z):
            print(f"RMS z over {len(z)}: {float(np.sqrt(np.mean(z * z))):.2f} "
                  f"(|z| > 2: {int(np.sum(np.abs(z) > 2))}, > 3: {int(np.sum(np.abs(z) > 3))})")


STUDY = PilotSpread()

if __name__ == "__main__":
    raise SystemExit(main(STUDY))
