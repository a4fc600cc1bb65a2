"""Frames under a moving camera and light: what a real-time user sees.

``python -m bench.orbit --backend warp-cpu --scenes cloud,wax_back --size 48
--frames 60 --out DIR`` renders, per scene, two orbits of ``--frames`` frames
(issue 21's "frames under a moving light and camera", issue 20's "amortised"):

- ``still``: the camera orbits the target about the camera's up axis,
  ``--camera-step`` degrees a frame (6: a full turn in 60 frames), under the
  scene's light;
- ``moving``: the same orbit with the light turning ``--light-step`` degrees a
  frame about the same axis (about the camera's right axis where the light is
  along the up axis).

Every method of the registry that renders an approximation on the backend
(the slicers and the rival ``pathtrace_oidn``, a fresh seed a frame) renders
every frame, in order, in one process, on one prepared medium; a method whose
renderer caches view-independent work (a grid keyed on light and medium)
reuses it by itself, and the row says so when its ``RenderResult.info`` does
(:func:`reused`). The study never asks which method it is timing.

Each frame is measured against that frame's converged path-traced reference
(``--ref-spp``, cached by :mod:`measure.reference_cache`). Per method and
orbit one row: total time, the amortised time a frame (total / frames), the
first frame's and the steady median of the rest, per-frame error (relative
L2; mean and max; each frame's in ``frame_rel_l2``) and flicker: for each
consecutive pair, the relative L2 of the method's change between the two
frames against the reference's own change, ``||dM - dR|| / ||dR||`` (0 when
the method changes exactly as the light transport does), beside the
reference's own noise on ``dR`` (``flicker_floor``).

Before a method's orbit, one warm-up frame at 8x8 pixels under the reversed
light loads its kernels; the kept light state is then forgotten
(:func:`volgi.registry.forget_light_state`), so the orbit starts from nothing.
Caches live as long as the process otherwise: the moving orbit's first frame
(the still orbit's light) may find the still orbit's grid, and ``reused_at``
says so.
"""
from __future__ import annotations

import math
from dataclasses import replace
from typing import Optional

import numpy as np
from scipy.spatial.transform import Rotation

from volgi.registry import METHODS, forget_light_state
from volgi.render import render, resolve_backend
from volgi.scene_io import load_scene
from volgi.scenes import builtin_scenes
from volgi.transfer_functions import prepare_medium

from measure.metrics import noise_debiased, noise_rel_l2, rel_l2
from measure.reference_cache import DEFAULT_CACHE_DIR, reference_image
from measure.timing import WallClock, backend_sync

from .study import Case, Study, main, parse_options, pick_methods

ORBITS = ("still", "moving")
#: info values by which a renderer says it reused work it had cached
REUSED_VALUES = ("cached", "hit", "refreshed")
SMALL = dict(frames=4, size=16, ref_spp=64)


def orbit_methods(backend: str) -> tuple[str, ...]:
    """The approximations the registry runs on ``backend``: every method but the
    ground truth (the references) and the unlit local one."""
    return tuple(n for n, m in METHODS.items()
                 if not m.is_ground_truth and m.lit and backend in m.backends)


# --- the orbit ---------------------------------------------------------------


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def _turn(v, axis, degrees: float) -> tuple:
    return tuple(float(c) for c in Rotation.from_rotvec(_unit(axis) * math.radians(degrees))
                 .apply(np.asarray(v, dtype=np.float64)))


def light_axis(scene) -> np.ndarray:
    """The camera's up axis, or its right axis where the light runs along up
    (a turn about up would not move it)."""
    cam = scene.camera
    up = _unit(cam.up)
    if abs(float(np.dot(up, _unit(scene.light.direction)))) < 0.99:
        return up
    return np.cross(_unit(np.subtract(cam.target, cam.position)), up)


def frame_scene(scene, frame: int, camera_step: float, light_step: float):
    """``scene`` at ``frame`` of the orbit: the camera turned ``frame *
    camera_step`` degrees about its up axis through the target, the light
    ``frame * light_step`` degrees about :func:`light_axis`."""
    cam = scene.camera
    offset = np.subtract(cam.position, cam.target)
    position = tuple(np.add(cam.target, _turn(offset, cam.up, frame * camera_step)))
    light = replace(scene.light, direction=_turn(scene.light.direction, light_axis(scene),
                                                 frame * light_step))
    return replace(scene, camera=replace(cam, position=tuple(map(float, position))),
                   light=light)


def orbit_scenes(scene, frames: int, camera_step: float, light_step: float) -> list:
    return [frame_scene(scene, f, camera_step, light_step) for f in range(frames)]


# --- measuring it ------------------------------------------------------------


