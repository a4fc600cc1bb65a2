"""Speed and accuracy of the Warp slicer (``gpu_warp``) against the CPU reference.

Run from the repository root::

    python -m bench.gpu_slicer_bench --out DIR            # cuda:0, 256^3, 512x512, 512 slices
    python -m bench.gpu_slicer_bench --out DIR --cpu      # also Warp cpu vs NumPy at 128^3
    python -m bench.gpu_slicer_bench --out DIR --small    # smoke test on Warp's cpu device

For ``shadowed`` and ``multiple`` (8 taps) x sampler (array, texture) x buffer
precision (float32, float16), and kernel versions 1 (naive per-slice port, in a
CUDA graph) and 2 (sweeps): compile/warm-up time, then the median of
``--frames`` timed frames (CUDA events around a graph replay; wall clock on
the cpu device), and the relative L2 error against the reference image. The
reference is :mod:`cpu_reference` at the same size on ``torch-cuda`` (also the
eager Torch baseline: median of a few frames, ratio warp/torch), or NumPy on
the cpu device. Next to each time it prints the floors: bytes that must move /
3.0 TB/s, and launches x per-launch cost (1 us per graph node, assumed).
Writes ``DIR/gpu_slicer.json`` atomically and prints a table.
"""
from __future__ import annotations

import argparse
import json
import os

import numpy as np

from gpu_warp.device import init_warp
from gpu_warp.slicer import HalfAngleRenderer
from volgi.features import method_features, plan_features
from volgi.imageio import write_text_atomic
from volgi.medium import GridMedium
from volgi.registry import METHODS as METHODS_REGISTRY
from volgi.render import render
from volgi.scene import CameraSpec, LightSpec, MediumSpec, RenderSpec, Scene, VolumeSpec
from volgi.volumes import cloud

from bench.environment import run_record, warp_device_name
from bench.metrics import rel_l2
from bench.timing import CudaEventClock, WallClock, benchmark

HBM_BYTES_PER_S = 3.0e12
GRAPH_NODE_S = 1.0e-6
PY_LAUNCH_S = 33e-6


def make_scene(n_vox: int, pixels: int, slices: int, light_buffer: int, method: str):
    """The bench's cloud: ``n_vox``^3 voxels on [-1, 1]^3, ``pixels``^2 image."""
    sigma = 8.0 * cloud(n_vox)   # (z, y, x): the built-in cumulus, densities in [0, 1]
    medium = GridMedium(sigma, (-1.0, -1.0, -1.0), (1.0, 1.0, 1.0), albedo_const=(0.9, 0.9, 0.9))
    w_l = np.array([0.4, -0.8, -0.45])
    w_l /= np.linalg.norm(w_l)
    scene = Scene("bench_cloud", VolumeSpec("cloud"), MediumSpec(albedo=(0.9, 0.9, 0.9)),
                  LightSpec(direction=tuple(w_l)),
                  CameraSpec(position=(0.6, 0.4, 3.6), width=pixels, height=pixels, fov=38.0),
                  RenderSpec(method=method, slices=slices, light_buffer=light_buffer, taps=8))
    return scene, medium


def rel_l2_or_none(ref, img):
    """Relative L2 of ``img`` against ``ref`` (None without a reference)."""
    return None if ref is None else rel_l2(ref, img)


def floors(rd, n_vox, version):
    """Bytes that must move and launches of one frame."""
    spec = rd.spec
    lb = 2 if rd.precision == "float16" else 4
    vol = n_vox ** 3 * 4
    img = rd.P * 12
    n = rd.n
    light = 0
    if spec.light:
        per_slot = rd.Q * (rd.CH + (3 if spec.indirect else 0)) * lb
        light = per_slot * (n + 1) * 2 if version == 2 else per_slot * 2 * n
    eye = 0 if version == 2 else rd.P * (3 + rd.CHE) * lb * 2 * n
    launches = 2 + (1 if version == 2 else 0)
    if version == 1:
        launches += n * (2 if spec.light else 1) + 1
    elif spec.indirect:
        launches += n + 2
    byts = vol + img + light + eye
    return byts, byts / HBM_BYTES_PER_S * 1e3, launches, launches * GRAPH_NODE_S * 1e3


def time_renderer(wp, rd, scene, frames, device):
    """Median ms of ``frames`` frames (CUDA events around graph replays; wall
    clock on the cpu device), after a first render (compiles, captures the
    graph: ``compile_s``) and three untimed launches."""
    sync = lambda: wp.synchronize_device(device)  # noqa: E731
    (img, _), compile_s = WallClock(sync)(lambda: rd.render(scene))
    clock = CudaEventClock("warp", device) if wp.get_device(device).is_cuda else WallClock(sync)
    t = benchmark(rd.launch, frames, warmup=3, clock=clock)
    return img, compile_s, t.median_ms


def reference_image(scene, medium, method, backend, frames):
    """The cpu_reference image and its median eager time (s): every frame
    timed, the first included (the reference is not warmed up)."""
    t = benchmark(lambda: render(scene, method, backend, medium=medium).image, frames, warmup=0)
    return t.result, t.median_s


#: the methods timed, and which of them get the full sampler x precision sweep
METHODS = ("shadowed", "multiple", "octaves", "multiple_ec")
FULL_SWEEP = ("shadowed", "multiple")


