import math, numpy as np
import volgi.pilot_truth as pt
from volgi.scene_io import load_scene
from volgi.scenes import scene_path
from volgi.transfer_functions import prepare_medium
from volgi.render import resident_renderer
from volgi.pilot_error import pilot_error
sc = load_scene(scene_path("cloud")).with_camera(width=48, height=48)
med = prepare_medium(sc)
rd = resident_renderer(sc, med, "warp-cpu")
img = rd.render("pathtrace_oidn", scene=sc.with_render(spp=16), seed=7919).image
for k in range(3):
    pt.TRUTH_SEED = 15485863 + 77777 * k
    pool = pt.TruthPool(rd, sc)
    for f in (0.1, 0.05, 0.025):
        t = pool.truth((48, 48), f)
        m, e, sd = pilot_error(t, img)
        print(f"seedset {k} floor {t.floor:.3f} spp {t.spp}: raw {m:.4f} debiased {e:.4f} sd_log {sd:.3f}", flush=True)
