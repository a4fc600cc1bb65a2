"""Error by scattering order: which part of the light a method gets wrong (issue 30).

``python -m bench.orders [--scenes builtin,blobs] [--size 32] [--target-noise 0.004]
[--methods photon_grid,diffusion] [--backend warp-cpu] [--out DIR]``

The path tracer at ``max_depth`` 1, 2 and the scene's own gives order-resolved
references (:func:`reference_split`): order 1 is the depth-1 image (single
scattering, plus what is seen unscattered: background, emission), order 2 the
depth-2 image minus the depth-1 image, orders 3+ the full image minus the
depth-2 image. Each of the three is a converged reference
(:func:`measure.reference_cache.converged_reference`) on its own seeds (its own
``stream``), so the parts' standard errors add in quadrature and the split sums
to the full image exactly.

The methods are split the same way where they have an order limit:

- ``photon_grid`` (:func:`photon_grid_split`): its photons deposit from their
  second collision on and ``render.max_depth`` stops them, so a render at
  ``max_depth`` 1 is its single scattering alone (the slicer's ``shadowed``),
  at 2 that plus its order 2, and at the scene's depth all of it. The three use
  the same photons (the same seed: a photon's first two collisions are the same
  in all three), so the parts are the method's own. The eye lobe is fitted per
  cell to the photons deposited there, so the order-2 grid has its own lobe and
  "orders 3+" is the full image minus the order-2 image, not an image of the
  deeper photons alone.
- ``diffusion`` (:func:`diffusion_split`): its single scattering is the
  slicer's ``shadowed``; its source ``q0`` (and first moment ``q1``) is the
  once-scattered light, and one solve gives the fluence of every order from 2
  up at once. No term of it is the second order alone (splitting the solve by
  ``q0`` and ``q1`` separates two moments of the same source, not orders), so
  it is scored on order 1 and orders 2+ together.

Every part is scored (:func:`score`) by its share of the reference's light,
its relative L2 against the reference's part of the same order, its energy
ratio, and the reference part's noise floor. Rows go to ``DIR/orders.json``;
the table (:mod:`bench.orders_table`) is printed, written to ``DIR/orders.md``,
and shown in the bench's ``report.md`` / ``report.html`` when ``DIR`` is a
bench folder (``volgi bench --out DIR``, then ``python -m bench.orders --out
DIR``: the study rewrites the folder's report with the section; a later bench
run into it keeps the section while ``orders.json`` is there). A separate
study rather than a column of the bench's own rows: the split needs three
converged references per scene, where the bench has one, and one render per
order of each method. A figure per scene, ``DIR/orders_<scene>.png``: the parts of the
reference and of each method, one exposure, and each method's |error| x4.

Scenes: the built-in ones (``builtin``), three blobs lit from the front, the
back and the side (``blobs``, :func:`blob_scene`: the lumpy ball of issue 30,
made from a scene dict through :func:`volgi.api.prepare`), and the built-ins
with ambient light without it (``no_ambient``, :func:`scene_and_medium`: the
slicers' ambient term is not split by order).
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Optional

import numpy as np

from measure.metrics import exposure_for, noise_debiased, noise_rel_l2, rel_l2
from measure.reference_cache import DEFAULT_CACHE_DIR, converged_reference
from volgi.api import prepare
from volgi.render import Renderer
from volgi.scene_io import load_scene
from volgi.scenes import builtin_scenes

from .calibration_sets import generated_set
from .contact import image_grid
from .report import write_report
from .report_html import load_rows
from .orders_lobes import two_lobes_split
from .orders_table import ORDER_PARTS, ORDERS_STEM, markdown_table, write_orders_md
from .study import Case, Study, main, pick_methods

#: the methods with an order split, and how each is split
SPLIT_METHODS = ("photon_grid", "diffusion")
#: levers measured by order, on request (``--methods``): :mod:`bench.orders_lobes`
LEVERS = ("photon_grid_two_lobes",)
#: the blobs' light directions (travelling): with the view (front), towards the
#: camera (back), across it (side), 20 degrees from above; the camera is on +z
BLOB_LIGHTS = {"front": (0.0, -0.34, -0.94), "back": (0.0, -0.34, 0.94),
               "side": (0.94, -0.34, 0.0)}
#: the suffix of a built-in scene's name with its ambient light off
NO_AMBIENT = "_no_ambient"
#: the reference's streams: depth 1, depth 2, full; a check uses another
STREAMS = {"1": 0, "2": 1, "full": 2}


@dataclass
class OrderSplit:
    """A split image: ``parts[order]`` ``(H, W, 3)`` float64 for ``order`` in
    :data:`bench.orders_table.ORDER_PARTS` (a method without a split lacks
    ``2`` and ``3+``), and, for a reference, ``std[order]`` its standard error."""

    parts: dict
    std: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)


def split_from_depths(d1, d2, full, se1=None, se2=None, sef=None) -> OrderSplit:
    """Parts from the images at ``max_depth`` 1, 2 and full: ``1 = d1``,
    ``2 = d2 - d1``, ``3+ = full - d2``, ``2+ = full - d1``. With the standard
    errors of independent renders, each part's is the quadrature sum of its
    terms'."""
    d1, d2, full = (np.asarray(a, np.float64) for a in (d1, d2, full))
    parts = {"1": d1, "2": d2 - d1, "3+": full - d2, "2+": full - d1, "all": full}
    std = {}
    if se1 is not None and se2 is not None and sef is not None:
        s1, s2, sf = (np.asarray(a, np.float64) for a in (se1, se2, sef))
        std = {"1": s1, "2": np.hypot(s2, s1), "3+": np.hypot(sf, s2),
               "2+": np.hypot(sf, s1), "all": sf}
    return OrderSplit(parts, std)


