"""The baseline a user would otherwise write: half-angle slicing in plain PyTorch.

Run from the repository root::

    python -m bench.torch_baseline --out DIR            # cuda:0, 256^3, 512x512, 512 slices
    python -m bench.torch_baseline --out DIR --small    # cpu, 32^3, 64x64, 32 slices, no graph

The same scene as :mod:`bench.gpu_slicer_bench` (its ``make_scene``, on
the built-in cloud of :func:`volgi.volumes.cloud`). Per slice ``i`` (``docs/ALGORITHM.md`` section 3), everything
float32 on the device with no host synchronisation inside the loop:

1. eye pass: per pixel ray-plane intersection ``t``, points -> normalised grid
   coordinates -> ``grid_sample`` of the ``(1, 1, D, H, W)`` volume
   (``align_corners=False``, border padding times an inside-the-box mask: the
   cell-centred, zero-outside convention of ``cpu_reference.sampling``); the
   points projected into the light buffer -> 2-D ``grid_sample``; shade
   ``albedo * E * (phase * L_direct + L_ind / (4 pi))``; composite (under or
   over, per ``calc_vectors``);
2. light pass: ``grid_sample`` of the volume at the light texels' points on
   slice ``i``, ``D *= exp(-sigma ds_light)``; for ``multiple`` also
   ``I = blur(I) * (1 - alpha_ind)`` with the 8 Vogel taps (rotated by the
   golden angle per slice) of radius ``ds_light tan(cone)`` as one batched
   ``grid_sample`` of the 2-D buffer, ``alpha_ind`` from ``(1 - albedo) sigma_t``.

Timing: warm-up, then the median of frames between ``torch.cuda.Event`` s,
(a) eager and (b) the whole slice loop captured in one ``torch.cuda.CUDAGraph``.
The image is compared (relative L2) with ``volgi.render.render(scene, method,
"torch-cuda")``, the project's reference, to show it is the same algorithm.
A study of :mod:`bench.study`: one case per method; prints a table and
writes ``DIR/torch_baseline.json`` (and ``.csv``) through the harness's store.
"""
from __future__ import annotations

import math
import time

import numpy as np

from cpu_reference.geometry import light_texel_rays
from cpu_reference.phase import phase_eval
from volgi.camera import camera_frame, camera_rays
from volgi.features import method_features, plan_features
from volgi.frame import calc_vectors, light_frame, slice_planes, tap_pattern
from volgi.registry import KNISS, METHODS, light_buffer_methods
from volgi.render import render

from measure.metrics import rel_l2
from measure.timing import CudaEventClock, WallClock, benchmark

from .gpu_slicer_bench import make_scene  # the same scene
from .study import Case, Study, main

INV_4PI = 1.0 / (4.0 * math.pi)
GOLDEN_ANGLE = math.pi * (3.0 - math.sqrt(5.0))


# ---------------------------------------------------------------------------
# per-frame constants (float64 NumPy, as the reference computes them)


def eye_constants(cam, h, bmin, size, dh) -> dict:
    """Eye rays: ``t_i = (s_i - o.h) / (d.h)``; normalised grid coordinates
    ``g0 + t gd`` (affine in ``t``) and the eye step ``ds_eye`` per pixel."""
    o, d = camera_rays(cam)
    o, d = o.reshape(-1, 3), d.reshape(-1, 3)                       # (P, 3)
    oh, dhp = o @ h, d @ h
    dhp = np.where(np.abs(dhp) < 1e-12, 1e-12, dhp)
    return dict(o=o, d=d, oh=oh, inv_dh=1.0 / dhp,
                g0=(o - bmin) / size * 2.0 - 1.0,                     # x, y, z in [-1, 1]
                gd=d / size * 2.0, ds_eye=dh / np.abs(dhp))


