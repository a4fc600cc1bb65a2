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
``kniss_diagnosis.json`` (every number in the figure) to ``--out``. A study of
:mod:`bench.study`: one case per scene for the four images (their middle-row
profiles and means are its row) and one per scene and albedo for the sweep.
"""
from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

from volgi.frame import setup_slicing
from volgi.render import render
from volgi.scene_io import load_scene
from volgi.scenes import builtin_scenes
from volgi.transfer_functions import prepare_medium

from .contact import pyplot, save_figure
from .study import Case, Study, main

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


SWEEP_KEYS = ("slicer_indirect", "pt_multiple", "slicer_total", "pt_total")
PROFILE_KEYS = ("slicer_direct", "slicer_indirect", "pt_single", "pt_multiple")


def plot(path: Path, profiles: dict, sweeps: dict) -> None:
    plt = pyplot()
    names = list(profiles)
    fig, axes = plt.subplots(2, len(names), figsize=(5.2 * len(names), 7.5), squeeze=False)
    for c, name in enumerate(names):
        ax = axes[0][c]
        d = profiles[name]
        for key, style in zip(PROFILE_KEYS, ("C0-", "C0--", "C3-", "C3--")):
            ax.plot(d[key], style, label=key.replace("_", " "))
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


class DiagnoseKniss(Study):
    name = "kniss_diagnosis"
    summary = __doc__.splitlines()[0]
    default_out = "docs/images"

    def add_arguments(self, p):
        p.add_argument("--size", type=int, default=64)
        p.add_argument("--spp", type=int, default=256)
        p.add_argument("--scenes", default="slab,cloud")

    def cases(self, args):
        out = []
        for name in args.scenes.split(","):
            out.append(Case(f"images/{name}", {"kind": "images", "scene": name}))
            out += [Case(f"albedo/{name}/{a}", {"kind": "albedo", "scene": name, "albedo": a})
                    for a in ALBEDOS]
        return out

    def run(self, case, args):
        p = case.params
        if p["kind"] == "albedo":
            d = decompose(_scene(p["scene"], args.size, p["albedo"]), args.spp)
            return [dict(p, **{k: float(d[k].mean()) for k in SWEEP_KEYS})]
        sc = _scene(p["scene"], args.size)
        d = decompose(sc, args.spp)
        row = d["pt_total"].shape[0] // 2       # the middle row, mean of RGB
        return [dict(p, **{f"mean_{k}": float(v.mean()) for k, v in d.items()},
                     profiles={k: d[k][row, :, :].mean(axis=-1).tolist() for k in PROFILE_KEYS},
                     blur_radius_texels_per_slice=blur_radius(sc))]

    def report(self, rows, args):
        images = {r["scene"]: r for r in rows if r["kind"] == "images"}
        sweeps = {}
        for name in images:
            pts = sorted((r for r in rows if r["kind"] == "albedo" and r["scene"] == name),
                         key=lambda r: r["albedo"])
            sweeps[name] = {"albedo": [r["albedo"] for r in pts],
                            **{k: [r[k] for r in pts] for k in SWEEP_KEYS}}
        for name, r in images.items():
            print(name, json.dumps(dict(
                brightness_ratio=r["mean_slicer_total"] / r["mean_pt_total"],
                indirect_ratio=r["mean_slicer_indirect"] / max(r["mean_pt_multiple"], 1e-12),
                direct_ratio=r["mean_slicer_direct"] / r["mean_pt_single"],
                blur_radius_texels_per_slice=r["blur_radius_texels_per_slice"])))
        if images and all(len(s["albedo"]) == len(ALBEDOS) for s in sweeps.values()):
            plot(Path(args.out) / "kniss_diagnosis.png",
                 {n: r["profiles"] for n, r in images.items()}, sweeps)


STUDY = DiagnoseKniss()


if __name__ == "__main__":
    raise SystemExit(main(STUDY))
