"""``photon_grid`` against the converged path tracer on the built-in scenes.

``python -m bench.photon_grid_bench [--size 64] [--ref-spp 2048] [--photons 65536]
[--grid 24] [--out bench/results/photon_grid]`` renders every built-in scene
(those whose volume loads here) at ``size`` x ``size`` with ``photon_grid``,
``two_stream``, ``multiple`` and ``shadowed`` on ``--backend`` (default
``warp-cpu``), scores each by relative L2 (``skimage.metrics.normalized_root_mse``)
against a ``pathtrace`` reference of ``--ref-spp`` samples
(:func:`measure.reference_cache.reference_image`), reports the reference's own
noise floor, and times ``photon_grid``: its photon pass (a fresh grid, kernels
already compiled), its eye pass and the whole cached frame (best of
``--repeat``); ``--shares`` adds where the light comes from (the shares of the
reference's light in ``shadowed``, ``raymarch_single`` and the grid). A sweep
over photons and grid cells on ``--sweep-scene`` shows
where the error comes from. Writes ``results.json``, ``report.md`` and a
contact sheet per scene (reference | photon_grid | two_stream) as PNG.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from skimage.metrics import normalized_root_mse

from measure.reference_cache import reference_image
from volgi.imageio import save_png
from measure.environment import run_record
from volgi.render import Renderer, render
from volgi.scene_io import load_scene
from volgi.scenes import builtin_scenes

RIVALS = ("two_stream", "multiple", "shadowed")


def _time_photon_grid(sc, backend, kw, repeat):
    build, frame = [], []
    rd = Renderer(sc, backend)
    for _ in range(repeat):
        rd.forget_light()
        r = rd.render("photon_grid", **kw)
        build.append(r.info["photon_seconds"])
        t0 = time.perf_counter()
        r = rd.render("photon_grid", **kw)
        frame.append(time.perf_counter() - t0)
    return r, min(build), min(frame), r.info["eye_seconds"]


def scene_row(name, path, args):
    sc = load_scene(path).with_camera(width=args.size, height=args.size)
    ref = reference_image(sc, "pathtrace", args.ref_backend, spp=args.ref_spp)
    se = ref.std_error.astype(np.float64)
    floor = float(np.sqrt((se ** 2).sum()) / np.sqrt((ref.image.astype(np.float64) ** 2).sum()))
    kw = dict(photons=args.photons, grid=args.grid)
    render(sc, "photon_grid", args.backend, **kw)          # compile
    pgr, t_build, t_frame, t_eye = _time_photon_grid(sc, args.backend, kw, args.repeat)
    row = dict(scene=name, noise_floor=floor, photon_grid=normalized_root_mse(ref.image, pgr.image),
               photon_build_s=t_build, frame_s=t_frame, eye_s=t_eye,
               grid_shape=list(pgr.info["grid_shape"]))
    hq = render(sc, "photon_grid", args.backend, photons=args.hq_photons, grid=args.hq_grid)
    row["photon_grid_hq"] = normalized_root_mse(ref.image, hq.image)
    row["photon_grid_isotropic"] = normalized_root_mse(
        ref.image, render(sc, "photon_grid", args.backend, lobe=False, **kw).image)
    imgs = [ref.image, pgr.image]
    for m in RIVALS:
        render(sc, m, args.backend)                          # compile, build the renderer
        t0 = time.perf_counter()
        img = render(sc, m, args.backend).image
        row[m] = normalized_root_mse(ref.image, img)
        row[m + "_s"] = time.perf_counter() - t0
        if m == "two_stream":
            imgs.append(img)
    row["energy_ratio"] = float(pgr.image.sum() / ref.image.sum())
    if args.shares:     # where the light comes from: shares of the reference's light
        single = render(sc, "shadowed", args.backend).image
        exact = render(sc, "raymarch_single", args.backend).image
        total = float(ref.image.sum())
        row.update(shadowed_share=float(single.sum()) / total,
                   raymarch_single_share=float(exact.sum()) / total,
                   grid_share=float((pgr.image - single).sum()) / total,
                   reference_ms_share=float((ref.image - exact).sum()) / total,
                   with_exact_single=normalized_root_mse(ref.image, exact + pgr.image - single))
    if sc.render.surface_shading > 0:     # a slicer-only term the path tracer does not have
        flat = sc.with_render(surface_shading=0.0)
        row["photon_grid_no_surface"] = normalized_root_mse(
            ref.image, render(flat, "photon_grid", args.backend, **kw).image)
    sheet = np.concatenate(imgs, axis=1)
    save_png(Path(args.out) / f"contact_{name}.png", sheet / max(float(np.percentile(sheet, 99.5)), 1e-6))
    return row


def sweep(name, args):
    sc = load_scene(builtin_scenes()[name]).with_camera(width=args.size, height=args.size)
    ref = reference_image(sc, "pathtrace", args.ref_backend, spp=args.ref_spp)
    out = []
    for grid in (8, 16, 24, 32, 48):
        for photons in (1 << 14, 1 << 16, 1 << 18):
            img = render(sc, "photon_grid", args.backend, photons=photons, grid=grid).image
            out.append(dict(grid=grid, photons=photons, rel_l2=normalized_root_mse(ref.image, img)))
            print(f"  sweep {name}: grid {grid:3d} photons {photons:7d} -> {out[-1]['rel_l2']:.3f}",
                  flush=True)
    return out


def report(rows, sw, args) -> str:
    lines = [f"# photon_grid against pathtrace ({args.ref_spp} spp), {args.size}x{args.size}, "
             f"{args.photons} photons, grid {args.grid}, {args.backend}", "",
             f"| scene | noise floor | `photon_grid` | lobe off | {args.hq_photons} photons, "
             f"grid {args.hq_grid} | `two_stream` | `multiple` | "
             "`shadowed` | photon pass ms | eye pass ms | frame ms (cached grid) | "
             "`shadowed` ms | energy vs ref |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['scene']} | {r['noise_floor']:.3f} | {r['photon_grid']:.3f} | "
                     f"{r['photon_grid_isotropic']:.3f} | {r['photon_grid_hq']:.3f} | "
                     f"{r['two_stream']:.3f} | "
                     f"{r['multiple']:.3f} | {r['shadowed']:.3f} | {1e3 * r['photon_build_s']:.0f} | "
                     f"{1e3 * r['eye_s']:.0f} | {1e3 * r['frame_s']:.0f} | {1e3 * r['shadowed_s']:.0f} | "
                     f"{r['energy_ratio']:.3f} |")
    if any("grid_share" in r for r in rows):
        lines += ["", "| scene | `shadowed` share | `raymarch_single` share | grid share | "
                  "reference - `raymarch_single` | rel. L2 with `raymarch_single` for single |",
                  "|---|---|---|---|---|---|"]
        lines += [f"| {r['scene']} | {r['shadowed_share']:.3f} | {r['raymarch_single_share']:.3f} | "
                  f"{r['grid_share']:.3f} | {r['reference_ms_share']:.3f} | "
                  f"{r['with_exact_single']:.3f} |" for r in rows if "grid_share" in r]
    flat = [r for r in rows if "photon_grid_no_surface" in r]
    if flat:
        lines += [""] + [f"{r['scene']} with `render.surface_shading = 0` (the slicer's surface "
                         f"term, which the path tracer does not have): `photon_grid` "
                         f"{r['photon_grid_no_surface']:.3f}" for r in flat]
    if sw:
        lines += ["", f"Sweep on {args.sweep_scene} (relative L2):", "",
                  "| grid | " + " | ".join(f"{p} photons" for p in sorted({s['photons'] for s in sw})) + " |",
                  "|---|" + "---|" * len({s['photons'] for s in sw})]
        for g in sorted({s["grid"] for s in sw}):
            lines.append(f"| {g} | " + " | ".join(f"{s['rel_l2']:.3f}" for s in sw if s["grid"] == g) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=64)
    ap.add_argument("--ref-spp", type=int, default=2048)
    ap.add_argument("--photons", type=int, default=1 << 17)
    ap.add_argument("--grid", type=int, default=16)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--hq-photons", type=int, default=1 << 18)
    ap.add_argument("--hq-grid", type=int, default=32)
    ap.add_argument("--backend", default="warp-cpu")
    ap.add_argument("--ref-backend", default="warp-cpu")
    ap.add_argument("--scenes", default="")
    ap.add_argument("--sweep-scene", default="")
    ap.add_argument("--out", default="bench/results/photon_grid")
    ap.add_argument("--shares", action="store_true",
                    help="also the shares of the reference's light: shadowed, raymarch_single, "
                         "the grid's, the reference minus raymarch_single")
    args = ap.parse_args(argv)
    Path(args.out).mkdir(parents=True, exist_ok=True)
    rows, skipped = [], {}
    names = args.scenes.split(",") if args.scenes else list(builtin_scenes())
    for name in names:
        try:
            rows.append(scene_row(name, builtin_scenes()[name], args))
        except ImportError as e:              # a volume whose loader is not installed here
            skipped[name] = str(e)
            continue
        r = rows[-1]
        print(f"{name:10s} floor {r['noise_floor']:.3f} photon_grid {r['photon_grid']:.3f} "
              f"(lobe off {r['photon_grid_isotropic']:.3f}) two_stream {r['two_stream']:.3f} "
              f"multiple {r['multiple']:.3f} shadowed {r['shadowed']:.3f} "
              f"photons {1e3 * r['photon_build_s']:.0f} ms frame {1e3 * r['frame_s']:.0f} ms", flush=True)
    sw = sweep(args.sweep_scene, args) if args.sweep_scene else []
    text = report(rows, sw, args) + "".join(f"\nSkipped {k}: {v}\n" for k, v in skipped.items())
    (Path(args.out) / "report.md").write_text(text)
    (Path(args.out) / "results.json").write_text(json.dumps(
        dict(environment=run_record("bench.photon_grid_bench", argv), args=vars(args),
             rows=rows, sweep=sw, skipped=skipped), indent=1))
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
