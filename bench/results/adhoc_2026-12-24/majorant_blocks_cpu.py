# Issue 26: the majorant block side on warp-cpu, alternating in one process (cloud 256^3, 32^2, 4 spp): 8 voxels 4.56 ms, 32 voxels 4.71 ms (min of 6 trials, 2026-12-24 22:17 UTC).
# PYTHONPATH=. env -u OPENBLAS_CORETYPE python bench/results/adhoc_2026-12-24/majorant_blocks_cpu.py
import time, dataclasses, numpy as np
import gpu_warp.majorant as M
from volgi.render import Renderer
from volgi.scene_io import load_scene
from volgi.scenes import scene_path
sc = load_scene(scene_path("cloud"))
sc = dataclasses.replace(sc, volume=dataclasses.replace(sc.volume, resolution=(256,)*3)).with_camera(width=32, height=32)
rd = Renderer(sc, "warp-cpu")
orig = M.block_side
res = {8: [], 32: []}
for trial in range(6):
    for blk in (8, 32):
        rd.state.parts = {k: v for k, v in rd.state.parts.items() if k[0] != "majorant"}
        M.block_side = lambda shape, block, cuda=False, b=blk: orig(shape, b if block > 0 else block)
        import gpu_warp.resident as R; R.block_side = M.block_side
        import gpu_warp.pathtrace as P; P.block_side = M.block_side
        rd.render("pathtrace", scene=sc, spp=4, seed=1).image
        ts = []
        for s in range(3):
            t = time.perf_counter(); rd.render("pathtrace", scene=sc, spp=4, seed=2 + s).image; ts.append(time.perf_counter() - t)
        res[blk].append(min(ts))
for b, v in res.items(): print("block", b, "ms min/median", round(1e3*min(v), 2), round(1e3*float(np.median(v)), 2))
