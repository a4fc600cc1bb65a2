"""A light-state method's fresh frames: the first, with its kernels' load, and later ones.

``python bench/results/adhoc_2026-12-25/light_first_frame.py``: cloud, 32x32, 32 slices,
warp-cpu (2026-12-25: diffusion 1,003 ms with a 199 ms build, then 413-587 ms).
"""
import time
import measure
from volgi.scene_io import load_scene
from volgi.scenes import scene_path
from volgi.transfer_functions import prepare_medium
from volgi.render import resident_renderer
sc = load_scene(scene_path("cloud")); med = prepare_medium(sc)
rd = resident_renderer(sc, med, "warp-cpu")
s32 = sc.with_camera(width=32, height=32).with_render(slices=32)
for m in ("diffusion", "photon_grid", "two_stream"):
    for k in range(3):
        rd.forget_light()
        t = time.perf_counter(); r = rd.render(m, scene=s32); a = time.perf_counter() - t
        t = time.perf_counter(); rd.render(m, scene=s32); b = time.perf_counter() - t
        print(m, k, f"fresh {a*1e3:.0f} ms again {b*1e3:.0f} ms build {r.info.get('resident_build_seconds',0)*1e3:.0f}")