def light_constants(lf, h, w_l, o, d, bmin, size, dh) -> dict:
    """The light buffer seen from the eye rays (``l0 + t ld``, texel (a, b)
    centred at tu = a: normalised x = (tu + 0.5) / R * 2 - 1) and the light
    texel rays crossing ``dot(h, x) = s`` (``x = p0 + s w_l / (h.w_l)``)."""
    l0 = np.stack([(o @ lf.lu - lf.u_min) / lf.du / lf.res_u * 2.0 - 1.0,
                   (o @ lf.lv - lf.v_min) / lf.dv / lf.res_v * 2.0 - 1.0], axis=1)
    ld = np.stack([(d @ lf.lu) / lf.du / lf.res_u * 2.0,
                   (d @ lf.lv) / lf.dv / lf.res_v * 2.0], axis=1)
    u, v = light_texel_rays(lf)
    u, v = u.reshape(-1), v.reshape(-1)                              # (Q,)
    hw = float(h @ w_l)
    tau0 = -(u * float(h @ lf.lu) + v * float(h @ lf.lv)) / hw
    p0 = u[:, None] * lf.lu + v[:, None] * lf.lv + tau0[:, None] * lf.w_l
    a_idx = (np.arange(lf.res_u) + 0.5) / lf.res_u * 2.0 - 1.0
    b_idx = (np.arange(lf.res_v) + 0.5) / lf.res_v * 2.0 - 1.0
    return dict(l0=l0, ld=ld, tg0=(p0 - bmin) / size * 2.0 - 1.0,    # (Q, 3)
                tgs=(w_l / hw) / size * 2.0,                          # (3,)
                ds_light=dh / max(hw, 1e-12),
                tex_uv=np.stack(np.broadcast_arrays(a_idx[None, :], b_idx[:, None]),
                                axis=-1))                             # (R, R, 2)


def blur_taps(rd, lf, method: str, n: int, ds_light: float) -> np.ndarray:
    """``(N, K, 2)`` normalised tap offsets per slice: the Vogel disk of radius
    ``ds_light tan(cone)``, rotated by the golden angle per slice (``rotated``
    jitter); one zero tap without indirect light."""
    if method != "multiple":
        return np.zeros((n, 1, 2))
    if rd.blur != "propagate" or rd.jitter not in ("rotated", "fixed"):
        raise SystemExit("torch baseline: only blur=propagate, jitter rotated/fixed")
    pat = tap_pattern(rd.taps)                                       # (K, 2)
    r_tex = ds_light * math.tan(math.radians(rd.cone_angle)) / min(lf.du, lf.dv)
    rot = ((np.arange(n) * GOLDEN_ANGLE) % (2.0 * math.pi) if rd.jitter == "rotated"
           else np.zeros(n))
    c, sn = np.cos(rot)[:, None], np.sin(rot)[:, None]
    off_u = r_tex * (pat[None, :, 0] * c - pat[None, :, 1] * sn)     # (N, K) texels
    off_v = r_tex * (pat[None, :, 0] * sn + pat[None, :, 1] * c)
    return np.stack([off_u / lf.res_u * 2.0, off_v / lf.res_v * 2.0], axis=-1)


def pixel_phase(spec, d, w_l) -> np.ndarray:
    """Phase per pixel: the isotropic constant or evaluated once (HG etc.)."""
    if spec.is_isotropic:
        return np.full(len(d), INV_4PI)
    return phase_eval(spec, np.clip(-(d @ w_l), -1.0, 1.0))


def frame_constants(scene, medium, method, torch, device):
    """Geometry of one frame, uploaded as float32 device tensors."""
    cam = scene.camera
    w_l = np.asarray(scene.light.direction, np.float64)
    w_l = w_l / np.linalg.norm(w_l)
    vec = calc_vectors(camera_frame(cam).forward, w_l)
    h = vec.h
    bmin = np.asarray(medium.box_min, np.float64)
    size = np.asarray(medium.box_max, np.float64) - bmin
    s, dh = slice_planes(h, medium.box_min, medium.box_max, scene.render.slices)
    eye = eye_constants(cam, h, bmin, size, dh)
    lf = light_frame(w_l, medium.box_min, medium.box_max, scene.render.light_buffer)
    light = light_constants(lf, h, w_l, eye["o"], eye["d"], bmin, size, dh)
    taps = blur_taps(scene.render, lf, method, len(s), light["ds_light"])
    phase = pixel_phase(scene.medium.phase, eye["d"], w_l)
    albedo = np.asarray(medium.albedo_const, np.float64)
    ch_ind = 1 if len(set(albedo.tolist())) == 1 else 3              # RGB only when it differs

    def T(x):
        return torch.as_tensor(np.ascontiguousarray(x), dtype=torch.float32, device=device)

    return dict(
        front=vec.front_to_back, n=len(s), H=cam.height, W=cam.width, R=lf.res_u,
        K=taps.shape[1], ch_ind=ch_ind, s=T(s),
        **{k: T(eye[k]) for k in ("oh", "inv_dh", "g0", "gd", "ds_eye")},
        **{k: T(light[k]) for k in ("l0", "ld", "tg0", "tgs", "tex_uv")},
        ds_light=float(light["ds_light"]), taps=T(taps), phase=T(phase),
        albedo=T(albedo), albedo_ind=T(albedo[:ch_ind]), E=T(np.asarray(scene.light.irradiance)),
        background=T(np.asarray(scene.render.background)),
        sigma=torch.as_tensor(medium.sigma_t, dtype=torch.float32, device=device)[None, None],
    )