def depth_references(scene, medium, backend: str, target_noise: float, max_spp: int,
                     cache_dir=None, stream0: int = 0, log=None) -> dict:
    """``{"1", "2", "full"}`` -> the converged ``pathtrace`` reference at that
    ``max_depth`` (cached), each on its own stream ``stream0 + STREAMS[k]``."""
    depth = {"1": 1, "2": 2, "full": int(scene.render.max_depth)}
    if depth["full"] <= 2:
        raise ValueError(f"{scene.name}: render.max_depth is {depth['full']}: no orders 3+ "
                         "to split off (expected at least 3)")
    refs = {}
    for k, d in depth.items():
        t0 = time.perf_counter()
        refs[k] = converged_reference(scene, target_noise, max_spp=max_spp, backend=backend,
                                      cache_dir=cache_dir, medium=medium, max_depth=d,
                                      stream=stream0 + STREAMS[k])
        if log is not None:
            i = refs[k].info
            log(f"  {scene.name}: reference max_depth {d}: {i.get('spp')} spp, noise "
                f"{i.get('noise_rel_l2', float('nan')):.4f} ({i.get('cache')}, "
                f"{time.perf_counter() - t0:.1f} s)")
    return refs


def reference_split(refs: dict) -> OrderSplit:
    """:func:`split_from_depths` of :func:`depth_references`."""
    s = split_from_depths(refs["1"].image, refs["2"].image, refs["full"].image,
                          refs["1"].std_error, refs["2"].std_error, refs["full"].std_error)
    s.info = {k: {"spp": r.info.get("spp"), "noise_rel_l2": r.info.get("noise_rel_l2"),
                  "max_depth": r.info.get("max_depth")} for k, r in refs.items()}
    return s


