"""Lesson 10, exercise, worked: the light pass as a Warp kernel."""
from gpu_warp.device import init_warp
from gpu_warp.sampling import trilinear
from gpu_warp.transfer import opacity

wp = init_warp()


@wp.kernel
def light_pass_kernel(sigma: wp.array3d(dtype=float), g0: wp.array(dtype=wp.vec3),
                      gs: wp.array(dtype=wp.vec3), s_range: wp.array(dtype=wp.vec2d),
                      s_i: wp.float64, ds: float, src: wp.array(dtype=float),
                      dst: wp.array(dtype=float)):
    """Outside the box the light passes unchanged (and is still written: dst
    holds the slice before last). Inside, sample the slice where the texel's
    ray crosses it and let through ``1 - alpha``."""
    q = wp.tid()
    D = src[q]
    r = s_range[q]
    if r[0] <= s_i and s_i <= r[1]:
        g = g0[q] + float(s_i) * gs[q]
        D = D * (1.0 - opacity(trilinear(sigma, g[0], g[1], g[2]), ds))
    dst[q] = D


def light_sweep(launch, n_slices, buffers, record):
    """Read one buffer, write the other, record, swap."""
    src, dst = buffers
    for i in range(n_slices):
        launch(i, src, dst)
        record(i, dst)
        src, dst = dst, src