def check_scene(scene, medium, method):
    """The baseline models what the bench scene needs and no more."""
    f = plan_features(scene, method, medium) & method_features(method)
    unsupported = [k for k in ("chromatic", "emission", "heterogeneous_albedo", "surfaces",
                               "ambient") if getattr(f, k)]
    if unsupported or len(set(medium.extinction)) > 1:
        raise SystemExit(f"torch baseline: scene needs {unsupported or 'chromatic extinction'}")


# ---------------------------------------------------------------------------
# the frame


def render_frame(torch, F, method):
    """One frame: ``(H*W, 3)`` linear radiance. Pure tensor ops, no host syncs."""
    gs = torch.nn.functional.grid_sample
    P, R = F["H"] * F["W"], F["R"]
    dev = F["oh"].device
    vol = F["sigma"]
    multiple = METHODS[method].indirect                 # Kniss's indirect buffer
    C = torch.zeros(P, 3, device=dev)
    Tr = torch.ones(P, 1, device=dev)
    D = torch.ones(1, 1, R, R, device=dev)                            # direct, units of E
    I = torch.ones(1, F["ch_ind"], R, R, device=dev) if multiple else None
    base = F["albedo"] * F["E"]                                       # (3,)
    phase = F["phase"][:, None]                                       # (P, 1)
    K = F["K"]

    def sample_volume(g):                                             # g (M, 3) normalised
        val = gs(vol, g.view(1, 1, 1, -1, 3), mode="bilinear", padding_mode="border",
                 align_corners=False).view(-1)
        inside = (g.abs() <= 1.0).all(dim=1)
        return val * inside                                           # zero outside the box

    for i in range(F["n"]):
        s_i = F["s"][i]                                               # 0-d device tensor
        # (1) eye pass
        t = (s_i - F["oh"]) * F["inv_dh"]                             # (P,)
        g = F["g0"] + t[:, None] * F["gd"]
        sigma = sample_volume(g)
        alpha = (-torch.expm1(-sigma * F["ds_eye"]))[:, None]         # (P, 1)
        tl = (F["l0"] + t[:, None] * F["ld"]).view(1, 1, P, 2)
        L_d = gs(D, tl, mode="bilinear", padding_mode="border",
                 align_corners=False).view(1, P).t()                  # (P, 1)
        s_vol = phase * L_d
        if multiple:
            L_i = gs(I, tl, mode="bilinear", padding_mode="border",
                     align_corners=False).view(F["ch_ind"], P).t()    # (P, 1|3)
            s_vol = s_vol + INV_4PI * L_i
        c = alpha * (base * s_vol)                                    # premultiplied (P, 3)
        if F["front"]:
            C = C + Tr * c                                            # under
        else:
            C = c + (1.0 - alpha) * C                                 # over
        Tr = Tr * (1.0 - alpha)
        # (2) light pass
        gt = F["tg0"] + s_i * F["tgs"]                                # (Q, 3)
        sig_l = sample_volume(gt).view(1, 1, R, R)
        D = D * torch.exp(-sig_l * F["ds_light"])
        if multiple:
            grid = (F["tex_uv"][None] + F["taps"][i][:, None, None, :]).view(1, K * R, R, 2)
            blurred = gs(I, grid, mode="bilinear", padding_mode="border",
                         align_corners=False).view(1, F["ch_ind"], K, R, R).mean(dim=2)
            a_ind = -torch.expm1(-sig_l * (1.0 - F["albedo_ind"]).view(1, -1, 1, 1)
                                 * F["ds_light"])
            inside = (gt.abs() <= 1.0).all(dim=1).view(1, 1, R, R)   # ray inside the box
            I = torch.where(inside, blurred * (1.0 - a_ind), I)
    return C + Tr * F["background"]