def photon_grid_split(rd: Renderer, scene, **options) -> OrderSplit:
    """``photon_grid`` rendered at ``max_depth`` 1, 2 and the scene's, same
    photons (the scene's seed unless ``options`` gives one); ``options`` are the
    method's (``photons``, ``grid``, ``lobe``, ``lobes``, ``eye_phase``)."""
    imgs, secs = {}, {}
    for k, d in (("1", 1), ("2", 2), ("full", int(scene.render.max_depth))):
        t0 = time.perf_counter()
        imgs[k] = rd.render("photon_grid", scene=scene.with_render(max_depth=d), **options).image
        secs[k] = time.perf_counter() - t0
    s = split_from_depths(imgs["1"], imgs["2"], imgs["full"])
    s.info = {"seconds": secs, "options": dict(options)}
    return s


def diffusion_split(rd: Renderer, scene, shadowed=None) -> OrderSplit:
    """``diffusion``: order 1 its single scattering (the slicer's ``shadowed``,
    rendered unless given), orders 2+ the rest of its image."""
    t0 = time.perf_counter()
    single = rd.render("shadowed", scene=scene).image if shadowed is None else shadowed
    full = rd.render("diffusion", scene=scene)
    d1, f = np.asarray(single, np.float64), np.asarray(full.image, np.float64)
    info = {"seconds": time.perf_counter() - t0}
    if isinstance(full.info.get("diffusion"), dict):
        info["solver"] = {k: v for k, v in full.info["diffusion"].items()
                          if isinstance(v, (int, float, str))}
    return OrderSplit({"1": d1, "2+": f - d1, "all": f}, {}, info)


def score(ref: OrderSplit, test: OrderSplit) -> list[dict]:
    """One dict per part ``test`` has: ``order``, ``share`` (the test part's
    sum over the reference's whole), ``ref_share``, ``rel_l2`` (against the
    reference part), ``rel_l2_debiased`` (the noise floor taken out in
    quadrature, :func:`measure.metrics.noise_debiased`), ``of_image`` (the
    part's error over the whole reference image's L2 norm: how much of the
    image's error is in this order), ``energy`` (sum over the reference part's
    sum) and ``noise`` (the reference part's floor)."""
    total = float(ref.parts["all"].sum())
    whole = max(float(np.sqrt(np.sum(ref.parts["all"] ** 2))), 1e-30)
    out = []
    for order in ORDER_PARTS:
        if order not in test.parts:
            continue
        r, t = ref.parts[order], test.parts[order]
        err = rel_l2(r, t)
        noise = noise_rel_l2(r, ref.std[order]) if order in ref.std else None
        rs = float(r.sum())
        out.append(dict(order=order, share=float(t.sum()) / total, ref_share=rs / total,
                        rel_l2=err, rel_l2_debiased=noise_debiased(err, noise),
                        of_image=float(np.sqrt(np.sum((t - r) ** 2))) / whole,
                        energy=float(t.sum()) / rs if rs > 0 else None, noise=noise))
    return out


# ---------------------------------------------------------------- scenes

def blob_scene(light: str, size: int = 32, n: int = 32, scale: float = 8.0, seed: int = 11):
    """Issue 30's lumpy ball (``n^3`` voxels, density ``ball x (0.5 + 0.5 u)``,
    ``u`` uniform noise, x ``scale``; albedo 0.95, HG g 0.6), seen from +z and lit
    from ``light`` (:data:`BLOB_LIGHTS`), as a scene dict through
    :func:`volgi.api.prepare`. Returns the :class:`volgi.api.Prepared`."""
    rng = np.random.default_rng(seed)
    z, y, x = np.meshgrid(*(np.linspace(-1.0, 1.0, n),) * 3, indexing="ij")
    ball = np.clip(1.0 - (x * x + y * y + z * z), 0.0, 1.0)
    density = (ball * (0.5 + 0.5 * rng.random(ball.shape))).astype(np.float32)  # (z, y, x)
    return prepare(density, settings={
        "name": f"blob_{light}",
        "description": f"issue 30's blob (seed {seed}, {n}^3 voxels), lit from the {light}",
        "medium": {"density_scale": float(scale), "albedo": 0.95,
                   "phase": {"type": "hg", "g": 0.6}},
        "light": {"direction": list(BLOB_LIGHTS[light]), "irradiance": 3.0},
        "camera": {"position": [0.0, 0.0, 3.5], "target": [0.0, 0.0, 0.0], "fov": 45.0,
                   "width": int(size), "height": int(size)},
        "render": {"method": "shadowed", "slices": 128, "light_buffer": 64, "taps": 4}})


