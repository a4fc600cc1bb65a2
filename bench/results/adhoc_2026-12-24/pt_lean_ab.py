"""The path tracer's kernel with and without the regular walk compiled in (issue 26).

``python bench/results/adhoc_2026-12-24/pt_lean_ab.py [--sides 128,256,512]
[--pixels 512] [--spp 64] [--repeat 3]``: the built-in cloud at each side on one
resident scene (warp-cuda), ``pathtrace`` at ``--spp`` with the lean kernel
(what ``render`` builds for a medium no block of which is dense enough for the
regular walk) and the full one (the walk compiled in, never taken), at batches of
16 and 64 samples a launch, alternating, median of ``--repeat`` frames; and each
kernel's registers a thread and local (spill) bytes from the CUDA driver.
"""
import argparse
import ctypes
import statistics
import time

import gpu_warp.pathtrace as pt
from bench.scale import cloud
from gpu_warp.device import init_warp
from gpu_warp.pathtrace_kernel import make_pathtrace_kernel
from gpu_warp.raymarch import ground_truth_flags
from volgi.features import plan_features
from volgi.render import Renderer

wp = init_warp()


def kernel_attrs(kernel, device):
    """``(registers a thread, local bytes a thread)`` of a loaded kernel."""
    try:
        cuda = ctypes.CDLL("libcuda.so.1")
        hooks = kernel.module.get_kernel_hooks(kernel, wp.get_device(device))
        out = []
        for attr in (4, 3):     # CU_FUNC_ATTRIBUTE_NUM_REGS, _LOCAL_SIZE_BYTES
            v = ctypes.c_int(0)
            cuda.cuFuncGetAttribute(ctypes.byref(v), attr, ctypes.c_void_p(hooks.forward))
            out.append(v.value)
        return tuple(out)
    except Exception as e:      # the figure is a note, not the measurement
        return (f"n/a: {e}",)


def frame_ms(r, spp, batch=None):
    """One synchronised ``pathtrace`` frame of the resident scene ``r``, in ms."""
    wp.synchronize()
    t0 = time.perf_counter()
    r.render("pathtrace", spp=spp, batch_spp=batch)
    wp.synchronize()
    return (time.perf_counter() - t0) * 1e3


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sides", default="128,256,512")
    ap.add_argument("--pixels", type=int, default=512)
    ap.add_argument("--spp", type=int, default=64)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--backend", default="warp-cuda")
    a = ap.parse_args()
    lean_fn = pt.needs_regular
    for side in (int(s) for s in a.sides.split(",")):
        r = Renderer(cloud(side, a.pixels), a.backend)
        times = {}
        for rep in range(a.repeat + 1):
            for variant in ("lean", "full"):
                pt.needs_regular = lean_fn if variant == "lean" else (lambda *_a: True)
                for batch in (16, 64):
                    ms = frame_ms(r, a.spp, batch)
                    if rep:                 # the first round compiles
                        times.setdefault((variant, batch), []).append(ms)
        pt.needs_regular = lean_fn
        for (variant, batch), v in sorted(times.items()):
            print(f"cloud {side}^3 {a.pixels}^2 {a.spp} spp {variant:4s} batch {batch:2d}: "
                  f"{statistics.median(v):8.2f} ms (of {', '.join(f'{x:.1f}' for x in v)})",
                  flush=True)
    f = ground_truth_flags(r.scene, r.medium, plan_features(r.scene, "pathtrace", r.medium))
    for regular in (False, True):
        k = make_pathtrace_kernel(f["sun"], f["ambient"], f["anisotropic"], f["albedo_grid"],
                                  f["emission"], f["chromatic"], False, f["scatter"], False,
                                  regular)
        print(f"kernel regular={regular}: registers, local bytes = {kernel_attrs(k, r.state.device)}")


if __name__ == "__main__":
    main()
