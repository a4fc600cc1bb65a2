"""Two threads of pilot-truth chunks against one (issue 29): cloud, 32x32, warp-cpu.

``python bench/results/adhoc_2026-12-25/truth_threads.py``: one 1,024-spp render, then two
512-spp renders on two threads (2026-12-25 on the 2-core CPU: 0.468 s against 0.279 s, 1.7x).
"""
import threading
import time

import measure
from volgi.scene_io import load_scene
from volgi.scenes import scene_path
from volgi.transfer_functions import prepare_medium
from volgi.render import resident_renderer
sc = load_scene(scene_path("cloud")); med = prepare_medium(sc)
rd = resident_renderer(sc, med, "warp-cpu")
s32 = sc.with_camera(width=32, height=32)
rd.render("pathtrace", scene=s32, spp=1, seed=1)
t=time.perf_counter(); rd.render("pathtrace", scene=s32, spp=1024, seed=2, max_depth=1024); print("one 1024", time.perf_counter()-t)
def job(seed): rd.render("pathtrace", scene=s32, spp=512, seed=seed, max_depth=1024)
t=time.perf_counter(); th=[threading.Thread(target=job,args=(s,)) for s in (3,4)]; [x.start() for x in th]; [x.join() for x in th]; print("two 512 threads", time.perf_counter()-t)
