"""test02_cloud_behind at 32x32, photon_grid exact eye phase against the lobes, three seeds, grid 32, warp-cpu.

``PYTHONPATH=. env -u OPENBLAS_CORETYPE .venv/bin/python bench/results/adhoc_2026-12-25/exact_phase_seeds.py
test02_cloud_behind 32`` (2026-12-25, this 2-core CPU): against the 65,536-spp reference
(noise floor 0.016, the one committed as bench/results/orders/test02_cloud_behind_32_reference.npz),
exact 0.092-0.099 / 0.069-0.075 / 0.054-0.055 at 2^20 / 2^21 / 2^22 photons, lobes
0.174-0.181 / 0.166-0.175 / 0.165-0.170. Writes the reference to /tmp/exp (it was copied from there).
"""
import sys, time, numpy as np
import measure
from bench.orders import scene_and_medium
from measure.reference_cache import converged_reference
from measure.metrics import rel_l2
from volgi.render import Renderer
from volgi.transfer_functions import prepare_medium
name = sys.argv[1]; size=int(sys.argv[2])
scene, med = scene_and_medium(name, size)
med = med or prepare_medium(scene)
ref = converged_reference(scene, 0.004, max_spp=65536, backend="warp-cpu", medium=med)
np.savez_compressed(f"/tmp/exp/{name}_{size}_ref.npz", image=ref.image, std_error=ref.std_error)
rd = Renderer(scene, "warp-cpu", medium=med)
for n in (1 << 20, 1 << 21, 1 << 22):
  for ep in ("exact", "lobe"):
    errs = []
    t = time.time()
    for seed in (0, 1, 2):
        rd.forget_light()
        img = rd.render("photon_grid", photons=n, grid=32, eye_phase=ep, seed=seed).image
        errs.append(rel_l2(ref.image, img))
    print(name, n, ep, " ".join(f"{e:.4f}" for e in errs), f"{(time.time()-t)/3:.1f}s a frame", flush=True)
