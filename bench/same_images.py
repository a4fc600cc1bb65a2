"""Check that a change of structure left every image as it was.

``python -m bench.same_images save OUT.npz`` renders every built-in scene in
every method on numpy, torch and warp-cpu (the ground-truth methods on
warp-cpu only) at a small size and stores the images; ``compare A.npz B.npz``
prints the relative L2 (scikit-image's ``normalized_root_mse``) of each pair
and exits 1 if any exceeds ``--tol`` (default 1e-6). Run ``save`` on the
commit before a refactor and on the one after, then ``compare``.
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np

import measure  # noqa: F401  (wires the backends)
from volgi.registry import METHODS
from volgi.render import render
from volgi.scene_io import load_scene
from volgi.scenes import builtin_scenes

SIZE = 48          # pixels a side: small enough for every scene x method x backend
SLICES = 64
SPP = 4
BACKENDS = ("numpy", "torch", "warp-cpu")


def render_everything() -> dict[str, np.ndarray]:
    images = {}
    for name, path in builtin_scenes().items():
        scene = load_scene(path).with_camera(width=SIZE, height=SIZE)
        scene = scene.with_render(slices=SLICES, spp=SPP)
        for method, info in METHODS.items():
            for backend in BACKENDS:
                if backend not in info.backends:
                    continue
                t0 = time.perf_counter()
                img = render(scene, method, backend).image
                images[f"{name}/{method}/{backend}"] = np.asarray(img, np.float32)
                print(f"{name:10s} {method:20s} {backend:9s} {time.perf_counter() - t0:6.2f} s",
                      flush=True)
    return images


def compare(a: dict, b: dict, tol: float) -> int:
    from skimage.metrics import normalized_root_mse
    bad = 0
    for key in sorted(set(a) | set(b)):
        if key not in a or key not in b:
            print(f"{key}: only in {'first' if key in a else 'second'}")
            bad += 1
            continue
        x, y = a[key], b[key]
        err = 0.0 if not np.any(x) and not np.any(y) else (
            float(np.abs(x - y).max()) if not np.any(x) else normalized_root_mse(x, y))
        flag = "" if err <= tol else "  <-- differs"
        bad += bool(flag)
        print(f"{key:45s} {err:.3e}{flag}")
    print(f"{len(set(a) | set(b))} images, {bad} over {tol:g}")
    return 1 if bad else 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("save")
    s.add_argument("out")
    c = sub.add_parser("compare")
    c.add_argument("a")
    c.add_argument("b")
    c.add_argument("--tol", type=float, default=1e-6)
    args = ap.parse_args(argv)
    if args.cmd == "save":
        np.savez_compressed(args.out, **render_everything())
        return 0
    return compare(dict(np.load(args.a)), dict(np.load(args.b)), args.tol)


if __name__ == "__main__":
    sys.exit(main())
