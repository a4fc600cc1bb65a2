"""test01_cloud_side (tau 42, side-lit) with photon_grid at 2^22 photons, grid 32, exact and lobes, at
light buffer / slices pairs, against the committed 8192-spp calibration reference, warp-cpu, 32x32.

``PYTHONPATH=. env -u OPENBLAS_CORETYPE .venv/bin/python bench/results/adhoc_2026-12-25/test01_buffer_slices.py
test01_cloud_side 128/256,256/256,256/512`` (2026-12-25): exact 0.101 / 0.103 / 0.103, lobes
0.092 / 0.092 / 0.090; with ``128/1024,256/1024,256/2048``: exact 0.102-0.104, lobes 0.088-0.089.
"""
import sys, time, numpy as np
import measure
from bench.calibration_sets import generated_set
from measure.metrics import rel_l2
from volgi.render import Renderer
name = sys.argv[1]
sc = [s for s in generated_set("test") if s.name == name][0]
with np.load("bench/results/calibration/references.npz") as z:
    ref = z[f"{name}__image"]
rd = Renderer(sc, "warp-cpu")
for lb, sl in [tuple(int(v) for v in p.split('/')) for p in sys.argv[2].split(',')]:
    s2 = sc.with_render(light_buffer=lb, slices=sl)
    sh = rd.render("shadowed", scene=s2).image
    print(name, lb, sl, "shadowed", f"{rel_l2(ref, sh):.4f}", flush=True)
    for ep in ("exact", "lobe"):
        rd.forget_light(); t = time.time()
        img = rd.render("photon_grid", scene=s2, photons=1 << 22, grid=32, eye_phase=ep).image
        print(name, lb, sl, ep, f"{rel_l2(ref, img):.4f} energy {img.sum()/ref.sum():.3f} {time.time()-t:.1f}s", flush=True)
