"""Second render() of the same medium object, warp-cpu, cloud at N^3: before/after."""
import sys, time, dataclasses
import measure  # noqa
from volgi.render import render
from volgi.scene_io import load_scene
from volgi.scenes import scene_path
from volgi.transfer_functions import prepare_medium
def cloud(side, px):
    sc = load_scene(scene_path("cloud"))
    sc = dataclasses.replace(sc, volume=dataclasses.replace(sc.volume, resolution=(side,)*3))
    return sc.with_camera(width=px, height=px)
for side in (64, 256):
    for method, px, opts in (("pathtrace", 16, {"spp": 1}), ("pathtrace", 32, {"spp": 4}), ("photon_grid", 32, {})):
        sc = cloud(side, px); m = prepare_medium(sc)
        render(sc, method, "warp-cpu", medium=m, **opts)
        ts = []
        for _ in range(3):
            t = time.perf_counter(); r = render(sc, method, "warp-cpu", medium=m, **opts); r.image; ts.append(time.perf_counter() - t)
        print(f"{side}^3 {method} {px}^2 {opts}: second call {1e3*min(ts):.1f} ms (min of 3)", flush=True)
