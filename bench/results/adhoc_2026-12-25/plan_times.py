"""Planning time per built-in scene and budget, all in one process.

``python bench/results/adhoc_2026-12-25/plan_times.py --backend warp-cuda
--error-model M.toml --out plan_times.json`` plans every built-in scene at its
default size for each budget (``--budgets``), in order: the first plan pays the
process's kernel loads, later ones find them loaded (as an explorer or an
orbit would). Prints one line a plan: seconds, its parts, the chosen plan.
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import measure  # noqa: F401  (registers the backends)
from volgi.error_budget import load_model
from volgi.pilots import plan_with_pilots
from volgi.scene_io import load_scene
from volgi.scenes import builtin_scenes, scene_path
from volgi.transfer_functions import prepare_medium


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--backend", default="warp-cpu")
    ap.add_argument("--error-model")
    ap.add_argument("--budgets", default="0.1,0.05")
    ap.add_argument("--scenes", default=",".join(builtin_scenes()))
    ap.add_argument("--again", action="store_true")
    ap.add_argument("--out")
    a = ap.parse_args()
    model = load_model(a.error_model)
    rows, t0 = [], time.perf_counter()
    for name in a.scenes.split(","):
        sc = load_scene(scene_path(name))
        med = prepare_medium(sc)
        for b, again in ((float(v), k) for v in a.budgets.split(",")
                         for k in ((False, True) if a.again else (False,))):
            pp = plan_with_pilots(sc, med, b, backend=a.backend, model=model, cache=not again)
            chosen = pp.chosen.plan.label if pp.chosen else None
            row = {"scene": name, "budget": b, "again": again, "seconds": pp.seconds, "parts": pp.parts,
                   "pilots": pp.pilots, "warmed": pp.warmed, "chosen": chosen,
                   "chosen_ms": pp.chosen.ms if pp.chosen else None,
                   "truth_spp": pp.truth_spp, "size": [sc.camera.width, sc.camera.height]}
            rows.append(row)
            parts = " ".join(f"{k} {v:.3f}" for k, v in pp.parts.items())
            print(f"{name:10s} {b:5.2f}{' again' if again else '      '} {pp.seconds:7.3f} s ({parts}; {pp.pilots} pilots) "
                  f"-> {chosen} {row['chosen_ms'] or 0:.2f} ms", flush=True)
    if a.out:
        with open(a.out, "w") as f:
            json.dump({"command": "python bench/results/adhoc_2026-12-25/plan_times.py "
                       + " ".join(sys.argv[1:]), "backend": a.backend,
                       "seconds": time.perf_counter() - t0,
                       "rows": rows}, f, indent=1)


if __name__ == "__main__":
    main()