def run_suite(wp, device, n_vox, pixels, slices, light_buffer, frames, ref_backend, ref_frames,
              versions=(1, 2), log=print, methods=METHODS):
    rows = []
    for method in methods:
        if "warp-cpu" not in METHODS_REGISTRY[method].backends:
            log(f"{method}: no Warp kernels (skipped)")
            continue
        scene, medium = make_scene(n_vox, pixels, slices, light_buffer, method)
        feats = plan_features(scene, method, medium) & method_features(method)
        ref, ref_s, ref_err = None, None, None
        try:
            ref, ref_s = reference_image(scene, medium, method, ref_backend, ref_frames)
        except Exception as e:   # e.g. no array_api_compat / torch CUDA on the machine
            ref_err = f"{type(e).__name__}: {e}"
            log(f"reference {method} on {ref_backend} failed: {ref_err}")
        for version in versions:
            for sampler in ("array", "texture"):
                for precision in ("float32", "float16"):
                    if (version == 1 or method not in FULL_SWEEP) and \
                            (sampler, precision) != ("array", "float32"):
                        continue
                    sc = scene.with_render(sampler=sampler, precision=precision)
                    rd = HalfAngleRenderer(sc, medium, method, device, feats, version=version)
                    img, comp_s, ms = time_renderer(wp, rd, sc, frames, device)
                    byts, floor_bw, launches, floor_launch = floors(rd, n_vox, version)
                    row = dict(method=method, version=version, sampler=sampler,
                               precision=precision, ms=ms, compile_s=comp_s,
                               rel_l2_vs_reference=rel_l2_or_none(ref, img),
                               reference_backend=ref_backend, reference_ms=(ref_s * 1e3
                                                                            if ref_s else None),
                               warp_over_reference=(ms / (ref_s * 1e3) if ref_s else None),
                               bytes=byts, floor_bandwidth_ms=floor_bw, launches=launches,
                               floor_launch_ms=floor_launch,
                               python_launch_ms=launches * PY_LAUNCH_S * 1e3,
                               cuda_graph=bool(rd.use_graph), reference_error=ref_err,
                               modelled=rd.modelled())
                    rows.append(row)
                    log(_fmt(row))
                    del rd
    return rows


def _fmt(r):
    e = r["rel_l2_vs_reference"]
    ratio = r["warp_over_reference"]
    return (f"{r['method']:9s} v{r['version']} {r['sampler']:7s} {r['precision']:7s} "
            f"{r['ms']:9.3f} ms  (floor bw {r['floor_bandwidth_ms']:.3f} ms, launches "
            f"{r['launches']} x 1us = {r['floor_launch_ms']:.3f} ms)  compile {r['compile_s']:.1f} s  "
            f"relL2 {'-' if e is None else f'{e:.2e}'}  "
            f"warp/ref {'-' if ratio is None else f'{ratio:.2e}'}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--small", action="store_true", help="smoke test on Warp's cpu device")
    ap.add_argument("--cpu", action="store_true", help="also Warp cpu vs NumPy at 128^3")
    ap.add_argument("--frames", type=int, default=50)
    args = ap.parse_args(argv)
    wp = init_warp()
    cuda = wp.is_cuda_available()
    if not (args.small or args.cpu or cuda):
        raise SystemExit("no CUDA device for Warp (use --small on the cpu device)")
    ref_backend = "torch-cuda" if cuda and _torch_cuda() else "numpy"
    runs = {}
    if args.small:
        runs["small_cpu"] = dict(size=dict(volume=32, pixels=32, slices=32, light_buffer=32),
                                 rows=run_suite(wp, "cpu", 32, 32, 32, 32,
                                                max(3, min(args.frames, 5)), "numpy", 1))
    elif cuda:
        runs["cuda"] = dict(size=dict(volume=256, pixels=512, slices=512, light_buffer=256),
                            rows=run_suite(wp, "cuda:0", 256, 512, 512, 256, max(args.frames, 50),
                                           ref_backend, 3))
    if args.cpu:
        runs["warp_cpu_vs_numpy"] = dict(
            size=dict(volume=128, pixels=256, slices=256, light_buffer=128),
            rows=run_suite(wp, "cpu", 128, 256, 256, 128, 3, "numpy", 1, versions=(2,)))
    devices = {"warp": warp_device_name("cuda:0" if cuda and not args.small else "cpu")}
    if ref_backend == "torch-cuda":
        import torch
        devices["torch"] = torch.cuda.get_device_name(0)
    out = dict(environment=run_record("bench.gpu_slicer_bench", argv, **devices),
               floors=dict(hbm_bytes_per_s=HBM_BYTES_PER_S, graph_node_s=GRAPH_NODE_S,
                           python_launch_s=PY_LAUNCH_S), runs=runs)
    path = write_text_atomic(os.path.join(args.out, "gpu_slicer.json"),
                             json.dumps(out, indent=2, default=str))
    print(f"wrote {path}")


def _torch_cuda() -> bool:
    """Whether Torch sees a CUDA device (the reference then runs there)."""
    try:
        import torch
    except ImportError:
        return False
    return torch.cuda.is_available()


if __name__ == "__main__":
    main()
