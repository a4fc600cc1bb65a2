"""Speed and accuracy of the Warp slicer (``gpu_warp``) against the CPU reference.

Run from the repository root::

    python -m bench.gpu_slicer_bench --out DIR            # cuda:0, 256^3, 512x512, 512 slices
    python -m bench.gpu_slicer_bench --out DIR --cpu      # also Warp cpu vs NumPy at 128^3
    python -m bench.gpu_slicer_bench --out DIR --small    # smoke test on Warp's cpu device

For ``shadowed`` and ``multiple`` (8 taps) x sampler (array, texture) x buffer
precision (float32, float16), ``octaves`` and ``multiple_ec``, and kernel
versions 1 (naive per-slice port, in a CUDA graph), 2 (sweeps) and 3 (the light
pass as a scan, the indirect pass fused over ``S`` slices per launch; with an
indirect buffer also at the tile/slice variants of :data:`FUSE_VARIANTS`):
compile/warm-up time, then the median of ``--frames`` timed frames (CUDA events
around a graph replay; wall clock on the cpu device), the light pass alone
(its own graph) for versions 2 and 3, and the relative L2 error against the
reference image. The reference is :mod:`cpu_reference` at the same size on
``torch-cuda`` (also the eager Torch baseline: median of a few frames, ratio
warp/torch), or NumPy on the cpu device. Beside each time it prints the floors
(the fewest bytes that must move / the copy bandwidth; launches x the cost of
one graph node) and the ratio of the time to the larger floor. On CUDA both
rates are measured first (a device-to-device copy of 1 GiB, bytes read plus
written; a graph of empty launches); elsewhere 3.0 TB/s and 1 us are assumed.
A study of :mod:`bench.study`: one case per (run, method); writes
``DIR/gpu_slicer.json`` (and ``.csv``) through the harness's store, the
measured rates in the record's ``meta.report``, and prints a table.
"""
from __future__ import annotations

import numpy as np

from gpu_warp.device import init_warp
from gpu_warp.kernel_spec import light_model
from gpu_warp.slicer import HalfAngleRenderer
from volgi.features import method_features, plan_features
from volgi.medium import GridMedium
from volgi.registry import KNISS, light_buffer_methods
from volgi.registry import METHODS as METHODS_REGISTRY
from volgi.render import render
from volgi.scene import CameraSpec, LightSpec, MediumSpec, RenderSpec, Scene, VolumeSpec
from volgi.volumes import cloud

from measure.environment import warp_device_name
from measure.metrics import rel_l2
from measure.timing import CudaEventClock, WallClock, benchmark

from .study import Case, Study, main

wp = init_warp()

HBM_BYTES_PER_S = 3.0e12     # assumed where not measured (cpu device)
GRAPH_NODE_S = 1.0e-6
PY_LAUNCH_S = 33e-6
#: version 3 with an indirect buffer: (texels a side of a block, slices per launch)
FUSE_DEFAULT = (16, 8)
FUSE_VARIANTS = ((8, 4), (16, 4), (16, 16))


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


def floors(rd, n_vox, version, rates):
    """Bytes that must move and launches of one frame, and the floors they
    give at ``rates`` (``hbm_bytes_per_s``, ``graph_node_s``): ``(bytes, ms,
    launches, ms)``. Bytes: the volume and the image once, the light volume
    written once and read once (versions 2 and 3), the ping-pong buffers and
    the eye buffer per slice (version 1)."""
    lb = 2 if rd.precision == "float16" else 4
    vol = n_vox ** 3 * 4
    img = rd.P * 12
    n = rd.n
    light, light_launches = rd.model.light_cost(rd, version, lb)   # the light model's part
    eye = 0 if version > 1 else rd.P * (3 + rd.CHE) * lb * 2 * n
    setup = 2 + (1 if rd._pixel_phases() else 0)       # eye rays, light texels, phase table
    if version == 1:
        launches = setup + n + 3 + light_launches          # eye slices, C, T clears, composite
    else:
        launches = setup + light_launches + 1              # + the eye sweep
    byts = vol + img + light + eye
    return (byts, byts / rates["hbm_bytes_per_s"] * 1e3, launches,
            launches * rates["graph_node_s"] * 1e3)


@wp.kernel
def _empty_kernel():
    pass


