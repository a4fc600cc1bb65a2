"""The path tracer's kernel at other block sizes and register caps (issue 26).

``python bench/results/adhoc_2026-12-24/pt_occupancy.py [--sides 128,256,512]
[--pixels 512] [--spp 64] [--repeat 3]``: the built-in cloud on one resident scene
(warp-cuda), ``pathtrace`` at ``--spp`` (the lean kernel: no regular walk) with
``gpu_warp.pathtrace.BLOCK_DIM`` and ``MAX_REGISTERS`` set per variant,
alternating, median of ``--repeat`` frames, and each variant's registers and
local (spill) bytes a thread from the CUDA driver. At 154 registers a 256-thread
block holds 8 warps and one block fits an SM's 64 K registers.
"""
import argparse
import statistics
import sys
from pathlib import Path

import gpu_warp.pathtrace as pt
from bench.scale import cloud
from gpu_warp.device import init_warp
from gpu_warp.pathtrace_kernel import make_pathtrace_kernel
from gpu_warp.raymarch import ground_truth_flags
from volgi.features import plan_features
from volgi.render import Renderer

sys.path.insert(0, str(Path(__file__).parent))
from pt_lean_ab import frame_ms, kernel_attrs  # noqa: E402

wp = init_warp()
VARIANTS = [(256, 0), (128, 0), (64, 0), (256, 128), (128, 128), (256, 96), (128, 96),
            (256, 80), (256, 64)]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sides", default="128,256,512")
    ap.add_argument("--pixels", type=int, default=512)
    ap.add_argument("--spp", type=int, default=64)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--backend", default="warp-cuda")
    a = ap.parse_args()
    for side in (int(s) for s in a.sides.split(",")):
        r = Renderer(cloud(side, a.pixels), a.backend)
        times = {}
        for rep in range(a.repeat + 1):
            for bd, regs in VARIANTS:
                pt.BLOCK_DIM, pt.MAX_REGISTERS = bd, regs
                ms = frame_ms(r, a.spp)
                if rep:
                    times.setdefault((bd, regs), []).append(ms)
        for (bd, regs), v in times.items():
            print(f"cloud {side}^3 {a.pixels}^2 {a.spp} spp block {bd:3d} max_regs {regs:3d}: "
                  f"{statistics.median(v):8.2f} ms (of {', '.join(f'{x:.1f}' for x in v)})",
                  flush=True)
    f = ground_truth_flags(r.scene, r.medium, plan_features(r.scene, "pathtrace", r.medium))
    for regs in sorted({v[1] for v in VARIANTS}):
        k = make_pathtrace_kernel(f["sun"], f["ambient"], f["anisotropic"], f["albedo_grid"],
                                  f["emission"], f["chromatic"], False, f["scatter"], False,
                                  False, regs)
        print(f"max_regs {regs}: registers, local bytes = {kernel_attrs(k, r.state.device)}")


if __name__ == "__main__":
    main()
