"""Every slicer method (9) at two camera moves, cloud 16^3, 12x12, 16 slices, warp-cpu, saved to an .npz:
run once on the code before the staged frame constants and once after, then compare.

``PYTHONPATH=. .venv/bin/python bench/results/adhoc_2026-12-25/frame_stage_same_images.py /tmp/old.npz``
(git stash), then ``... /tmp/new.npz``; on 2026-12-25 all 18 images were equal bit for bit
(``np.array_equal``). The host-time A/B beside it: ``frame_host_time.py
emission_absorption,shadowed,multiple``, run on the old tree (git stash) and the new alternately, twice.
"""
import sys, numpy as np
import measure
from bench.scale import cloud, nudged
from volgi.render import Renderer
from volgi.registry import METHODS
from volgi.transfer_functions import prepare_medium
sc = cloud(16, 12, slices=16, light_buffer=16)
med = prepare_medium(sc)
rd = Renderer(sc, "warp-cpu", medium=med)
out = {}
for m, info in METHODS.items():
    if "warp-cpu" not in info.backends or info.kind != "slicer": continue
    for k in (0, 3):
        out[f"{m}_{k}"] = rd.render(m, scene=nudged(sc, k)).image
np.savez(sys.argv[1], **out)
print(len(out), "images")
