"""Where a frame's host time goes: each method's repeat frames under cProfile.

``python -m bench.host_profile [--volume 256] [--size 512] [--slices 512]
[--light-buffer 256] [--methods all] [--backend warp-cuda] [--frames 20]
[--top 12] [--out DIR]`` renders the built-in ``cloud`` (as :mod:`bench.scale`
makes it) on one resident scene, and per method times ``--frames`` repeat
frames (the camera moved a quarter degree each) twice: by the wall clock, and
under :mod:`cProfile`, whose functions of this project (``volgi``,
``gpu_warp``, ``cpu_reference``) and of Warp's launch path are kept by their
own time. A frame whose wall time is several times its kernels' time
(:mod:`bench.scale`'s ``api_over_kernel``) is then read here: which host code
the difference is. A study of :mod:`bench.study`: one case per method; rows in
``DIR/host_profile.json``.
"""
from __future__ import annotations

import cProfile
import pstats
import time

from measure.environment import device_name
from measure.timing import backend_sync
from volgi.registry import METHODS
from volgi.render import Renderer, resolve_backend
from volgi.transfer_functions import prepare_medium

from .scale import cloud, frame_options, nudged
from .study import Case, Study, main, pick_methods

#: path fragments of the functions kept in a row
KEPT = ("volgi/", "gpu_warp/", "cpu_reference/", "warp/_src/context.py", "warp/_src/types.py")


def top_functions(prof: cProfile.Profile, frames: int, top: int, by: int = 2,
                  kept=KEPT) -> list:
    """The ``top`` kept functions by own time (``by`` 2) or cumulative time
    (3): ``[name, calls per frame, own ms per frame, cumulative ms per frame]``."""
    stats = pstats.Stats(prof).stats
    rows = [(f"{path.split('site-packages/')[-1].split('/main/')[-1]}:{line}({fn})",
             nc / frames, 1e3 * tt / frames, 1e3 * ct / frames)
            for (path, line, fn), (_, nc, tt, ct, _) in stats.items()
            if any(k in path for k in kept)]
    return [list(r) for r in sorted(rows, key=lambda r: -r[by])[:top]]


class HostProfile(Study):
    name = "host_profile"
    summary = __doc__.splitlines()[0]
    default_out = "out/host_profile"

    def add_arguments(self, p):
        p.add_argument("--volume", type=int, default=256)
        p.add_argument("--size", type=int, default=512)
        p.add_argument("--slices", type=int, default=512)
        p.add_argument("--light-buffer", type=int, default=256)
        p.add_argument("--methods", default="all")
        p.add_argument("--backend", default="warp-cuda")
        p.add_argument("--frames", type=int, default=20)
        p.add_argument("--top", type=int, default=12)
        p.add_argument("--spp", type=int, default=64)
        p.add_argument("--rival-spp", type=int, default=4)

    def cases(self, args):
        backend = resolve_backend(args.backend)
        known = tuple(m for m, i in METHODS.items() if backend in i.backends)
        asked = pick_methods("" if args.methods == "all" else args.methods, known)
        return [Case(m, {"method": m}) for m in asked]

    def devices(self, args):
        return {"device": device_name(resolve_backend(args.backend))}

    def run(self, case, args):
        scene = cloud(args.volume, args.size, args.slices, args.light_buffer)
        rd = self._renderer(scene, args)
        method, opts = case.params["method"], frame_options(case.params["method"], args)
        sync = backend_sync(rd.backend) or (lambda: None)
        frame = lambda k: (rd.render(method, scene=nudged(scene, k), **opts), sync())  # noqa
        frame(0)
        t0 = time.perf_counter()
        for k in range(args.frames):
            frame(k + 1)
        wall = (time.perf_counter() - t0) / args.frames
        prof = cProfile.Profile()
        prof.enable()
        for k in range(args.frames):
            frame(k + 1)
        prof.disable()
        top = top_functions(prof, args.frames, args.top)
        ours = top_functions(prof, args.frames, args.top, by=3, kept=KEPT[:3])
        print(f"{method}: {1e3 * wall:.2f} ms a frame; by own time, then ours by cumulative")
        for name, calls, own, cum in top + ours:
            print(f"   {own:7.3f} own {cum:7.3f} cum ms  x{calls:g}  {name}")
        return [dict(method=method, volume=args.volume, pixels=args.size, slices=args.slices,
                     light_buffer=args.light_buffer, frame_ms=1e3 * wall, top=top,
                     ours=ours)]

    def _renderer(self, scene, args):
        key = (args.volume, args.size, args.slices, args.light_buffer, args.backend)
        if getattr(self, "_key", None) != key:
            self._rd = Renderer(scene, args.backend, medium=prepare_medium(scene))
            self._key = key
        return self._rd

    def report(self, rows, args):
        for r in rows:
            print(f"{r['method']:20s} {r['frame_ms']:8.2f} ms")


STUDY = HostProfile()

if __name__ == "__main__":
    raise SystemExit(main(STUDY))
