"""Why Kniss's multiple-scattering model is too bright, shown on the slab and the cloud.

``python -m bench.diagnose_kniss --out docs/images`` renders, for each scene:

- ``shadowed`` (the slicer's direct, single-scattered light) and ``multiple``
  (Kniss et al. 2003); their difference is the model's indirect term;
- ``pathtrace`` with ``max_depth = 1`` (the true single scattering) and in
  full; their difference is the true multiply scattered light;

and plots all four along the middle row of the image, then sweeps the albedo
(0.5 to 0.999) to show the indirect term growing where the path tracer's
does not. It also prints the blur radius per slice in light-buffer texels
(``volgi.frame.setup_slicing``). Writes ``kniss_diagnosis.png`` and
``kniss_diagnosis.json`` (every number in the figure) to ``--out``.
"""
from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

from volgi.frame import setup_slicing
from volgi.imageio import write_text_atomic
from volgi.render import render
from volgi.scene_io import load_scene
from volgi.scenes import builtin_scenes
from volgi.transfer_functions import prepare_medium

from .contact import pyplot, save_figure

ALBEDOS = (0.5, 0.8, 0.95, 0.99, 0.999)


def _scene(name: str, size: int, albedo=None):
    sc = load_scene(builtin_scenes()[name]).with_camera(width=size, height=size)
    if albedo is not None:
        sc = replace(sc, medium=replace(sc.medium, albedo=(albedo,) * 3))
    return sc


def decompose(sc, spp: int) -> dict:
    """The four images of the module docstring, as luminance-free channel means."""
    med = prepare_medium(sc)
    out = {
        "slicer_direct": render(sc, "shadowed", "numpy", medium=med).image,
        "slicer_total": render(sc, "multiple", "numpy", medium=med).image,
        "pt_single": render(sc, "pathtrace", "warp-cpu", medium=med, spp=spp,
                            max_depth=1, seed=5).image,
        "pt_total": render(sc, "pathtrace", "warp-cpu", medium=med, spp=spp, seed=6).image,
    }
    out["slicer_indirect"] = out["slicer_total"] - out["slicer_direct"]
    out["pt_multiple"] = out["pt_total"] - out["pt_single"]
    return out


def blur_radius(sc) -> float:
    s = setup_slicing(sc, prepare_medium(sc), sc.render.slices)
    return s.blur_radius_texels


def albedo_sweep(name: str, size: int, spp: int) -> dict:
    rows = {"albedo": list(ALBEDOS), "slicer_indirect": [], "pt_multiple": [],
            "slicer_total": [], "pt_total": []}
    for a in ALBEDOS:
        d = decompose(_scene(name, size, a), spp)
        for k in ("slicer_indirect", "pt_multiple", "slicer_total", "pt_total"):
            rows[k].append(float(d[k].mean()))
    return rows


def plot(path: Path, profiles: dict, sweeps: dict) -> None:
    plt = pyplot()
    names = list(profiles)
    fig, axes = plt.subplots(2, len(names), figsize=(5.2 * len(names), 7.5), squeeze=False)
    for c, name in enumerate(names):
        ax = axes[0][c]
        d = profiles[name]
        row = d["pt_total"].shape[0] // 2
        for key, style in (("slicer_direct", "C0-"), ("slicer_indirect", "C0--"),
                           ("pt_single", "C3-"), ("pt_multiple", "C3--")):
            ax.plot(d[key][row, :, :].mean(axis=-1), style, label=key.replace("_", " "))
        ax.set_title(f"{name}: middle row, radiance (mean of RGB)")
        ax.set_xlabel("pixel column")
        ax.legend(fontsize=8)
        ax = axes[1][c]
        s = sweeps[name]
        ax.semilogx([1 - a for a in s["albedo"]], s["slicer_indirect"], "C0o--",
                    label="Kniss indirect (multiple - shadowed)")
        ax.semilogx([1 - a for a in s["albedo"]], s["pt_multiple"], "C3o--",
                    label="path-traced multiple scattering")
        ax.invert_xaxis()
        ax.set_xlabel("1 - albedo")
        ax.set_ylabel("image mean")
        ax.set_title(f"{name}: indirect light against albedo")
        ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, dpi=90)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/images")
    ap.add_argument("--size", type=int, default=64)
    ap.add_argument("--spp", type=int, default=256)
    ap.add_argument("--scenes", default="slab,cloud")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    profiles, sweeps, summary = {}, {}, {}
    for name in args.scenes.split(","):
        sc = _scene(name, args.size)
        profiles[name] = decompose(sc, args.spp)
        sweeps[name] = albedo_sweep(name, args.size, args.spp)
        d = profiles[name]
        summary[name] = dict(
            brightness_ratio=float(d["slicer_total"].mean() / d["pt_total"].mean()),
            indirect_ratio=float(d["slicer_indirect"].mean() / max(d["pt_multiple"].mean(),
                                                                    1e-12)),
            direct_ratio=float(d["slicer_direct"].mean() / d["pt_single"].mean()),
            blur_radius_texels_per_slice=blur_radius(sc),
            albedo_sweep=sweeps[name])
        print(name, json.dumps({k: v for k, v in summary[name].items() if k != "albedo_sweep"}))
    plot(out / "kniss_diagnosis.png", profiles, sweeps)
    write_text_atomic(out / "kniss_diagnosis.json", json.dumps(dict(
        size=args.size, spp=args.spp, scenes=summary), indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
