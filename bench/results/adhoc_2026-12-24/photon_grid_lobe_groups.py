import inspect, sys, time, numpy as np
import cpu_reference.photon_grid as cpg
from dataclasses import replace
from bench.heldout import _scenes, _reference
from measure.metrics import rel_l2
from volgi.render import render
from volgi.transfer_functions import prepare_medium
src = inspect.getsource(cpg.trace_photons)
old = "(n_coll[k] == 2 if j == 0 else n_coll[k] >= 3)"
assert old in src
exec(src.replace(old, "(n_coll[k] == LO if j == 0 else n_coll[k] >= LO + 1)"), cpg.__dict__)
name = sys.argv[1]; ph = int(sys.argv[2])
sc = _scenes()[name]; ref, se = _reference(name)
kw = dict(photons=ph, grid=32)
def img(scene, method, **o):
    return np.asarray(render(scene, method, "numpy", medium=prepare_medium(scene), **o).image, np.float64)
t = time.time()
cpg.LO = 2
two = img(sc, "photon_grid", **kw)
print("2 lobes (2 | 3+)", round(rel_l2(ref, two), 4), round(two.sum() / ref.sum(), 4), round(time.time() - t, 1), flush=True)
shadowed = img(sc, "shadowed")
o2 = img(replace(sc, render=replace(sc.render, max_depth=2)), "photon_grid", lobes=1, **kw)
cpg.LO = 3
o34 = img(sc, "photon_grid", **kw)
three = o2 + o34 - shadowed
print("3 lobes (2 | 3 | 4+)", round(rel_l2(ref, three), 4), round(three.sum() / ref.sum(), 4), flush=True)
import sys as _s
if len(_s.argv) > 3: raise SystemExit
o3 = img(replace(sc, render=replace(sc.render, max_depth=3)), "photon_grid", **kw)   # LO=3: (3 | none)
cpg.LO = 4
o45 = img(sc, "photon_grid", **kw)
four = o2 + o3 + o45 - 2 * shadowed
print("4 lobes (2 | 3 | 4 | 5+)", round(rel_l2(ref, four), 4), round(four.sum() / ref.sum(), 4), flush=True)
