"""test01_cloud_side's order 1: raymarch_single and shadowed at three slice / light-buffer settings against the
path tracer's max_depth-1 reference (bench.orders.depth_references, 65,536 spp), warp-cpu, 32x32.

``PYTHONPATH=. env -u OPENBLAS_CORETYPE .venv/bin/python bench/results/adhoc_2026-12-25/test01_single_scattering.py``
(2026-12-25): raymarch_single 0.004 (energy 1.000); shadowed at its 128 slices / buffer 32 0.302 (1.32x),
512 slices 0.255 (1.23x), 1,024 slices and buffer 256 0.025 (1.02x).
"""
import numpy as np, measure
from bench.orders import scene_and_medium, depth_references
from measure.reference_cache import DEFAULT_CACHE_DIR
from measure.metrics import rel_l2
from volgi.render import Renderer
scene, med = scene_and_medium("test01_cloud_side", 32)
rd = Renderer(scene, "warp-cpu", medium=med)
refs = depth_references(scene, rd.medium, "warp-cpu", 0.004, 65536, DEFAULT_CACHE_DIR)
d1 = refs["1"].image
print("scene", scene.render.slices, scene.render.light_buffer, scene.medium.density_scale, scene.medium.phase)
for m, kw in (("raymarch_single", {}), ("shadowed", {}), ("shadowed", dict(slices=512)), ("shadowed", dict(slices=1024, light_buffer=256))):
    sc = scene.with_render(**kw) if kw else scene
    img = rd.render(m, scene=sc).image
    print(m, kw, f"{rel_l2(d1, img):.4f} energy {img.sum()/d1.sum():.3f}")
