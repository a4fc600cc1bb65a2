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
import argparse
import json
import os
import platform
import sys
import time

import numpy as np

HBM_BYTES_PER_S = 3.0e12
GRAPH_NODE_S = 1.0e-6
PY_LAUNCH_S = 33e-6


def cloud_volume(n: int, seed: int = 0) -> np.ndarray:
    """A cloud-like ``(z, y, x)`` density in [0, ~1.5]: a soft ellipsoid times
    smoothed multi-octave noise (procedural NumPy, a few seconds at 256^3)."""
    rng = np.random.default_rng(seed)
    c = ((np.arange(n, dtype=np.float32) + 0.5) / n * 2.0 - 1.0)
    z, y, x = c[:, None, None], c[None, :, None], c[None, None, :]
    r = np.sqrt(x * x + (1.4 * y) ** 2 + z * z)
    base = np.clip(1.0 - r / 0.85, 0.0, 1.0)                      # (z, y, x) by broadcasting
    noise = np.zeros((n, n, n), np.float32)
    for octave, amp in ((8, 0.6), (16, 0.3), (32, 0.15)):
        m = min(octave, n)
        lo = rng.random((m, m, m)).astype(np.float32)
        rep = -(-n // m)
        up = np.repeat(np.repeat(np.repeat(lo, rep, 0), rep, 1), rep, 2)[:n, :n, :n]
        for ax in range(3):                                      # box blur: smooth the blocks
            up = (np.roll(up, rep // 2, ax) + up + np.roll(up, -(rep // 2), ax)) / 3.0
        noise += amp * up
    return (base * (0.3 + noise)).astype(np.float32)


def make_scene(n_vox: int, pixels: int, slices: int, light_buffer: int, method: str):
    from volgi.medium import GridMedium
    from volgi.scene import CameraSpec, LightSpec, MediumSpec, RenderSpec, Scene, VolumeSpec
    sigma = 8.0 * cloud_volume(n_vox)
    medium = GridMedium(sigma, (-1.0, -1.0, -1.0), (1.0, 1.0, 1.0), albedo_const=(0.9, 0.9, 0.9))
    w_l = np.array([0.4, -0.8, -0.45])
    w_l /= np.linalg.norm(w_l)
    scene = Scene("bench_cloud", VolumeSpec("cloud"), MediumSpec(albedo=(0.9, 0.9, 0.9)),
                  LightSpec(direction=tuple(w_l)),
                  CameraSpec(position=(0.6, 0.4, 3.6), width=pixels, height=pixels, fov=38.0),
                  RenderSpec(method=method, slices=slices, light_buffer=light_buffer, taps=8))
    return scene, medium


def rel_l2(img, ref):
    if ref is None:
        return None
    return float(np.linalg.norm((img - ref).ravel()) / max(np.linalg.norm(ref.ravel()), 1e-30))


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
    """Median ms of ``frames`` frames (CUDA events around graph replays)."""
    cuda = wp.get_device(device).is_cuda
    t0 = time.perf_counter()
    img, _ = rd.render(scene)                       # compiles, captures the graph
    wp.synchronize_device(device)
    compile_s = time.perf_counter() - t0
    for _ in range(3):
        rd.launch()
    wp.synchronize_device(device)
    ms = []
    for _ in range(frames):
        if cuda:
            e0 = wp.Event(device, enable_timing=True)
            e1 = wp.Event(device, enable_timing=True)
            wp.record_event(e0)
            rd.launch()
            wp.record_event(e1)
            wp.synchronize_event(e1)
            ms.append(wp.get_event_elapsed_time(e0, e1))
        else:
            t = time.perf_counter()
            rd.launch()
            wp.synchronize_device(device)
            ms.append((time.perf_counter() - t) * 1e3)
    return img, compile_s, float(np.median(ms))


def reference_image(scene, medium, method, backend, frames):
    """The cpu_reference image and its median eager time (s)."""
    from volgi.render import render
    times, img = [], None
    for _ in range(frames):
        t = time.perf_counter()
        img = render(scene, method, backend, medium=medium).image
        times.append(time.perf_counter() - t)
    return img, float(np.median(times))


def run_suite(wp, device, n_vox, pixels, slices, light_buffer, frames, ref_backend, ref_frames,
              versions=(1, 2), log=print):
    from gpu_warp.slicer import HalfAngleRenderer
    from volgi.features import method_features, plan_features
    rows = []
    for method in ("shadowed", "multiple"):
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
                    if version == 1 and (sampler, precision) != ("array", "float32"):
                        continue
                    sc = scene.with_render(sampler=sampler, precision=precision)
                    rd = HalfAngleRenderer(sc, medium, method, device, feats, version=version)
                    img, comp_s, ms = time_renderer(wp, rd, sc, frames, device)
                    byts, floor_bw, launches, floor_launch = floors(rd, n_vox, version)
                    row = dict(method=method, version=version, sampler=sampler,
                               precision=precision, ms=ms, compile_s=comp_s,
                               rel_l2_vs_reference=rel_l2(img, ref),
                               reference_backend=ref_backend, reference_ms=(ref_s * 1e3
                                                                            if ref_s else None),
                               warp_over_reference=(ms / (ref_s * 1e3) if ref_s else None),
                               bytes=byts, floor_bandwidth_ms=floor_bw, launches=launches,
                               floor_launch_ms=floor_launch,
                               python_launch_ms=launches * PY_LAUNCH_S * 1e3,
                               cuda_graph=bool(rd.use_graph), reference_error=ref_err,
                               modelled=__import__("gpu_warp.slicer", fromlist=["modelled"]).modelled(rd.spec))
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
    from gpu_warp.device import init_warp
    wp = init_warp()
    out = dict(command=" ".join([sys.executable, "-m", "bench.gpu_slicer_bench"] + (argv or sys.argv[1:])),
               python=platform.python_version(), numpy=np.__version__, warp=wp.config.version,
               floors=dict(hbm_bytes_per_s=HBM_BYTES_PER_S, graph_node_s=GRAPH_NODE_S,
                           python_launch_s=PY_LAUNCH_S), runs={})
    try:
        import torch
        out["torch"] = torch.__version__
        if torch.cuda.is_available():
            out["torch_device"] = torch.cuda.get_device_name(0)
    except ImportError:
        torch = None
    if args.small:
        dev = "cpu"
        out["device"] = wp.get_device(dev).name
        out["runs"]["small_cpu"] = dict(size=dict(volume=32, pixels=32, slices=32, light_buffer=32),
                                        rows=run_suite(wp, dev, 32, 32, 32, 32, max(3, min(args.frames, 5)),
                                                       "numpy", 1))
    elif not wp.is_cuda_available() and args.cpu:
        out["device"] = wp.get_device("cpu").name
    else:
        if not wp.is_cuda_available():
            raise SystemExit("no CUDA device for Warp (use --small on the cpu device)")
        dev = "cuda:0"
        out["device"] = wp.get_device(dev).name
        ref_backend = "torch-cuda" if (torch is not None and torch.cuda.is_available()) else "numpy"
        out["runs"]["cuda"] = dict(size=dict(volume=256, pixels=512, slices=512, light_buffer=256),
                                   rows=run_suite(wp, dev, 256, 512, 512, 256, max(args.frames, 50),
                                                  ref_backend, 3))
    if args.cpu:
        out["runs"]["warp_cpu_vs_numpy"] = dict(
            size=dict(volume=128, pixels=256, slices=256, light_buffer=128),
            rows=run_suite(wp, "cpu", 128, 256, 256, 128, 3, "numpy", 1, versions=(2,)))
    from volgi.imageio import write_text_atomic
    path = write_text_atomic(os.path.join(args.out, "gpu_slicer.json"),
                             json.dumps(out, indent=2, default=str))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