# ---------------------------------------------------------------------------
# timing (measure.timing: CUDA events on the GPU, wall clock on the CPU)


def frame_clock(cuda: bool):
    return CudaEventClock("torch") if cuda else WallClock()


def capture_graph(torch, F, method):
    """Capture the whole slice loop; returns (graph, static output)."""
    s = torch.cuda.Stream()
    s.wait_stream(torch.cuda.current_stream())
    with torch.cuda.stream(s):                       # warm up on a side stream (as documented)
        for _ in range(2):
            render_frame(torch, F, method)
    torch.cuda.current_stream().wait_stream(s)
    torch.cuda.synchronize()
    g = torch.cuda.CUDAGraph()
    with torch.cuda.graph(g):
        out = render_frame(torch, F, method)
    torch.cuda.synchronize()
    return g, out


def time_frames(torch, F, method, frames_eager, frames_graph, use_graph, cuda) -> dict:
    """The first frame (``first_frame_s``), two more warm-ups, then the eager
    frames; with ``use_graph`` the captured slice loop's replays (three
    warm-ups, then ``frames_graph``). Also the eager image and the graph
    image's relative L2 against it."""
    H, W = F["H"], F["W"]

    def fn():
        return render_frame(torch, F, method)

    with torch.no_grad():
        eager = benchmark(fn, frames_eager, warmup=3, clock=frame_clock(cuda))
        img = fn().reshape(H, W, 3).cpu().numpy()
        out = dict(image=img, first_frame_s=eager.first_s, eager_ms=eager.median_ms,
                   eager_frames_ms=eager.times_ms, graph_ms=None, graph_frames_ms=None,
                   graph_vs_eager_rel_l2=None)
        if use_graph:
            g, static = capture_graph(torch, F, method)
            graph = benchmark(g.replay, frames_graph, warmup=3, clock=CudaEventClock("torch"))
            out.update(graph_ms=graph.median_ms, graph_frames_ms=graph.times_ms,
                       graph_vs_eager_rel_l2=rel_l2(img, static.reshape(H, W, 3).cpu().numpy()))
            del g, static
    return out


def reference_error(scene, medium, method, ref_backend, img, log) -> dict:
    """Relative L2 of ``img`` against the project's reference render (and its time)."""
    try:
        ref, ref_s = WallClock()(lambda: render(scene, method, ref_backend, medium=medium).image)
        return dict(rel_l2_vs_reference=rel_l2(ref, img), reference_s=ref_s,
                    reference_error=None)
    except Exception as e:  # noqa: BLE001  (e.g. no array_api_compat on the machine)
        err = f"{type(e).__name__}: {e}"
        log(f"reference {method} on {ref_backend} failed: {err}")
        return dict(rel_l2_vs_reference=None, reference_s=None, reference_error=err)


#: the light buffer it re-implements: Kniss's, with and without its indirect part
TIMED = light_buffer_methods(KNISS)