def reused(info: dict) -> list[str]:
    """The ``info`` keys (nested ones dotted) by which a render says it reused
    cached work: ``cached: True`` or a value of :data:`REUSED_VALUES`."""
    out = []
    for k, v in info.items():
        if isinstance(v, dict):
            out += [f"{k}.{n}" for n in reused(v)]
        elif (k == "cached" and v is True) or (isinstance(v, str) and v in REUSED_VALUES):
            out.append(k)
    return out


def flicker(refs, images, ref_errors) -> tuple[list, list]:
    """Per consecutive pair: ``||dM - dR|| / ||dR||`` and the reference's own
    relative noise on ``dR`` (None without standard errors)."""
    out, floors = [], []
    for t in range(1, len(images)):
        d_ref = refs[t].astype(np.float64) - refs[t - 1]
        out.append(rel_l2(d_ref, images[t].astype(np.float64) - images[t - 1]))
        se = ref_errors[t]
        floors.append(None if se is None or ref_errors[t - 1] is None
                      else noise_rel_l2(d_ref, np.hypot(se, ref_errors[t - 1])))
    return out, floors


def references(frames, backend: str, spp: int, medium, cache_dir=DEFAULT_CACHE_DIR) -> list:
    return [reference_image(sc, "pathtrace", backend, spp=spp, seed=1000 + i, medium=medium,
                            cache_dir=cache_dir) for i, sc in enumerate(frames)]


def render_orbit(frames, method: str, backend: str, medium, spp: int,
                 options: Optional[dict] = None) -> tuple[list, list, list]:
    """Every frame rendered in order: images, seconds (synchronised wall clock)
    and infos. The rival takes ``spp`` and a fresh seed a frame; ``options``
    go to every render of the method."""
    clock = WallClock(backend_sync(backend))
    per_frame = METHODS[method].full_transport
    warm = frame_scene(frames[0], 1, 0.0, 180.0).with_camera(width=8, height=8)
    extra = dict(options or {})
    render(warm, method, backend, medium=medium,
           **{**extra, **(dict(spp=1, seed=99) if per_frame else {})})
    forget_light_state()    # a temporal scheme would blend the warm-up's light into frame 0
    images, seconds, infos = [], [], []
    for i, sc in enumerate(frames):
        opts = {**extra, **(dict(spp=spp, seed=i) if per_frame else {})}
        res, s = clock(lambda: render(sc, method, backend, medium=medium, **opts))
        images.append(np.asarray(res.image))
        seconds.append(s)
        infos.append(res.info)
    return images, seconds, infos


def _finite(xs) -> list:
    return [float(x) for x in xs if x is not None and math.isfinite(x)]


def orbit_row(method, images, seconds, infos, refs) -> dict:
    errors = [rel_l2(r.image, im) for r, im in zip(refs, images)]
    flick, floors = flicker([r.image for r in refs], images, [r.std_error for r in refs])
    reuse = [i for i, info in enumerate(infos) if reused(info)]
    f = _finite(flick)
    return dict(
        method=method, frames=len(images), total_s=float(sum(seconds)),
        per_frame_s=float(sum(seconds) / len(seconds)), first_s=float(seconds[0]),
        steady_s=float(np.median(seconds[1:])) if len(seconds) > 1 else float(seconds[0]),
        rel_l2_mean=float(np.mean(errors)), rel_l2_max=float(np.max(errors)),
        flicker_mean=float(np.mean(f)) if f else None,
        flicker_floor_mean=(float(np.mean(_finite(floors))) if _finite(floors) else None),
        reused_frames=len(reuse), reused_at=reuse, reused_keys=sorted({k for i in reuse for k in reused(infos[i])}),
        frame_s=[float(s) for s in seconds], frame_rel_l2=[float(e) for e in errors],
        frame_flicker=[None if x is None else float(x) for x in flick])


# --- the study ---------------------------------------------------------------


