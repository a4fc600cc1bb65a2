"""A frame's host time at a tiny size: cloud 16^3, 8x8, 8 slices, warp-cpu, 200 camera moves.

``python bench/results/adhoc_2026-12-25/frame_host_time.py diffusion,photon_grid``: the best of
3 rounds, ms a frame. The A/B of 2026-12-25 ran it three times on the code with and without
``render_half_angle_part`` (``git stash`` between), alternating.
"""
import time, sys
import numpy as np
import measure
from bench.scale import cloud, nudged
from volgi.render import Renderer
from volgi.transfer_functions import prepare_medium
sc = cloud(16, 8, slices=8, light_buffer=8)
med = prepare_medium(sc)
rd = Renderer(sc, "warp-cpu", medium=med)
methods = sys.argv[1].split(",")
scenes = [nudged(sc, k) for k in range(200)]
for m in methods:
    for s in scenes[:5]: rd.render(m, scene=s).image
    best = []
    for rep in range(3):
        t = time.perf_counter()
        for s in scenes: rd.render(m, scene=s).image
        best.append((time.perf_counter() - t) / len(scenes) * 1e3)
    print(f"{m:22s} {min(best):.3f} ms a frame (16^3, 8x8, 8 slices, warp-cpu)")
