"""``diffusion`` against the converged path tracer, beside the other fast models.

``python -m bench.diffusion_bench [--scenes builtin] [--size 48] [--out DIR]``
renders every scene's cached 8192-spp ``pathtrace`` reference
(:func:`bench.calibration_fit.load_targets`; rendered on first use) and

- ``diffusion``'s variants on the CPU reference (:func:`cpu_reference.diffusion.multiple_scattering`
  added to ``shadowed``): each flux limiter (Levermore-Pomraning, Wilson,
  none) x the source's first moment on or off x the eye's isotropic term or
  its first-order (P1) correction;
- ``diffusion`` at its defaults on ``warp-cpu``, timed: the first frame (the
  solve) and a frame that reuses the solve (a camera moving under a still light);
- ``shadowed``, ``multiple``, ``two_stream`` and ``pathtrace_oidn`` (4 and 16
  spp) on ``warp-cpu``, timed alike (one warm-up, median of ``--repeat``),

and writes ``diffusion.json``, ``report.md`` and a contact sheet per scene
(reference, ``two_stream``, ``diffusion``, and ``diffusion``'s error x4).
Relative L2 is :func:`bench.metrics.rel_l2` (skimage's normalized_root_mse).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from cpu_reference.diffusion import eye_march, multiple_scattering
from cpu_reference.light_models import mean_cosine
from volgi.imageio import save_png, write_text_atomic
from volgi.render import render, resident_renderer
from measure.environment import run_record
from measure.metrics import rel_l2
from measure.timing import time_render

from .calibrate import DEFAULT_MAX_DEPTH, DEFAULT_SPP
from .calibration_fit import load_targets
from .calibration_sets import resolve_groups

#: the shipped default (limiter, first moment, eye) first; every combination is measured
DEFAULT = ("wilson", True, "p1")
LIMITER_LABELS = {"levermore_pomraning": "LP", "wilson": "Wilson", "none": "classic"}
RIVALS = (("shadowed", {}), ("multiple", {}), ("two_stream", {}),
          ("pathtrace_oidn", {"spp": 4}), ("pathtrace_oidn", {"spp": 16}))


def label(lim: str, q1: bool, eye: str) -> str:
    return f"{LIMITER_LABELS[lim]} {eye}" + ("" if q1 else " no-q1")


VARIANTS = tuple(label(lim, q1, eye) for lim in LIMITER_LABELS for q1 in (True, False)
                 for eye in ("p1", "isotropic"))


def variant_rows(t, shadowed: np.ndarray):
    """Every limiter x first moment x eye on the CPU reference: one solve per
    limiter and first moment, both eyes marched through it."""
    out, imgs = {}, {}
    g = mean_cosine(t.scene.medium.phase)
    for lim in LIMITER_LABELS:
        for q1 in (True, False):
            t0 = time.perf_counter()
            _, st = multiple_scattering(t.scene, t.medium, eye="isotropic", first_moment=q1,
                                        limiter_name=lim)
            solve_s = time.perf_counter() - t0
            info = {k: v for k, v in st["info"].items() if k != "D"}
            for eye in ("p1", "isotropic"):
                img = shadowed + eye_march(t.scene, t.medium, st["grid"], st["fluence"],
                                           st["flux"], g, eye)
                key = label(lim, q1, eye)
                out[key] = {"rel_l2": rel_l2(t.reference, img), "seconds_numpy_solve": solve_s,
                            "sum_ratio": float(img.sum() / t.reference.sum()), "solver": info}
                imgs[key] = img
    return out, imgs


def timed(scene, medium, method, backend, repeat, **kw):
    tm = time_render(lambda: render(scene, method, backend, medium=medium, **kw), repeat, backend)
    return tm.result, float(np.median(tm.times)), tm.first_s


def scene_record(t, repeat: int, out: Path) -> dict:
    rec = {"noise_floor": t.floor, "rows": []}
    base = None
    for method, kw in RIVALS:
        res, sec, _ = timed(t.scene, t.medium, method, "warp-cpu", repeat, **kw)
        rec["rows"].append({"method": method, **kw, "rel_l2": rel_l2(t.reference, res.image),
                            "seconds": sec})
        if method == "shadowed":
            base = res.image
        if method == "two_stream":
            two = res.image
    resident = resident_renderer(t.scene, t.medium, "warp-cpu")
    resident.forget_light()
    first = render(t.scene, "diffusion", "warp-cpu", medium=t.medium)     # compiles and solves
    resident.forget_light()
    t0 = time.perf_counter()
    cold = render(t.scene, "diffusion", "warp-cpu", medium=t.medium)
    cold_s = time.perf_counter() - t0
    _, warm_s, _ = timed(t.scene, t.medium, "diffusion", "warp-cpu", repeat)
    rec["rows"].append({"method": "diffusion", "rel_l2": rel_l2(t.reference, cold.image),
                        "seconds": cold_s, "seconds_solve_cached": warm_s,
                        "solver": cold.info.get("diffusion"),
                        "diffusion_seconds": cold.info.get("diffusion_seconds")})
    rec["variants"], imgs = variant_rows(t, base)
    rec["warp_vs_numpy_rel"] = rel_l2(imgs[label(*DEFAULT)], cold.image)
    del first
    err = np.abs(cold.image - t.reference) * 4.0
    sheet = np.concatenate([t.reference, two, cold.image, err], axis=1)
    save_png(out / f"contact_{t.scene.name}.png", sheet, exposure=1.0)
    return rec


def report(records: dict, args) -> str:
    lines = ["# `diffusion` against the converged path tracer", "",
             f"Made by `python -m bench.diffusion_bench --scenes {args.scenes} --size {args.size} "
             f"--repeat {args.repeat}` (references: `pathtrace` {DEFAULT_SPP} spp, max_depth "
             f"{DEFAULT_MAX_DEPTH}). Relative L2; times on `warp-cpu` (median of "
             f"{args.repeat} after a warm-up); `diffusion` cold: the frame that solves, "
             "cached: a frame that reuses the solve.", ""]
    heads = list(VARIANTS)
    lines.append("| scene | noise floor | shadowed | multiple | two_stream | oidn 4 spp | "
                 "oidn 16 spp | diffusion (warp-cpu) | " + " | ".join(heads) +
                 " | t two_stream | t oidn 4 | t oidn 16 | t diffusion cold | t cached |")
    lines.append("|---" * (13 + len(heads)) + "|")
    for name, r in records.items():
        rows = r["rows"]
        e = [f"{x['rel_l2']:.3f}" for x in rows]
        tt = [f"{rows[i]['seconds']:.2f}" for i in (2, 3, 4)]
        d = rows[-1]
        lines.append(f"| {name} | {r['noise_floor']:.3f} | " + " | ".join(e) + " | " +
                     " | ".join(f"{r['variants'][h]['rel_l2']:.3f}" for h in heads) + " | " +
                     " | ".join(tt) + f" | {d['seconds']:.2f} | {d['seconds_solve_cached']:.3f} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.diffusion_bench",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default="builtin")
    ap.add_argument("--size", type=int, default=48)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", type=Path, default=Path("bench/results/diffusion"))
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    targets = load_targets(resolve_groups(args.scenes, size=args.size), DEFAULT_SPP,
                           DEFAULT_MAX_DEPTH, log=print)
    records = {}
    for t in targets:
        records[t.scene.name] = scene_record(t, args.repeat, args.out)
        print(t.scene.name, json.dumps({k: v["rel_l2"] for k, v in
                                        records[t.scene.name]["variants"].items()}), flush=True)
    write_text_atomic(args.out / "diffusion.json", json.dumps(
        {"environment": run_record("bench.diffusion_bench", argv), "scenes": records}, indent=1, default=str))
    write_text_atomic(args.out / "report.md", report(records, args))
    print(report(records, args))
    return 0


if __name__ == "__main__":
    sys.exit(main())
