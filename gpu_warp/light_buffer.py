"""The light buffer in Warp: direct attenuation and the indirect blur of
Kniss et al. 2003 (mirrors :mod:`cpu_reference.light_buffer`).

The tap pattern (a Vogel spiral, :func:`cpu_reference.light_buffer.tap_pattern`)
and its per-slice rotation (:func:`cpu_reference.light_buffer.pattern_rotation`)
are the reference's own host functions; :func:`tap_offsets` turns them into a
``(N, K)`` table of texel offsets per slice, uploaded once per frame (the
radius depends on the frame). ``blue_noise`` jitter rotates the pattern per
texel; :func:`blue_noise_rotation` is the same interleaved gradient noise,
evaluated in the kernel in float64.

The kernels themselves (``draw_slice_light_view_kernel``,
``blur_light_buffer`` as the inlined tap loop) are built in
:mod:`gpu_warp.slicer`, specialised per feature set.
"""
import math

import numpy as np

from volgi.frame import pattern_rotation, tap_pattern

from .device import init_warp

wp = init_warp()

TWO_PI64 = wp.constant(wp.float64(2.0 * math.pi))


def tap_offsets(jitter: str, n_slices: int, taps: int, radius_texels: float,
                lookup: bool = False) -> np.ndarray:
    """``(N, K, 2)`` float32 texel offsets ``(du, dv)`` of the blur taps per slice.

    ``lookup=True`` is the eye-pass blur: radius ``r sqrt(max(i, 1))`` and a
    per-slice rotation (``blue_noise`` falls back to ``rotated``, as the
    reference does). For ``blue_noise`` while propagating the per-texel rotation
    is applied in the kernel, so the table holds the unrotated pattern scaled
    by the radius.
    """
    pat = tap_pattern(taps)                                   # (K, 2) unit disk
    out = np.zeros((max(n_slices, 1), pat.shape[0], 2), np.float64)   # (N, K, 2)
    for i in range(n_slices):
        r = radius_texels * math.sqrt(max(i, 1)) if lookup else radius_texels
        jit = jitter
        if lookup and jitter == "blue_noise":
            jit = "rotated"
        rot = 0.0 if jit == "blue_noise" else pattern_rotation(jit, i, 1, 1)
        c, s_ = math.cos(rot), math.sin(rot)
        for k, (ox, oy) in enumerate(pat):
            out[i, k, 0] = r * (ox * c - oy * s_)
            out[i, k, 1] = r * (ox * s_ + oy * c)
    return out.astype(np.float32)


@wp.func
def blue_noise_rotation(a: int, b: int, slice_index: int):
    """Per-texel rotation of ``blue_noise`` jitter (interleaved gradient noise,
    as :func:`cpu_reference.light_buffer.pattern_rotation`), float64."""
    sa = wp.float64(a) + wp.float64(5.588238) * wp.float64(slice_index)
    sb = wp.float64(b) + wp.float64(5.588238) * wp.float64(slice_index)
    x = wp.float64(0.06711056) * sa + wp.float64(0.00583715) * sb
    x = x - wp.floor(x)
    y = wp.float64(52.9829189) * x
    y = y - wp.floor(y)
    return TWO_PI64 * y


@wp.func
def draw_slice_light_view_direct(D: float, alpha: float):
    """Attenuate the direct light by the slice's opacity: ``D (1 - alpha)``."""
    return D * (1.0 - alpha)
