"""Seed-to-seed spread of the full-size log error of the planner's stochastic plans."""
import math, sys, tempfile
from pathlib import Path
import numpy as np
from skimage.metrics import normalized_root_mse
from measure.reference_cache import converged_reference
from bench.planner_pilots_eval import blob_scene, BLOB_LIGHTS
from volgi.render import Renderer
cache = Path(tempfile.gettempdir()) / "volgi_planner_blobs"
for light in BLOB_LIGHTS:
    sc, med = blob_scene(light)
    ref = converged_reference(sc, 0.02, max_spp=65536, medium=med, cache_dir=cache, max_depth=1024)
    rd = Renderer(sc, "warp-cpu", medium=med)
    for m, spps in (("pathtrace_oidn", (1, 4, 16, 64)), ("pathtrace", (16, 256))):
        for spp in spps:
            e = [float(normalized_root_mse(ref.image, rd.render(m, scene=sc.with_render(spp=spp), seed=1000 + 17 * k).image)) for k in range(8)]
            le = np.log(e)
            print(f"{sc.name} {m} spp={spp}: mean {np.mean(e):.4f} sd(log) {le.std(ddof=1):.3f}", flush=True)
