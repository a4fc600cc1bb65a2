"""Ground-truth ``pathtrace`` (Warp) against Mitsuba 3 ``volpath``, side by side.

Run from the repository root::

    python -m bench.gpu_pathtrace_bench --out DIR            # cuda:0 vs cuda_ad_rgb
    python -m bench.gpu_pathtrace_bench --out DIR --small    # smoke test: Warp cpu vs scalar_rgb

Scene: the built-in ``cloud`` (fBm cumulus, density scale 8, albedo 0.95,
HG g = 0.6, sun from 45 degrees) with the volume regenerated at 256^3 and the
camera at 512x512 (``--small``: 32^3, 32x32, 16 spp). The background is set to
black and the ambient term removed, because Mitsuba maps only a black (or
ambient-coloured) background (``bench/peers/mitsuba_peer.py``): both renderers
then see exactly the same volume, medium, sun and camera.

For each depth -- ``full`` multiple scattering (ours: ``max_depth`` 2^20,
i.e. unbounded in practice; Mitsuba: ``max_depth = -1``) with Russian roulette
from Mitsuba's depth 8 (= our 7 scatterings, by the peer's ``depth + 1``
mapping; roulette is unbiased and changes only noise and speed), and depth 1
(single scattering, no roulette) -- at equal samples per pixel:

(a) ours: one warm-up call (compiles the kernel; its time is reported as
    ``first_call_s``), then the timed render (``wp.synchronize_device`` on both
    sides; includes the medium upload and the read-back of the image);
(b) Mitsuba (``render_mitsuba``, variant ``cuda_ad_rgb``; ``scalar_rgb`` with
    ``--small``): a first call (JIT compile + render), then the timed call
    with the same seed (scene load + render, synchronised); then, for its
    noise, two half-spp renders with other seeds: per pixel the variance of a
    full-spp mean is estimated as ``(a - b)^2 / 4``.

Comparison: relative L2 ``|ours - mitsuba| / |mitsuba|`` next to the L2 the
noise alone would give (``sqrt(sum(se_ours^2 + var_mitsuba)) / |mitsuba|``),
the ratio of mean radiances, and per pixel-channel z-scores
``(ours - mitsuba) / sqrt(se_ours^2 + var_mitsuba)`` (mean |z|, fraction within
3 sigma, over the pixel-channels with a nonzero variance estimate, sigma floored
at 1e-3 of the mean radiance; for Gaussian noise 0.80 and 0.997 -- the
two-render variance estimate has heavy tails, so a second z uses
``2 se_ours^2``, i.e. assumes Mitsuba is as noisy as we are). Mitsuba's box-filtered pixel footprint against our
pixel-centre rays adds a small difference at silhouettes.

Speed: samples/s = W * H * spp / time. Volume lookups/s: the path tracer's own
kernel, compiled with its lookup counter (``count_lookups=True``), runs over the
whole image at ``--count-spp`` samples; its lookups per sample times the timed
samples/s is the figure (the count is exact for those samples; the rate assumes
the timed run makes as many lookups per sample).

A study of :mod:`bench.study`: one case per depth, each a row of
``DIR/gpu_pathtrace.json`` (and ``.csv``, through the harness's store; the
scene and the first call in ``meta.report``), and a printed table. Mitsuba
failures (import, variant, render) are recorded as error strings and the run
goes on.
"""
from __future__ import annotations

import math
import sys
import time
import traceback
import warnings
from dataclasses import replace

import numpy as np

from gpu_warp.device import init_warp
from gpu_warp.pathtrace import render_pathtrace
from volgi.features import plan_features
from volgi.scene_io import load_scene
from volgi.scenes import scene_path
from volgi.transfer_functions import prepare_medium

from measure.environment import warp_device_name
from measure.metrics import rel_l2
from measure.timing import WallClock

from .peers.mitsuba_peer import render_mitsuba
from .study import Case, Study, main

RR_MITSUBA = 8               # Mitsuba rr_depth (its vertex count) for full multiple scattering
FULL_DEPTH = 1 << 20         # our "unbounded" depth (Mitsuba -1)
Z_FLOOR_REL = 1e-3           # z-score sigma floor, relative to Mitsuba's mean radiance