def _ambient_builtins() -> list[str]:
    """The built-in scenes with ambient light (the frog and the head)."""
    return [n for n, p in builtin_scenes().items() if load_scene(p).light.has_ambient]


def _heldout() -> dict:
    """The 15 held-out calibration scenes (``calib-test``), by name."""
    return {sc.name: sc for sc in generated_set("test")}


def scene_names(spec: str) -> list[str]:
    """``builtin`` -> every built-in scene, ``blobs`` -> the three blobs,
    ``no_ambient`` -> the built-ins with ambient light, without it
    (``frog_no_ambient``: see :func:`scene_and_medium`), ``heldout`` -> the
    held-out calibration scenes, else names."""
    out = []
    for name in (s for s in spec.split(",") if s):
        out += list(builtin_scenes()) if name == "builtin" else \
            [f"blob_{k}" for k in BLOB_LIGHTS] if name == "blobs" else \
            [f"{n}{NO_AMBIENT}" for n in _ambient_builtins()] if name == "no_ambient" else \
            list(_heldout()) if name == "heldout" else [name]
    known = set(builtin_scenes()) | {f"blob_{k}" for k in BLOB_LIGHTS} \
        | {f"{n}{NO_AMBIENT}" for n in builtin_scenes()} | set(_heldout())
    bad = [n for n in out if n not in known]
    if bad:
        raise ValueError(f"--scenes: {', '.join(bad)}: not a built-in scene nor a blob "
                         f"(expected builtin, blobs, no_ambient, heldout or names among "
                         f"{', '.join(sorted(known))})")
    return list(dict.fromkeys(out))


def scene_and_medium(name: str, size: int):
    """``(scene, medium)`` at ``size`` x ``size``; medium None: prepared by the
    Renderer. ``<builtin>_no_ambient``: the built-in scene with its ambient light
    off. The slicers model ambient light as unshadowed single scattering (exact
    in the white furnace: it stands for ambient light of every order), the path
    tracer exactly, so with ambient light a slicer's order 1 holds ambient
    light of higher orders and its orders 2+ lack it."""
    if name.startswith("blob_"):
        p = blob_scene(name[len("blob_"):], size=size)
        return p.scene, p.medium
    if name in _heldout():
        return _heldout()[name].with_camera(width=size, height=size), None
    base = name[:-len(NO_AMBIENT)] if name.endswith(NO_AMBIENT) else name
    scene = load_scene(builtin_scenes()[base]).with_camera(width=size, height=size)
    if base != name:
        scene = replace(scene, name=name, light=replace(scene.light, ambient=(0.0, 0.0, 0.0)))
    return scene, None


# ---------------------------------------------------------------- the figure

def order_figure(path, scene: str, ref: OrderSplit, tests: dict) -> Path:
    """The parts of the reference and of each method (one exposure: the
    reference's, from its whole image), and each method's |error| x4."""
    exposure = exposure_for(ref.parts["all"])
    def row(split):
        return [(o, split.parts[o]) for o in ORDER_PARTS if o in split.parts]
    rows = [("pathtrace", row(ref))]
    for m, s in tests.items():
        rows.append((m, row(s)))
        rows.append((f"|{m} - ref| x4", [(o, 4.0 * np.abs(s.parts[o] - ref.parts[o]))
                                         for o in ORDER_PARTS if o in s.parts]))
    return image_grid(path, rows, [exposure] * len(rows), title=f"{scene}: by scattering order")


# ---------------------------------------------------------------- the study

#: each split method and lever -> (its split, whether the photon options go to it)
SPLITTERS = {"photon_grid": (photon_grid_split, True), "diffusion": (diffusion_split, False),
             "photon_grid_two_lobes": (two_lobes_split, True)}