def measure_rates(wp, device, log=print):
    """The two ceilings of the floors, measured on a CUDA device: copy
    bandwidth (1 GiB device to device, bytes read plus written, median of 20)
    and the cost of one graph node (a graph of 500 empty launches, median of
    20 replays over 500). Assumed values on the cpu device."""
    if not wp.get_device(device).is_cuda:
        return dict(hbm_bytes_per_s=HBM_BYTES_PER_S, graph_node_s=GRAPH_NODE_S, measured=False)
    n = 1 << 28                                           # 1 GiB of float32
    a = wp.full(n, 1.0, dtype=float, device=device)
    b = wp.empty(n, dtype=float, device=device)
    clock = CudaEventClock("warp", device)
    t_copy = benchmark(lambda: wp.copy(b, a), 20, warmup=3, clock=clock)
    del a, b
    with wp.ScopedCapture(device=device) as cap:
        for _ in range(500):
            wp.launch(_empty_kernel, dim=1, device=device)
    t_graph = benchmark(lambda: wp.capture_launch(cap.graph), 20, warmup=3, clock=clock)
    rates = dict(hbm_bytes_per_s=2 * 4 * n / t_copy.median_s,
                 graph_node_s=t_graph.median_s / 500, measured=True)
    log(f"measured: copy {rates['hbm_bytes_per_s'] / 1e12:.2f} TB/s (read + write), "
        f"graph node {rates['graph_node_s'] * 1e6:.2f} us")
    return rates


def time_light_pass(wp, rd, frames, device):
    """Median ms of the light pass alone (versions 2 and 3, after a frame):
    its launches captured as their own graph on CUDA, called on the cpu device."""
    if rd.light_pass is None or not rd.spec.light:
        return None
    sync = lambda: wp.synchronize_device(device)  # noqa: E731
    if wp.get_device(device).is_cuda:
        with wp.ScopedCapture(device=device) as cap:
            rd.light_pass.launch()
        fn, clock = (lambda: wp.capture_launch(cap.graph)), CudaEventClock("warp", device)
    else:
        fn, clock = rd.light_pass.launch, WallClock(sync)
    return benchmark(fn, frames, warmup=2, clock=clock).median_ms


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
METHODS = light_buffer_methods()
FULL_SWEEP = light_buffer_methods(KNISS)          # the models without coefficients
#: the methods whose indirect buffer is swept slice by slice (version 3 fuses it)
INDIRECT = tuple(m for m in METHODS
                 if METHODS_REGISTRY[m].indirect and not light_model(m).solved_whole)


def configs(method, versions):
    """``(version, sampler, precision, fuse)`` of every row of ``method``:
    version 1 and the fast models at array/float32 only; version 3 with an
    indirect buffer also at the fuse variants (array/float32)."""
    for version in versions:
        for sampler in ("array", "texture"):
            for precision in ("float32", "float16"):
                if (version == 1 or method not in FULL_SWEEP) and \
                        (sampler, precision) != ("array", "float32"):
                    continue
                yield version, sampler, precision, FUSE_DEFAULT
        if version == 3 and method in INDIRECT:
            for fuse in FUSE_VARIANTS:
                yield version, "array", "float32", fuse


def run_suite(wp, device, n_vox, pixels, slices, light_buffer, frames, ref_backend, ref_frames,
              versions=(1, 2, 3), log=print, methods=METHODS, rates=None, scan_chunk=None):
    """``scan_chunk``: slices per chunk of version 3's scans (None: fill the
    card on CUDA, one chunk on the cpu device)."""
    rates = rates or measure_rates(wp, device, log)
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
        for version, sampler, precision, fuse in configs(method, versions):
            sc = scene.with_render(sampler=sampler, precision=precision)
            rd = HalfAngleRenderer(sc, medium, method, device, feats, version=version, fuse=fuse,
                                   scan_chunk=scan_chunk)
            img, comp_s, ms = time_renderer(wp, rd, sc, frames, device)
            light_ms = time_light_pass(wp, rd, frames, device)
            byts, floor_bw, launches, floor_launch = floors(rd, n_vox, version, rates)
            lp = rd.light_pass
            fused = lp is not None and lp.fused is not None and lp.fused_ok
            row = dict(method=method, version=version, sampler=sampler, precision=precision,
                       fuse=list(fuse) if fused else None,
                       halo=lp.fused.halo if fused else None,
                       scan_chunk=lp.scan.chunk if lp is not None and lp.scan else None,
                       ms=ms, light_ms=light_ms, compile_s=comp_s,
                       rel_l2_vs_reference=rel_l2_or_none(ref, img),
                       reference_backend=ref_backend,
                       reference_ms=(ref_s * 1e3 if ref_s else None),
                       warp_over_reference=(ms / (ref_s * 1e3) if ref_s else None),
                       bytes=byts, floor_bandwidth_ms=floor_bw, launches=launches,
                       floor_launch_ms=floor_launch,
                       over_floor=ms / max(floor_bw, floor_launch),
                       python_launch_ms=launches * PY_LAUNCH_S * 1e3,
                       cuda_graph=bool(rd.use_graph), reference_error=ref_err,
                       modelled=rd.modelled())
            rows.append(row)
            log(_fmt(row, rates))
            del rd
    return rows


