"""How each method's cost grows with its work: volume size, image size, build apart from frame.

``python -m bench.scale [--volumes 96,192,384,512] [--sizes 256,512,1024]
[--methods all] [--backend warp-cuda] [--spp 64] [--repeat 3] [--mitsuba]
[--slices N] [--light-buffer N] [--option METHOD:KEY=VALUE ...]
[--out DIR]`` renders the built-in ``cloud`` with its volume regenerated at
each ``--volumes`` side (``volume.resolution``) and its camera at each
``--sizes`` side, with every method of the registry that runs on the backend,
on one resident scene per volume (:class:`volgi.render.Renderer`). Per method
and size it records:

- ``build_s``: the resident scene's build (upload, majorant) plus what the
  method's first frame built for itself (its renderer, masses, coarse medium,
  gradient, texture), apart from any frame, with the resident modules loaded
  before (``first_s``, the first frame's wall time, holds its kernels' compile); ``prepare_s``: the host medium's preparation
  from the scene (the transfer functions), also apart;
- ``new_light_ms``: a frame after :meth:`~volgi.render.Renderer.forget_light`
  (for the methods that keep light between frames: the photon pass, the
  diffusion solve), median of ``--repeat``;
- ``frame_ms``: a repeat frame, the camera moved a quarter degree (under the
  same light, so a kept light is reused; a light state that follows the
  camera, ``photon_grid`` with ``--option photon_grid:eye_phase=exact``, is
  traced again);
- ``kernel_ms``: the device time of the kernels and graphs that one repeat
  frame launched (Warp's CUDA activity timing, ``wp.timing_begin``), plus the
  wall time of a library's synchronous device call that timing cannot see
  (``info["external_device_seconds"]``: OIDN's denoise in ``pathtrace_oidn``), and
  ``api_over_kernel``: ``frame_ms / kernel_ms``, the share of a frame that is
  not kernels (on the CPU device there is no activity timing: None);
- with ``--mitsuba``, Mitsuba 3's ``volpath`` (``cuda_ad_rgb`` on a GPU) on the
  same scene at the same spp and full depth: its scene load (``build_s``) and
  its render (``frame_ms``), each timed alone, against ``pathtrace``.

A study of :mod:`bench.study`: one case per volume side; rows in
``DIR/scale.json``.
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np

from gpu_warp.device import init_warp
from measure.environment import device_name
from measure.timing import WallClock, backend_sync
from volgi.registry import METHODS
from volgi.render import Renderer, resolve_backend
from volgi.scene_io import load_scene
from volgi.scenes import scene_path
from volgi.transfer_functions import prepare_medium

from .study import Case, Study, main, parse_options, pick_methods



def cloud(side: int, pixels: int, slices=None, light_buffer=None):
    """The built-in cloud at ``side``^3 voxels and ``pixels``^2, with its
    slicer settings where given (the slicer bench's 512 slices, 256^2 buffer)."""
    sc = load_scene(scene_path("cloud"))
    r = {k: v for k, v in (("slices", slices), ("light_buffer", light_buffer)) if v}
    sc = dataclasses.replace(sc, volume=dataclasses.replace(sc.volume, resolution=(side,) * 3),
                             render=dataclasses.replace(sc.render, **r))
    return sc.with_camera(width=pixels, height=pixels)


def kernel_seconds(fn, device: str):
    """``(result, seconds)``: the device time of the kernels and graphs ``fn``
    launched (None on a device Warp cannot time)."""
    wp = init_warp()
    if not str(device).startswith("cuda"):
        return fn(), None
    wp.synchronize_device(device)
    wp.timing_begin(cuda_filter=wp.TIMING_KERNEL | wp.TIMING_GRAPH)
    out = fn()
    wp.synchronize_device(device)
    results = wp.timing_end()
    return out, sum(r.elapsed for r in results) / 1e3


def _load_modules(backend: str) -> None:
    """Build a tiny resident scene first, so that no build timed below pays
    for loading (compiling) the resident modules' kernels."""
    tiny = load_scene(scene_path("sphere")).with_camera(width=4, height=4)
    rd = Renderer(tiny, backend)
    rd.state.gradient()
    rd.state.texture()


def nudged(scene, k: int):
    """The camera turned ``k`` quarter-degrees about the vertical through its
    target: each timed repeat frame is a camera move, not the same frame again."""
    a = np.radians(0.25 * k)
    cam = scene.camera
    x, y, z = np.subtract(cam.position, cam.target)
    pos = np.add(cam.target, (x * np.cos(a) + z * np.sin(a), y, -x * np.sin(a) + z * np.cos(a)))
    return dataclasses.replace(scene, camera=dataclasses.replace(cam, position=tuple(pos)))


def frame_options(method: str, args) -> dict:
    """Samples per pixel for the methods whose cost knob is ``spp`` (registry
    ``sweep``): ``--spp`` for a ground truth, ``--rival-spp`` for the others
    (the denoised rival); then the method's ``--option`` settings."""
    info = METHODS[method]
    extra = parse_options(getattr(args, "option", None)).get(method, {})
    if "spp" not in info.sweep:
        return dict(extra)
    return {"spp": args.spp if info.is_ground_truth else args.rival_spp, **extra}


def method_rows(rd: Renderer, scene, method: str, args) -> dict:
    opts = frame_options(method, args)
    clock = WallClock(backend_sync(rd.backend))
    first, first_s = clock(lambda: rd.render(method, scene=scene, **opts))
    build = rd.build_seconds + first.info.get("resident_build_seconds", 0.0)
    row = dict(method=method, options=opts, build_s=build, first_s=first_s)
    if METHODS[method].light_state:
        new = []
        for _ in range(args.repeat):
            rd.forget_light()
            new.append(clock(lambda: rd.render(method, scene=scene, **opts))[1])
        row["new_light_ms"] = 1e3 * float(np.median(new))
    frames = [clock(lambda: rd.render(method, scene=nudged(scene, k + 1), **opts))[1]
              for k in range(args.repeat)]
    row["frame_ms"] = 1e3 * float(np.median(frames))
    r, k = kernel_seconds(lambda: rd.render(method, scene=nudged(scene, -1), **opts),
                          rd.state.device)
    if k is not None:   # a library's device work (OIDN's denoise) beside Warp's kernels
        k += float(r.info.get("external_device_seconds", 0.0))
    row["kernel_ms"] = None if k is None else 1e3 * k
    row["api_over_kernel"] = None if not k else row["frame_ms"] / row["kernel_ms"]
    return row


def mitsuba_row(scene, medium, spp: int, gpu: bool) -> dict:
    """Mitsuba's volpath at full depth: scene load and render timed apart."""
    from .peers.mitsuba_peer import ResidentMitsuba
    try:
        ms = ResidentMitsuba(scene, medium, max_depth=-1,
                             variant="cuda_ad_rgb" if gpu else "scalar_rgb")
        ms.render(spp, seed=1)                          # JIT
        frames = [ms.render(spp, seed=s)[1] for s in (2, 3)]
    except Exception as exc:  # noqa: BLE001 - the peer is optional
        return dict(method="mitsuba", error=f"{type(exc).__name__}: {exc}")
    return dict(method="mitsuba", options={"spp": spp}, build_s=ms.build_seconds,
                frame_ms=1e3 * float(np.median(frames)))


class Scale(Study):
    name = "scale"
    summary = __doc__.splitlines()[0]
    default_out = "out/scale"

    def add_arguments(self, p):
        p.add_argument("--volumes", default="96,192,384,512")
        p.add_argument("--sizes", default="256,512,1024")
        p.add_argument("--methods", default="all")
        p.add_argument("--backend", default="warp-cuda")
        p.add_argument("--spp", type=int, default=64, help="the path tracer's samples per pixel")
        p.add_argument("--rival-spp", type=int, default=4,
                       help="samples per pixel of the denoised rival (default 4)")
        p.add_argument("--repeat", type=int, default=3)
        p.add_argument("--mitsuba", action="store_true")
        p.add_argument("--slices", type=int, default=None, help="render.slices (the scene's)")
        p.add_argument("--light-buffer", type=int, default=None,
                       help="render.light_buffer (the scene's)")
        p.add_argument("--option", action="append", default=[], metavar="METHOD:KEY=VALUE",
                       help="a method's render option (repeatable), e.g. "
                            "photon_grid:eye_phase=exact")

    def _methods(self, args):
        backend = resolve_backend(args.backend)
        known = tuple(m for m, i in METHODS.items() if backend in i.backends)
        return pick_methods("" if args.methods == "all" else args.methods, known)

    def cases(self, args):
        return [Case(f"cloud{int(v)}", {"side": int(v)}) for v in args.volumes.split(",")]

    def devices(self, args):
        return {"device": device_name(resolve_backend(args.backend))}

    def run(self, case, args):
        _load_modules(args.backend)
        side = case.params["side"]
        sizes = [int(s) for s in args.sizes.split(",")]
        t0 = time.perf_counter()
        medium = prepare_medium(cloud(side, sizes[0]))
        dims = dict(slices=args.slices, light_buffer=args.light_buffer)
        prepare_s = time.perf_counter() - t0
        rows = []
        for px in sizes:
            scene = cloud(side, px, **dims)
            rd = Renderer(scene, args.backend, medium=medium)
            for method in self._methods(args):
                try:
                    row = method_rows(rd, scene, method, args)
                except Exception as exc:  # noqa: BLE001 - one method's failure is its row
                    row = dict(method=method, error=f"{type(exc).__name__}: {exc}")
                rows.append(dict(volume=side, pixels=px, prepare_s=prepare_s, **row))
                print(_line(rows[-1]), flush=True)
            if args.mitsuba:
                gpu = rd.state.device.startswith("cuda")
                rows.append(dict(volume=side, pixels=px, prepare_s=prepare_s,
                                 **mitsuba_row(scene, medium, args.spp, gpu)))
                print(_line(rows[-1]), flush=True)
        return rows

    def report(self, rows, args):
        print("volume pixels method: build s | new light ms | frame ms | kernels ms | frame/kernels")
        for r in sorted(rows, key=lambda r: (r["volume"], r["pixels"], r["method"])):
            print(_line(r))


def _f(v, fmt=".1f"):
    return "-" if v is None else format(v, fmt)


def _line(r) -> str:
    if "error" in r:
        return f"{r['volume']:4d}^3 {r['pixels']:5d}^2 {r['method']:<20} {r['error']}"
    return (f"{r['volume']:4d}^3 {r['pixels']:5d}^2 {r['method']:<20} "
            f"{_f(r.get('build_s'), '.3f')} | {_f(r.get('new_light_ms'))} | "
            f"{_f(r.get('frame_ms'))} | {_f(r.get('kernel_ms'))} | "
            f"{_f(r.get('api_over_kernel'), '.2f')}")


STUDY = Scale()

if __name__ == "__main__":
    raise SystemExit(main(STUDY))
