"""Does today's code render rows.json's images? For each held-out scene, each
planned method's first settings (and OIDN at several spp), today's error
against the same cached reference, beside the row's."""
import json, sys
from bench.calibrate import DEFAULT_MAX_DEPTH, DEFAULT_SPP
from bench.calibration_fit import load_targets
from bench.calibration_sets import resolve_groups
from bench.planner_rows import render_plan
from skimage.metrics import normalized_root_mse
rows = json.load(open("bench/results/planner/rows.json"))["rows"]
by = {(r["scene"], r["method"], tuple(sorted(r["settings"].items()))): r["rel_l2"] for r in rows if r["kind"] == "error"}
groups = resolve_groups(sys.argv[1])
targets = load_targets(groups, DEFAULT_SPP, DEFAULT_MAX_DEPTH, log=lambda s: None)
methods = sys.argv[2].split(",")
for t in targets[: int(sys.argv[3])]:
    for m in methods:
        for s in ({"pathtrace_oidn": [(("spp", 4),), (("spp", 16),), (("spp", 64),)]}.get(m) or [None]):
            from volgi.error_budget import settings_grid
            s = s or tuple(sorted(settings_grid(m)[0]))
            img, _ = render_plan(t.scene, t.medium, m, s, "warp-cpu")
            now = float(normalized_root_mse(t.reference, img))
            was = by.get((t.scene.name, m, tuple(sorted(s))))
            print(f"{t.scene.name:24s} {m:20s} {dict(s)}: now {now:.4f} rows {was:.4f} ratio {now / was:.3f}", flush=True)