def _fmt(r, rates):
    e = r["rel_l2_vs_reference"]
    ratio = r["warp_over_reference"]
    light = "-" if r["light_ms"] is None else f"{r['light_ms']:.3f}"
    fuse = "" if r["fuse"] is None else f" T{r['fuse'][0]}S{r['fuse'][1]}"
    return (f"{r['method']:11s} v{r['version']}{fuse:8s} {r['sampler']:7s} {r['precision']:7s} "
            f"{r['ms']:9.3f} ms (light {light} ms)  floors: bw {r['floor_bandwidth_ms']:.3f} ms, "
            f"{r['launches']} launches x {rates['graph_node_s'] * 1e6:.2f} us = "
            f"{r['floor_launch_ms']:.3f} ms; x{r['over_floor']:.1f} the floor  "
            f"compile {r['compile_s']:.1f} s  relL2 {'-' if e is None else f'{e:.2e}'}  "
            f"warp/ref {'-' if ratio is None else f'{ratio:.2e}'}")


#: the runs a flag selects: device, (volume, pixels, slices, light buffer), frames,
#: reference frames, kernel versions (None: --versions)
RUNS = {"small_cpu": ("cpu", (32, 32, 32, 32), 5, 1, None),
        "cuda": ("cuda:0", (256, 512, 512, 256), 50, 3, None),
        "warp_cpu_vs_numpy": ("cpu", (128, 256, 256, 128), 3, 1, (2, 3))}


class GpuSlicer(Study):
    name = "gpu_slicer"
    summary = __doc__.splitlines()[0]

    def __init__(self):
        self.rates = {}

    def add_arguments(self, p):
        p.add_argument("--small", action="store_true", help="smoke test on Warp's cpu device")
        p.add_argument("--cpu", action="store_true", help="also Warp cpu vs NumPy at 128^3")
        p.add_argument("--frames", type=int, default=50)
        p.add_argument("--versions", default="1,2,3", help="kernel versions to time, e.g. 2,3")
        p.add_argument("--methods", default=",".join(METHODS), help="methods, comma-separated")
        p.add_argument("--scan-chunk", type=int, default=None,
                       help="slices per chunk of version 3's scans (default: fill the card on "
                            "CUDA, one chunk on the cpu device)")

    def _runs(self, args):
        cuda = init_warp().is_cuda_available()
        if not (args.small or args.cpu or cuda):
            raise ValueError("no CUDA device for Warp (use --small on the cpu device)")
        runs = ["small_cpu"] if args.small else (["cuda"] if cuda else [])
        return runs + (["warp_cpu_vs_numpy"] if args.cpu else [])

    def cases(self, args):
        return [Case(f"{run}/{m}", {"run": run, "method": m})
                for run in self._runs(args) for m in args.methods.split(",") if m]

    def devices(self, args):
        cuda = init_warp().is_cuda_available() and not args.small
        devices = {"warp": warp_device_name("cuda:0" if cuda else "cpu")}
        if cuda and _torch_cuda():
            import torch
            devices["torch"] = torch.cuda.get_device_name(0)
        return devices

    def run(self, case, args):
        run = case.params["run"]
        device, (vol, px, sl, lb), frames, ref_frames, versions = RUNS[run]
        if run == "small_cpu":
            frames = max(3, min(args.frames, 5))
        elif run == "cuda":
            frames = max(args.frames, 50)
        ref_backend = "torch-cuda" if device != "cpu" and _torch_cuda() else "numpy"
        if device not in self.rates:
            self.rates[device] = measure_rates(wp, device)
        versions = versions or tuple(int(v) for v in args.versions.split(","))
        rows = run_suite(wp, device, vol, px, sl, lb, frames, ref_backend, ref_frames, versions,
                         methods=(case.params["method"],), rates=self.rates[device],
                         scan_chunk=args.scan_chunk)
        size = dict(volume=vol, pixels=px, slices=sl, light_buffer=lb)
        return [dict(run=run, size=size, **r) for r in rows]

    def report(self, rows, args):
        if not self.rates:        # nothing ran now: the record keeps the earlier rates
            return None
        return {"floors": dict(rates=self.rates, assumed_hbm_bytes_per_s=HBM_BYTES_PER_S,
                               assumed_graph_node_s=GRAPH_NODE_S, python_launch_s=PY_LAUNCH_S)}


def _torch_cuda() -> bool:
    """Whether Torch sees a CUDA device (the reference then runs there)."""
    try:
        import torch
    except ImportError:
        return False
    return torch.cuda.is_available()


STUDY = GpuSlicer()

if __name__ == "__main__":
    raise SystemExit(main(STUDY))
