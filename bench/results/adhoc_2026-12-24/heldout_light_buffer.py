import sys, numpy as np
from dataclasses import replace
from bench.heldout import _scenes, _reference
from measure.metrics import rel_l2
from volgi.render import render
from volgi.transfer_functions import prepare_medium
name = sys.argv[1]
for lb, sl in [(32,128),(64,128),(128,128),(128,256),(32,256)]:
    sc = _scenes()[name]
    sc = replace(sc, render=replace(sc.render, light_buffer=lb, slices=sl))
    ref, se = _reference(name)
    r = render(sc, "photon_grid", "warp-cpu", medium=prepare_medium(sc), photons=2097152, grid=32)
    s = render(sc, "shadowed", "warp-cpu", medium=prepare_medium(sc))
    print(name, lb, sl, round(rel_l2(ref, np.asarray(r.image, np.float64)), 4), "shadowed sum", float(np.asarray(s.image).sum()), flush=True)
