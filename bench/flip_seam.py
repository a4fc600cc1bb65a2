"""The half-angle flip seam: how much the image jumps where the light crosses
the perpendicular to the view, against the light-buffer size.

Half-angle slicing picks the half vector between the view and the light when
the light is behind the viewer (``dot(d_v, w_l) >= 0``) and between the
*inverted* view and the light otherwise: at the perpendicular the slices turn
through 90 degrees at once, so the two sides carry different discretisation
errors and the image jumps. ``python -m bench.flip_seam --out docs/images``
sweeps the light through the flip, renders ``shadowed`` and ``multiple`` at
several light-buffer sizes (numpy), and writes ``flip_seam.png`` (image mean
against the light's angle from the perpendicular) and ``flip_seam.json``: the
seam, ``||I(+eps) - I(-eps)|| / ||I||`` at ``eps = 1e-6`` rad, per method and
size, beside the change the same angle step makes away from the flip. A study
of :mod:`bench.study`: its cases are the seams by size, by slice count and the
light sweeps; the figure is drawn from the stored rows.
"""
from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from volgi.registry import KNISS, light_buffer_methods
from volgi.render import render
from volgi.scene import CameraSpec, LightSpec, MediumSpec, PhaseSpec, RenderSpec, Scene, \
    VolumeSpec
from volgi.transfer_functions import prepare_medium

from measure.metrics import rel_l2

from .contact import pyplot, save_figure
from .study import Case, Study, main

SIZES = (32, 64, 128, 256)
METHODS = light_buffer_methods(KNISS)             # Kniss's light buffer, with and without indirect
EPS = 1e-6


SLICES = (32, 64, 256, 1024)


def base_scene(size: int, slices: int = 64) -> Scene:
    """The probe's sphere (16^3, density 3, albedo 0.9, HG 0.3), 32x32, 64 slices."""
    return Scene(name="flip", volume=VolumeSpec(source="sphere", resolution=(16, 16, 16)),
                 medium=MediumSpec(density_scale=3.0, albedo=(0.9,) * 3,
                                   phase=PhaseSpec("hg", g=0.3)),
                 light=LightSpec(direction=(1.0, 0.0, 0.0), irradiance=(1.0, 1.0, 1.0)),
                 camera=CameraSpec(position=(0.0, 0.0, 4.0), target=(0.0, 0.0, 0.0),
                                   fov=40.0, width=32, height=32),
                 render=RenderSpec(slices=slices, light_buffer=size))


def lit_at(sc: Scene, angle: float) -> Scene:
    """Light at ``angle`` rad past the perpendicular to the view (-z): positive
    angles put it behind the viewer (travelling along -z)."""
    w = (math.cos(angle), 0.0, -math.sin(angle))
    return replace(sc, light=replace(sc.light, direction=w))


def seam(method: str, size: int, slices: int = 64) -> dict:
    sc = base_scene(size, slices)
    med = prepare_medium(sc)
    a = render(lit_at(sc, -EPS), method, "numpy", medium=med).image
    b = render(lit_at(sc, EPS), method, "numpy", medium=med).image
    c = render(lit_at(sc, 0.05 + EPS), method, "numpy", medium=med).image
    d = render(lit_at(sc, 0.05 - EPS), method, "numpy", medium=med).image
    return dict(seam=rel_l2(b, a), away=rel_l2(c, d))


def sweep(method: str, size: int, angles) -> list:
    sc = base_scene(size)
    med = prepare_medium(sc)
    return [float(render(lit_at(sc, t), method, "numpy", medium=med).image.mean())
            for t in angles]


ANGLES = np.concatenate([np.linspace(-0.2, -0.004, 8), [-EPS, EPS], np.linspace(0.004, 0.2, 8)])
SWEEP_SIZES = (32, 128)
BY_SLICES_SIZE = 128


class FlipSeam(Study):
    name = "flip_seam"
    summary = __doc__.splitlines()[0]
    default_out = "docs/images"

    def cases(self, args):
        out = [Case(f"seam/{m}/{s}", {"kind": "seam", "method": m, "size": s, "slices": 64})
               for m in METHODS for s in SIZES]
        out += [Case(f"slices/{m}/{n}", {"kind": "slices", "method": m,
                                         "size": BY_SLICES_SIZE, "slices": n})
                for m in METHODS for n in SLICES]
        out += [Case(f"sweep/{m}/{s}", {"kind": "sweep", "method": m, "size": s})
                for m in METHODS for s in SWEEP_SIZES]
        return out

    def run(self, case, args):
        p = case.params
        if p["kind"] == "sweep":
            return [dict(p, angles=ANGLES.tolist(), means=sweep(p["method"], p["size"], ANGLES))]
        return [dict(p, eps=EPS, **seam(p["method"], p["size"], p["slices"]))]

    def report(self, rows, args):
        kind = {k: [r for r in rows if r["kind"] == k] for k in ("seam", "slices", "sweep")}
        result = {m: {r["size"]: r for r in kind["seam"] if r["method"] == m} for m in METHODS}
        by_slices = {m: {r["slices"]: r["seam"] for r in kind["slices"] if r["method"] == m}
                     for m in METHODS}
        curves = {m: {r["size"]: r["means"] for r in kind["sweep"] if r["method"] == m}
                  for m in METHODS}
        for m in METHODS:
            print(m, {s: f"{v['seam']:.2e} (away {v['away']:.1e})" for s, v in result[m].items()},
                  "by slices at 128^2:", {n: f"{v:.2e}" for n, v in by_slices[m].items()})
        complete = all(len(result[m]) == len(SIZES) and len(by_slices[m]) == len(SLICES)
                       and len(curves[m]) == len(SWEEP_SIZES) for m in METHODS)
        if complete:
            plot(Path(args.out) / "flip_seam.png", result, by_slices, curves)


def plot(path: Path, result: dict, by_slices: dict, curves: dict) -> None:
    plt = pyplot()
    fig, axes = plt.subplots(1, 4, figsize=(20, 4.2))
    for ax, m in zip(axes[:2], METHODS):
        for s, ys in curves[m].items():
            ax.plot(np.degrees(ANGLES), ys, "o-", ms=3, label=f"light buffer {s}^2")
        ax.axvline(0.0, color="0.6", lw=0.8)
        ax.set_xlabel("light angle past the perpendicular to the view (degrees)")
        ax.set_ylabel("image mean")
        ax.set_title(f"{m}: a light sweep through the half-angle flip")
        ax.legend(fontsize=8)
    ax = axes[2]
    for m in METHODS:
        ax.loglog(SIZES, [result[m][s]["seam"] for s in SIZES], "o-", label=f"{m}: seam")
        ax.loglog(SIZES, [result[m][s]["away"] for s in SIZES], "x:",
                  label=f"{m}: same step away from the flip")
    ax.set_xlabel("light-buffer side (texels)")
    ax.set_ylabel(f"relative L2 between +-{EPS:g} rad")
    ax.set_title("the seam against light-buffer size (64 slices)")
    ax.legend(fontsize=8)
    ax = axes[3]
    for m in METHODS:
        ax.loglog(SLICES, [by_slices[m][n] for n in SLICES], "o-", label=m)
    ax.loglog(SLICES, [by_slices["shadowed"][SLICES[0]] * SLICES[0] / n for n in SLICES], "k:",
              label="first order")
    ax.set_xlabel("slices")
    ax.set_ylabel("seam (relative L2)")
    ax.set_title("the seam against slices (128^2 light buffer)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, dpi=90)


STUDY = FlipSeam()


if __name__ == "__main__":
    raise SystemExit(main(STUDY))