def run(torch, device, n_vox, pixels, slices, light_buffer, frames_eager, frames_graph,
        use_graph, ref_backend, log, methods=TIMED):
    cuda = device.startswith("cuda")
    rows = []
    for method in methods:
        t0 = time.perf_counter()
        scene, medium = make_scene(n_vox, pixels, slices, light_buffer, method)
        check_scene(scene, medium, method)
        F = frame_constants(scene, medium, method, torch, device)
        setup_s = time.perf_counter() - t0
        timed = time_frames(torch, F, method, frames_eager, frames_graph, use_graph, cuda)
        img = timed.pop("image")
        ref = reference_error(scene, medium, method, ref_backend, img, log)
        row = dict(method=method, eager_ms=timed["eager_ms"], graph_ms=timed["graph_ms"],
                   rel_l2_vs_reference=ref["rel_l2_vs_reference"],
                   graph_vs_eager_rel_l2=timed["graph_vs_eager_rel_l2"],
                   reference_backend=ref_backend, reference_s=ref["reference_s"],
                   reference_error=ref["reference_error"], setup_s=setup_s,
                   first_frame_s=timed["first_frame_s"], eager_frames_ms=timed["eager_frames_ms"],
                   graph_frames_ms=timed["graph_frames_ms"],
                   indirect_channels=(F["ch_ind"] if METHODS[method].indirect else None),
                   taps=(F["K"] if METHODS[method].indirect else None),
                   front_to_back=bool(F["front"]), image_mean=float(img.mean()))
        rows.append(row)
        l2, graph_ms, ref_s = row["rel_l2_vs_reference"], row["graph_ms"], row["reference_s"]
        log(f"  {method}: eager {row['eager_ms']:.3f} ms, graph "
            f"{'-' if graph_ms is None else f'{graph_ms:.3f} ms'}, relL2 "
            f"{'-' if l2 is None else f'{l2:.2e}'} (setup {setup_s:.1f} s, "
            f"reference {'-' if ref_s is None else f'{ref_s:.1f} s'})")
        del F
        if cuda:
            torch.cuda.empty_cache()
    return rows


def table(rows):
    lines = [f"{'method':9s} {'eager ms':>10s} {'graph ms':>10s} {'rel L2 vs ref':>14s}"]
    for r in rows:
        g = "-" if r["graph_ms"] is None else f"{r['graph_ms']:.3f}"
        e = "-" if r["rel_l2_vs_reference"] is None else f"{r['rel_l2_vs_reference']:.3e}"
        lines.append(f"{r['method']:9s} {r['eager_ms']:10.3f} {g:>10s} {e:>14s}")
    return "\n".join(lines)


def log(msg):
    print(msg, flush=True)


class TorchBaseline(Study):
    name = "torch_baseline"
    summary = __doc__.splitlines()[0]

    def add_arguments(self, p):
        p.add_argument("--small", action="store_true",
                       help="cpu, 32^3, 64x64, 32 slices, no graph")
        p.add_argument("--frames", type=int, default=20,
                       help="timed graph frames (eager: a quarter)")

    def setting(self, args) -> dict:
        """Device, size, graph use, reference backend and frame counts of the run."""
        import torch
        if args.small:
            return dict(device="cpu", size=dict(volume=32, pixels=64, slices=32, light_buffer=32),
                        use_graph=False, ref_backend="torch", frames=dict(eager=3, graph=0,
                                                                          warmup=2))
        if not torch.cuda.is_available():
            raise ValueError("no CUDA device for torch (use --small on the cpu)")
        return dict(device="cuda:0", size=dict(volume=256, pixels=512, slices=512,
                                               light_buffer=256),
                    use_graph=True, ref_backend="torch-cuda",
                    frames=dict(eager=max(3, args.frames // 4), graph=max(5, args.frames),
                                warmup=2))

    def devices(self, args):
        import torch
        if args.small or not torch.cuda.is_available():
            return {"torch": "cpu"}
        return {"torch": torch.cuda.get_device_name(0), "cuda": torch.version.cuda}

    def cases(self, args):
        return [Case(m, {"method": m}) for m in TIMED]

    def run(self, case, args):
        import torch
        torch.manual_seed(0)
        st = self.setting(args)
        size, fr = st["size"], st["frames"]
        log(f"torch baseline on {st['device']} (torch {torch.__version__}): "
            f"{size['volume']}^3, {size['pixels']}x{size['pixels']}, {size['slices']} slices, "
            f"light buffer {size['light_buffer']}")
        rows = run(torch, st["device"], size["volume"], size["pixels"], size["slices"],
                   size["light_buffer"], fr["eager"], fr["graph"], st["use_graph"],
                   st["ref_backend"], log, methods=(case.params["method"],))
        return [dict(size=size, frames=fr, **r) for r in rows]

    def report(self, rows, args):
        log(table(rows))


STUDY = TorchBaseline()


if __name__ == "__main__":
    raise SystemExit(main(STUDY))
