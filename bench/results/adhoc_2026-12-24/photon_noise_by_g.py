import sys, numpy as np
from dataclasses import replace
from bench.heldout import _scenes
from measure.metrics import rel_l2
from volgi.render import render
from volgi.transfer_functions import prepare_medium
name = sys.argv[1]; ph = int(sys.argv[2])
base = _scenes()[name]
for g in (0.0, 0.887):
    sc = replace(base, medium=replace(base.medium, phase=replace(base.medium.phase, g=g)))
    sh = np.asarray(render(sc, "shadowed", "numpy", medium=prepare_medium(sc)).image, np.float64)
    ind = {}
    for b, seed in (("numpy", 1), ("warp-cpu", 1), ("warp-cpu", 2)):
        im = np.asarray(render(sc, "photon_grid", b, medium=prepare_medium(sc), photons=ph, grid=32, seed=seed).image, np.float64)
        ind[b, seed] = im - sh
    a, w1, w2 = ind["numpy", 1], ind["warp-cpu", 1], ind["warp-cpu", 2]
    print(f"g {g}: numpy vs warp {rel_l2(a, w1):.4f}  warp seeds {rel_l2(w1, w2):.4f}  energy warp/numpy {w1.sum()/a.sum():.4f} {w2.sum()/a.sum():.4f}", flush=True)