def _methods(args) -> tuple:
    """``--methods`` among the split methods and the levers (default the methods)."""
    return pick_methods(args.methods, SPLIT_METHODS + LEVERS) if args.methods else SPLIT_METHODS


class Orders(Study):
    name = ORDERS_STEM
    summary = __doc__.splitlines()[0]
    default_out = "bench_out/orders"

    def add_arguments(self, p):
        p.add_argument("--scenes", default="builtin,blobs",
                       help="comma-separated: builtin, blobs, or scene names (default both sets)")
        p.add_argument("--size", type=int, default=32, help="image side in pixels (default 32)")
        p.add_argument("--backend", default="warp-cpu")
        p.add_argument("--methods", default="",
                       help=f"among {', '.join(SPLIT_METHODS + LEVERS)} (default "
                            f"{', '.join(SPLIT_METHODS)})")
        p.add_argument("--target-noise", type=float, default=0.004,
                       help="noise floor of each depth's reference (default 0.004)")
        p.add_argument("--max-spp", type=int, default=65536)
        p.add_argument("--photons", type=int, default=None,
                       help="photon_grid photons (default the method's)")
        p.add_argument("--grid", type=int, default=None, help="photon_grid grid (default its)")
        p.add_argument("--lobes", type=int, default=None,
                       help="photon_grid lobes a cell, 1 or 2 (default its)")
        p.add_argument("--eye-phase", default=None,
                       help="photon_grid eye_phase, lobe or exact (default its)")
        p.add_argument("--cache", default=str(DEFAULT_CACHE_DIR), help="the references' cache")
        p.add_argument("--no-figures", action="store_true")

    def cases(self, args):
        _methods(args)
        return [Case(n, {"scene": n}) for n in scene_names(args.scenes)]

    def run(self, case, args):
        scene, medium = scene_and_medium(case.params["scene"], args.size)
        rd = Renderer(scene, args.backend, medium=medium)
        refs = depth_references(scene, rd.medium, args.backend, args.target_noise, args.max_spp,
                                Path(args.cache), log=print)
        ref = reference_split(refs)
        tests = {}
        opts = {k: v for k, v in (("photons", args.photons), ("grid", args.grid),
                                  ("lobes", args.lobes), ("eye_phase", args.eye_phase))
                if v is not None}
        for m in _methods(args):
            split, takes_options = SPLITTERS[m]
            tests[m] = split(rd, scene, **opts) if takes_options else split(rd, scene)
        if not args.no_figures:
            order_figure(Path(args.out) / f"orders_{scene.name}.png", scene.name, ref, tests)
        base = dict(scene=scene.name, size=args.size, backend=args.backend)
        rows = [dict(base, method="pathtrace", order=o, ref_share=float(ref.parts[o].sum())
                     / float(ref.parts["all"].sum()), share=None,
                     noise=noise_rel_l2(ref.parts[o], ref.std[o]),
                     ref_spp=ref.info["full"]["spp"], depths=ref.info)
                for o in ORDER_PARTS]
        for m, s in tests.items():
            rows += [dict(base, method=m, **sc, info=s.info) for sc in score(ref, s)]
        return rows

    def report(self, rows, args):
        table = markdown_table(rows)
        if not table:
            return None
        print(table)
        out = Path(args.out)
        write_orders_md(out, rows)
        if (out / "results.json").is_file():    # a bench folder: its report gains the section
            meta = json.loads((out / "results.json").read_text(encoding="utf-8")).get("meta", {})
            write_report(out, load_rows(out), meta)
            print(f"{ORDERS_STEM}: the bench report in {out} rewritten with the table")
        by = {(r["scene"], r["method"], r["order"]): r.get("rel_l2") for r in rows}
        return {f"{s}/{m}/{o}": e for (s, m, o), e in by.items() if m != "pathtrace"}


STUDY = Orders()

if __name__ == "__main__":
    raise SystemExit(main(STUDY))