class OrbitBench(Study):
    name = "orbit"
    summary = __doc__.splitlines()[0]
    default_out = "out/orbit"

    def add_arguments(self, p):
        p.add_argument("--backend", default="warp")
        p.add_argument("--scenes", default="cloud,wax_back")
        p.add_argument("--methods", default="",
                       help="comma-separated (default: every approximation on the backend)")
        p.add_argument("--frames", type=int, default=60)
        p.add_argument("--size", type=int, default=48, help="image side in pixels")
        p.add_argument("--ref-spp", type=int, default=256)
        p.add_argument("--slices", type=int, default=None,
                       help="the slicers' slices (default: the scene's)")
        p.add_argument("--light-buffer", type=int, default=None,
                       help="the light buffer's side (default: the scene's)")
        p.add_argument("--rival-spp", type=int, default=4, help="pathtrace_oidn's spp a frame")
        p.add_argument("--camera-step", type=float, default=6.0, help="degrees a frame")
        p.add_argument("--light-step", type=float, default=1.0,
                       help="degrees a frame of the moving orbit")
        p.add_argument("--option", action="append", default=[], metavar="METHOD:KEY=VALUE",
                       help="a render option of one method (repeatable), e.g. "
                            "photon_grid:refresh=0.25 (Elek's temporal scheme)")
        p.add_argument("--small", action="store_true",
                       help=f"a quick check: {SMALL['frames']} frames of {SMALL['size']}^2, "
                            f"{SMALL['ref_spp']} spp references")

    def _settings(self, args) -> dict:
        s = dict(frames=args.frames, size=args.size, ref_spp=args.ref_spp)
        s.update(SMALL if args.small else {})
        if s["frames"] < 2 or s["size"] < 1 or s["ref_spp"] < 1:
            raise ValueError("--frames: expected at least 2 (and --size, --ref-spp at least 1)")
        return s

    def devices(self, args):
        return {"backend": resolve_backend(args.backend)}

    def _methods(self, args) -> tuple[str, ...]:
        return pick_methods(args.methods, orbit_methods(resolve_backend(args.backend)))

    def cases(self, args):
        known = builtin_scenes()
        scenes = [n for n in args.scenes.split(",") if n]
        bad = [n for n in scenes if n not in known]
        if bad:
            raise ValueError(f"--scenes: no built-in scene {', '.join(bad)} "
                             f"(expected {', '.join(known)})")
        opts = parse_options(args.option)
        bad = [m for m in opts if m not in self._methods(args)]
        if bad:
            raise ValueError(f"--option: {', '.join(bad)} is not an orbit method")
        return [Case(f"{s}/{o}/{m}" + "".join(f"+{k}={v}" for k, v in opts.get(m, {}).items()),
                     dict(scene=s, orbit=o, method=m, options=opts.get(m, {})))
                for s in scenes for o in ORBITS for m in self._methods(args)]

    def run(self, case, args):
        s = self._settings(args)
        backend = resolve_backend(args.backend)
        p = case.params
        scene = load_scene(builtin_scenes()[p["scene"]]).with_camera(width=s["size"],
                                                                     height=s["size"])
        scene = scene.with_render(**{k: v for k, v in (("slices", args.slices),
                                                         ("light_buffer", args.light_buffer))
                                     if v is not None})
        medium = prepare_medium(scene)
        light_step = args.light_step if p["orbit"] == "moving" else 0.0
        frames = orbit_scenes(scene, s["frames"], args.camera_step, light_step)
        refs = references(frames, backend, s["ref_spp"], medium)
        images, seconds, infos = render_orbit(frames, p["method"], backend, medium,
                                              args.rival_spp, p.get("options"))
        row = orbit_row(p["method"], images, seconds, infos, refs)
        floor = _finite(noise_rel_l2(r.image, r.std_error) for r in refs)
        row.update(scene=p["scene"], orbit=p["orbit"], size=s["size"], ref_spp=s["ref_spp"],
                   options=p.get("options") or {},
                   camera_step=args.camera_step, light_step=light_step,
                   ref_noise_mean=float(np.mean(floor)) if floor else None)
        print(f"{case.key}: {row['total_s']:.2f} s, {1e3 * row['per_frame_s']:.1f} ms/frame, "
              f"rel_l2 {row['rel_l2_mean']:.3f}, flicker {row['flicker_mean']}, "
              f"reused {row['reused_frames']}/{row['frames']}", flush=True)
        return [row]

    def report(self, rows, args):
        """Per scene and orbit, the methods fastest first; the errors also with
        the reference's noise taken out (:func:`noise_debiased`, on the means:
        0 says "at the floor, not resolved")."""
        out = {}
        for r in sorted(rows, key=lambda r: (r["scene"], r["orbit"], r["per_frame_s"])):
            line = {k: r[k] for k in ("method", "total_s", "per_frame_s", "steady_s",
                                      "rel_l2_mean", "flicker_mean", "flicker_floor_mean",
                                      "reused_frames")}
            line.update(rel_l2_debiased=noise_debiased(r["rel_l2_mean"], r["ref_noise_mean"]),
                        flicker_debiased=noise_debiased(r["flicker_mean"],
                                                        r["flicker_floor_mean"]))
            out.setdefault(r["scene"], {}).setdefault(r["orbit"], []).append(line)
            print(f"{r['scene']:9s} {r['orbit']:6s} {r['method']:15s} "
                  f"{1e3 * r['per_frame_s']:8.1f} ms/frame  rel_l2 {r['rel_l2_mean']:.3f}  "
                  f"flicker {r['flicker_mean']:.3f} (floor {r['flicker_floor_mean']:.3f})  "
                  f"reused {r['reused_frames']}/{r['frames']}")
        return out


STUDY = OrbitBench()


if __name__ == "__main__":
    raise SystemExit(main(STUDY))
