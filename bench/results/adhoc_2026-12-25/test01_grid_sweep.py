"""test01_cloud_side, photon_grid exact eye phase at light buffer 256 and 1,024 slices, grids 32/48/64/96 at
2^22 and 2^23 photons, against the committed 8192-spp calibration reference, warp-cpu, 32x32.

``PYTHONPATH=. env -u OPENBLAS_CORETYPE .venv/bin/python bench/results/adhoc_2026-12-25/test01_grid_sweep.py
test01_cloud_side`` (2026-12-25): at 2^23 photons 0.100 / 0.060 / 0.050 / 0.047 (grids 32 / 48 / 64 / 96).
"""
import sys, time, numpy as np
import measure
from bench.calibration_sets import generated_set
from measure.metrics import rel_l2
from volgi.render import Renderer
from volgi.photon_grid import grid_shape
name = sys.argv[1]
sc = [s for s in generated_set("test") if s.name == name][0]
with np.load("bench/results/calibration/references.npz") as z:
    ref = z[f"{name}__image"]
rd = Renderer(sc, "warp-cpu")
s2 = sc.with_render(light_buffer=256, slices=1024)
for grid in (32, 48, 64, 96):
  for n in (1 << 22, 1 << 23):
    rd.forget_light(); t = time.time()
    img = rd.render("photon_grid", scene=s2, photons=n, grid=grid, eye_phase="exact").image
    print(name, grid, grid_shape(rd.medium, grid, 1), n, f"{rel_l2(ref, img):.4f} energy {img.sum()/ref.sum():.3f} {time.time()-t:.1f}s", flush=True)
