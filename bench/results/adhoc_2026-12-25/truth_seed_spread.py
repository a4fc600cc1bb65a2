"""Per seed, a 64-spp render's pilot error against the closed form floor sqrt(truth_spp / 64).

``python bench/results/adhoc_2026-12-25/truth_seed_spread.py 1`` (workers): the blob lit from
the side, 16x16, 12 seeds; 2026-12-25: the ratio's sd 6.5%, the seed 7919 at 0.85.
"""
import math, numpy as np, sys
import measure
from bench.planner_pilots_eval import blob_scene
from volgi.pilots import TruthPool, pilot_error, transfer_input
from volgi.render import render, resident_renderer
from volgi.medium import GridMedium
import dataclasses
sc, med = blob_scene("side", size=16, n=16)
rd = resident_renderer(sc, med, "warp-cpu")
w = int(sys.argv[1])
truth = TruthPool(rd, sc, max_spp=8192, workers=w).truth((16, 16), 1e-9)
t1024 = TruthPool(rd, sc, max_spp=1024, workers=w).truth((16, 16), 1e-9)
pred = math.exp(transfer_input("pathtrace", {"spp": 64}, t1024.floor, t1024.spp, 1.0, 0.0)[0])
r = []
for s in range(7919, 7919+12):
    img = rd.render("pathtrace", spp=64, seed=s).image
    r.append(pilot_error(truth, img)[1] / pred)
print(w, pred, np.round(r, 3), np.mean(r), np.std(r))