def log(msg: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", flush=True)


def _err(e: BaseException) -> str:
    return f"{type(e).__name__}: {e}"


# ----------------------------------------------------------------------------- scene
def make_scene(n_vox: int, pixels: int):
    scene = load_scene(scene_path("cloud"))
    scene = replace(scene, volume=replace(scene.volume, resolution=(n_vox, n_vox, n_vox)),
                    light=replace(scene.light, ambient=(0.0, 0.0, 0.0)))
    scene = scene.with_camera(width=pixels, height=pixels).with_render(
        background=(0.0, 0.0, 0.0), method="pathtrace")
    medium = prepare_medium(scene)
    return scene, medium


def scene_record(scene, medium, n_vox: int, pixels: int, spp: int) -> dict:
    """What the JSON says about the scene both renderers see."""
    return dict(name="cloud", volume=[n_vox] * 3, pixels=[pixels, pixels], spp=spp,
                density_scale=scene.medium.density_scale,
                albedo=list(medium.albedo_const), phase=dict(type=scene.medium.phase.type,
                                                            g=scene.medium.phase.g),
                light_direction=list(scene.light.direction),
                irradiance=list(scene.light.irradiance),
                background=list(scene.render.background), ambient=list(scene.light.ambient),
                note="background black and ambient removed (Mitsuba maps only a black or "
                     "ambient-coloured background); otherwise the built-in cloud scene")


# ----------------------------------------------------------------------------- lookups
def lookups_per_sample(scene, medium, device: str, features, max_depth: int, rr_depth: int,
                       spp: int) -> dict:
    """Volume lookups per sample, counted by the path tracer's own kernel
    (``count_lookups=True``: the same code with a counter compiled in) over the
    whole image at a few samples per pixel."""
    t0 = time.perf_counter()
    r = render_pathtrace(scene, medium, device, features, spp=spp, max_depth=max_depth,
                         seed=12345, rr_depth=rr_depth, count_lookups=True)
    pixels = scene.camera.width * scene.camera.height
    return dict(lookups_per_sample=r.info["volume_lookups"] / (pixels * spp),
                pixels_counted=pixels, spp_counted=int(spp), seconds=time.perf_counter() - t0)


# ----------------------------------------------------------------------------- renderers
def run_ours(scene, medium, device, features, spp, max_depth, rr_depth, seed, batch_spp):
    """Our path tracer, timed on a wall clock with the Warp device synchronised
    before and after (medium upload and image read-back included)."""
    wp = init_warp()
    return WallClock(lambda: wp.synchronize_device(device))(lambda: render_pathtrace(
        scene, medium, device, features, spp=spp, max_depth=max_depth, seed=seed,
        rr_depth=rr_depth, batch_spp=batch_spp))


def run_mitsuba(scene, medium, spp, depth, seed, variant, rr_depth):
    """Mitsuba's image and its own time (scene load + render, synchronised)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        img, secs = render_mitsuba(scene, medium, spp=spp, max_depth=depth, seed=seed,
                                   variant=variant, rr_depth=rr_depth)
    return img, secs, [str(w.message) for w in caught]


# ----------------------------------------------------------------------------- metrics
def compare(ours, se, mi, mi_var=None) -> dict:
    ours = ours.astype(np.float64)
    mi = mi.astype(np.float64)
    se2 = se.astype(np.float64) ** 2
    diff = ours - mi
    norm = max(float(np.linalg.norm(mi)), 1e-30)
    out = dict(rel_l2=rel_l2(mi, ours),
               mean_ours=float(ours.mean()), mean_mitsuba=float(mi.mean()),
               mean_ratio=float(ours.mean() / mi.mean()) if mi.mean() > 0 else None)

    def zstats(var, tag):
        mask = var > 0
        if not mask.any():
            return
        floor = (Z_FLOOR_REL * max(float(np.abs(mi).mean()), 1e-30)) ** 2
        z = np.abs(diff[mask]) / np.sqrt(var[mask] + floor)
        out[f"mean_abs_z_{tag}"] = float(z.mean())
        out[f"median_abs_z_{tag}"] = float(np.median(z))
        out[f"frac_within_3sigma_{tag}"] = float((z <= 3.0).mean())
        out[f"noise_rel_l2_{tag}"] = float(math.sqrt(var.sum()) / norm)
        out[f"z_count_{tag}"] = int(mask.sum())

    zstats(2.0 * se2, "equal_noise")
    if mi_var is not None:
        zstats(se2 + mi_var, "measured")
    return out


# ----------------------------------------------------------------------------- one depth
def depth_run(dname: str, samples: int) -> dict:
    """Our and Mitsuba's depth and roulette settings for ``full`` or an integer depth."""
    full = dname == "full"
    depth = FULL_DEPTH if full else int(dname)
    return dict(depth=dname, our_max_depth=depth,
                our_rr_depth=RR_MITSUBA - 1 if full else depth + 1,  # Mitsuba's, in scatterings
                mitsuba_max_depth=(-1 if full else depth + 1),
                mitsuba_rr_depth=RR_MITSUBA if full else depth + 2,  # bounded: after the last vertex
                samples=samples)


def ours_at_depth(run: dict, scene, medium, device, features, spp, args, count_spp):
    """Our timed render at ``run``'s depth and its lookup count; returns
    ``(image, std_error)`` or ``(None, None)`` (the error is in ``run["ours"]``)."""
    depth, our_rr = run["our_max_depth"], run["our_rr_depth"]
    try:
        r, secs = run_ours(scene, medium, device, features, spp, depth, our_rr, args.seed,
                           args.batch_spp)
    except Exception as e:  # noqa: BLE001
        run["ours"] = dict(error=_err(e))
        log(f"ours: FAILED {_err(e)}")
        traceback.print_exc()
        return None, None
    info = {k: v for k, v in r.info.items() if k != "flags"}
    info["flags"] = r.info.get("flags")
    run["ours"] = dict(seconds=secs, samples_per_s=run["samples"] / secs, info=info,
                       mean=float(r.image.mean()), rel_error=r.info.get("rel_error"))
    log(f"ours: {secs:.3f} s, {run['samples'] / secs / 1e6:.1f} M samples/s, "
        f"rel. error {r.info.get('rel_error'):.3g}")
    try:
        cnt = lookups_per_sample(scene, medium, device, features, depth, our_rr, count_spp)
        cnt["lookups_per_s"] = cnt["lookups_per_sample"] * run["ours"]["samples_per_s"]
        cnt["note"] = ("counted by the pathtrace kernel itself at count_spp samples; "
                       "lookups = trilinear sigma_t reads (8 voxels each)")
        run["ours"]["lookups"] = cnt
        log(f"ours: {cnt['lookups_per_sample']:.1f} lookups/sample (counted on "
            f"{cnt['pixels_counted']} px x {count_spp} spp) -> "
            f"{cnt['lookups_per_s'] / 1e9:.2f} G lookups/s")
    except Exception as e:  # noqa: BLE001
        run["ours"]["lookups"] = dict(error=_err(e))
        log(f"ours: lookup count FAILED {_err(e)}")
    return r.image, r.std_error


def mitsuba_at_depth(run: dict, scene, medium, spp, variant, args):
    """Mitsuba's first (JIT) and timed call at ``run``'s depth, then two
    half-spp renders for its noise; returns ``(image, variance)`` (None where
    they failed or were not asked for)."""
    m = run["mitsuba"] = dict(variant=variant)
    # render_mitsuba takes our depth (it adds the one vertex Mitsuba counts more)
    depth = -1 if run["depth"] == "full" else run["our_max_depth"]
    rr = run["mitsuba_rr_depth"]
    try:
        _, first, notes = run_mitsuba(scene, medium, spp, depth, args.seed, variant, rr)
        m["first_call_s"] = first
        m["warnings"] = notes
        log(f"mitsuba: first call (JIT compile + render) {first:.3f} s")
        img, secs, _ = run_mitsuba(scene, medium, spp, depth, args.seed, variant, rr)
        m.update(seconds=secs, samples_per_s=run["samples"] / secs, mean=float(img.mean()))
        log(f"mitsuba: {secs:.3f} s, {run['samples'] / secs / 1e6:.1f} M samples/s")
    except Exception as e:  # noqa: BLE001
        m["error"] = _err(e)
        log(f"mitsuba: FAILED {_err(e)}")
        traceback.print_exc()
        return None, None
    if args.no_mitsuba_noise or spp < 2:
        return img, None
    try:
        a, ta, _ = run_mitsuba(scene, medium, spp // 2, depth, args.seed + 1, variant, rr)
        b, tb, _ = run_mitsuba(scene, medium, spp // 2, depth, args.seed + 2, variant, rr)
        var = (a.astype(np.float64) - b.astype(np.float64)) ** 2 / 4.0
        m["noise"] = dict(method="two half-spp renders, seeds +1 and +2: "
                                 "var(mean) = (a - b)^2 / 4 per pixel",
                          seconds=[ta, tb],
                          rel_l2_halves=float(np.linalg.norm(a - b) /
                                              max(np.linalg.norm(img), 1e-30)))
        log(f"mitsuba: noise renders {ta:.2f} + {tb:.2f} s")
        return img, var
    except Exception as e:  # noqa: BLE001
        m["noise"] = dict(error=_err(e))
        log(f"mitsuba: noise renders FAILED {_err(e)}")
        return img, None


# ----------------------------------------------------------------------------- the study
def add_arguments(ap) -> None:
    ap.add_argument("--small", action="store_true",
                    help="smoke test: Warp cpu, Mitsuba scalar_rgb, 32^3, 32x32, 16 spp")
    ap.add_argument("--device", default=None, help="Warp device (default cuda:0, cpu with --small)")
    ap.add_argument("--variant", default=None,
                    help="Mitsuba variant (default cuda_ad_rgb, scalar_rgb with --small)")
    ap.add_argument("--volume", type=int, default=None, help="voxels per side (256; 32 small)")
    ap.add_argument("--pixels", type=int, default=None, help="image side (512; 32 small)")
    ap.add_argument("--spp", type=int, default=None, help="samples per pixel (1024; 16 small)")
    ap.add_argument("--batch-spp", type=int, default=None, help="our samples per launch (16)")
    ap.add_argument("--depths", nargs="+", default=["full", "1"],
                    help="'full' and/or integer scattering depths")
    ap.add_argument("--no-mitsuba", action="store_true")
    ap.add_argument("--no-mitsuba-noise", action="store_true",
                    help="skip the two half-spp Mitsuba renders")
    ap.add_argument("--count-spp", type=int, default=None, help="lookup-count spp (16)")
    ap.add_argument("--seed", type=int, default=0)


def resolved(args):
    """``args`` with the defaults ``--small`` changes filled in (idempotent)."""
    small = args.small
    args.device = args.device or ("cpu" if small else "cuda:0")
    args.variant = args.variant or ("scalar_rgb" if small else "cuda_ad_rgb")
    args.volume = args.volume or (32 if small else 256)
    args.pixels = args.pixels or (32 if small else 512)
    args.spp = args.spp or (16 if small else 1024)
    args.count_spp = args.count_spp or (4 if small else 16)
    return args


def warm_up_ours(result: dict, scene, medium, device, features, seed) -> None:
    """One call at 2 spp compiles the kernel (one kernel serves every depth)."""
    t0 = time.perf_counter()
    try:
        run_ours(scene, medium, device, features, 2, 1, 2, seed + 99, None)
        result["ours_first_call_s"] = time.perf_counter() - t0
        log(f"ours: first call (kernel compile + 2 spp) {result['ours_first_call_s']:.2f} s")
    except Exception as e:  # noqa: BLE001
        result["ours_error"] = _err(e)
        log(f"ours: FAILED {result['ours_error']}")
        traceback.print_exc()


def mitsuba_ready(result: dict, variant: str) -> bool:
    """Whether Mitsuba imports and has ``variant`` (the reason goes into ``result``)."""
    try:
        import mitsuba as mi
        mi.set_variant(variant)
        return True
    except Exception as e:  # noqa: BLE001
        result["mitsuba_error"] = _err(e)
        log(f"mitsuba: unavailable: {result['mitsuba_error']}")
        return False


class GpuPathtrace(Study):
    name = "gpu_pathtrace"
    summary = __doc__.splitlines()[0]

    def __init__(self):
        self.setup = None      # (scene, medium, features, result), made by the first case

    def add_arguments(self, p):
        add_arguments(p)

    def cases(self, args):
        return [Case(f"depth_{d}", {"depth": d}) for d in args.depths]

    def devices(self, args):
        return {"warp": warp_device_name(resolved(args).device)}

    def _setup(self, args):
        """The scene, our warm-up and Mitsuba's variant, once per process."""
        if self.setup is None:
            args = resolved(args)
            card = warp_device_name(args.device)
            log(f"device {args.device}: {card}; Mitsuba variant {args.variant}")
            (scene, medium), build_s = WallClock()(lambda: make_scene(args.volume, args.pixels))
            features = plan_features(scene, "pathtrace", medium)
            log(f"scene cloud {args.volume}^3, {args.pixels}x{args.pixels}, {args.spp} spp, "
                f"built in {build_s:.1f} s (sigma_t max {medium.sigma_t_max:.3g}, albedo "
                f"{medium.albedo_const}, phase {scene.medium.phase.type} "
                f"g={scene.medium.phase.g})")
            result = dict(device=args.device, card=card, mitsuba_variant=args.variant,
                          scene=scene_record(scene, medium, args.volume, args.pixels, args.spp),
                          features=features.as_dict())
            warm_up_ours(result, scene, medium, args.device, features, args.seed)
            result["mitsuba_ok"] = not args.no_mitsuba and mitsuba_ready(result, args.variant)
            self.setup = (scene, medium, features, result)
        return self.setup

    def run(self, case, args):
        args = resolved(args)
        scene, medium, features, result = self._setup(args)
        dname, spp = case.params["depth"], args.spp
        run = depth_run(dname, args.pixels * args.pixels * spp)
        log(f"--- depth {dname}")
        ours_img = ours_se = mi_img = mi_var = None
        if "ours_error" not in result:
            ours_img, ours_se = ours_at_depth(run, scene, medium, args.device, features, spp,
                                              args, args.count_spp)
        if result["mitsuba_ok"]:
            mi_img, mi_var = mitsuba_at_depth(run, scene, medium, spp, args.variant, args)
        if ours_img is not None and mi_img is not None:
            run["compare"] = c = compare(ours_img, ours_se, mi_img, mi_var)
            run["speedup_vs_mitsuba"] = run["mitsuba"]["seconds"] / run["ours"]["seconds"]
            noise = c.get("noise_rel_l2_measured", c.get("noise_rel_l2_equal_noise", math.nan))
            log(f"compare: rel L2 {c['rel_l2']:.4f} (noise alone {noise:.4f}), mean ratio "
                f"{c['mean_ratio']:.4f}, speed-up {run['speedup_vs_mitsuba']:.2f}x")
        return [run]

    def report(self, rows, args):
        if self.setup is None:    # nothing ran now: the record keeps the earlier report
            return None
        result = {k: v for k, v in self.setup[3].items() if k != "mitsuba_ok"}
        print_table({**result, "runs": rows})
        return result


def _f(v, fmt):
    return format(v, fmt) if isinstance(v, (int, float)) and v is not None else "-"


def print_table(res: dict) -> None:
    s = res["scene"]
    print(f"\npathtrace vs Mitsuba {res['mitsuba_variant']} on {res['device']} ({res['card']}): "
          f"cloud {s['volume'][0]}^3, {s['pixels'][0]}x{s['pixels'][1]}, {s['spp']} spp", flush=True)
    if "ours_first_call_s" in res:
        print(f"ours first call (compile) {res['ours_first_call_s']:.2f} s", flush=True)
    hdr = (f"{'depth':>5} {'renderer':>9} {'first s':>8} {'time s':>8} {'Msamp/s':>9} "
           f"{'Glook/s':>9} {'speedup':>8} {'relL2':>7} {'noiseL2':>8} {'mean|z|':>8} "
           f"{'med|z|':>7} {'<=3sig':>7} {'mean ratio':>10}")
    print(hdr)
    print("-" * len(hdr))
    for run in res["runs"]:
        o, m, c = run.get("ours", {}), run.get("mitsuba", {}), run.get("compare", {})
        look = o.get("lookups", {}).get("lookups_per_s")
        if "error" in o:
            print(f"{run['depth']:>5} {'ours':>9} ERROR {o['error']}")
        elif o:
            print(f"{run['depth']:>5} {'ours':>9} {_f(res.get('ours_first_call_s'), '8.2f'):>8} "
                  f"{_f(o.get('seconds'), '8.3f'):>8} {_f(o['samples_per_s'] / 1e6, '9.1f'):>9} "
                  f"{_f(look / 1e9 if look else None, '9.2f'):>9} "
                  f"{(_f(run.get('speedup_vs_mitsuba'), '7.2f') + 'x') if 'speedup_vs_mitsuba' in run else '-':>8} "
                  f"{_f(c.get('rel_l2'), '7.4f'):>7} "
                  f"{_f(c.get('noise_rel_l2_measured', c.get('noise_rel_l2_equal_noise')), '8.4f'):>8} "
                  f"{_f(c.get('mean_abs_z_measured', c.get('mean_abs_z_equal_noise')), '8.3f'):>8} "
                  f"{_f(c.get('median_abs_z_measured', c.get('median_abs_z_equal_noise')), '7.3f'):>7} "
                  f"{_f(c.get('frac_within_3sigma_measured', c.get('frac_within_3sigma_equal_noise')), '7.4f'):>7} "
                  f"{_f(c.get('mean_ratio'), '10.4f'):>10}")
        if "error" in m:
            print(f"{run['depth']:>5} {'mitsuba':>9} ERROR {m['error']}")
        elif m:
            print(f"{run['depth']:>5} {'mitsuba':>9} {_f(m.get('first_call_s'), '8.2f'):>8} "
                  f"{_f(m.get('seconds'), '8.3f'):>8} {_f(m['samples_per_s'] / 1e6, '9.1f'):>9}")
    if "mitsuba_error" in res:
        print(f"mitsuba: {res['mitsuba_error']}")
    print("Glook/s: lookups counted by the kernel at --count-spp, times the timed samples/s; z and noiseL2 use our std "
          "error + Mitsuba's two-half-render variance where measured", flush=True)


STUDY = GpuPathtrace()

if __name__ == "__main__":
    sys.exit(main(STUDY))
