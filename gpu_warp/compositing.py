"""Compositing of the eye buffer as Warp functions (mirrors
:mod:`cpu_reference.compositing`, same operators, same operation order).

Colours are premultiplied (``c = alpha * s``). The eye buffer holds the
accumulated colour ``C`` and the transmittance ``T = 1 - A`` left behind the
accumulated opacity (a product of ``(1 - alpha)`` factors, exact down to
denormals where ``1 - A`` would cancel). ``T`` and ``alpha`` are RGB ``vec3``
here (all channels equal when extinction is achromatic; the buffer in memory
then stores one channel, :func:`make_eye_buffer_access`).
"""
from .device import init_warp
from .geometry import FrameConsts
from .kernel_spec import KernelSpec, build_once
from .sampling import store2

wp = init_warp()


@wp.func
def composite_under(C: wp.vec3, T: wp.vec3, c: wp.vec3, alpha: wp.vec3):
    """Front to back: ``C + T c``, ``T (1 - alpha)``."""
    return C + wp.cw_mul(T, c), wp.cw_mul(T, wp.vec3(1.0) - alpha)


@wp.func
def composite_over(C: wp.vec3, T: wp.vec3, c: wp.vec3, alpha: wp.vec3):
    """Back to front: ``c + (1 - alpha) C``, ``T (1 - alpha)``."""
    return c + wp.cw_mul(wp.vec3(1.0) - alpha, C), wp.cw_mul(T, wp.vec3(1.0) - alpha)


@wp.func
def composite_result(C: wp.vec3, T: wp.vec3, background: wp.vec3):
    """Over the background: ``C + (1 - A) bg = C + T bg``."""
    return C + wp.cw_mul(T, background)


@build_once
def make_eye_buffer_access(k: KernelSpec):
    """Build ``load_eye_buffer`` and ``store_eye_buffer``: pixel ``p`` of the
    eye buffer in memory (version 1) read and written as RGB ``(C, T)``, in
    either precision; ``T`` is stored with one channel unless extinction is
    chromatic."""
    EDT = k.eye_dtype
    CHE = k.eye_channels

    @wp.func
    def load_eye_buffer(C: wp.array2d(dtype=EDT), T: wp.array2d(dtype=EDT), p: int):
        Cv = wp.vec3(float(C[p, 0]), float(C[p, 1]), float(C[p, 2]))
        Tv = wp.vec3(float(T[p, 0]))
        if wp.static(CHE == 3):
            Tv = wp.vec3(float(T[p, 0]), float(T[p, 1]), float(T[p, 2]))
        return Cv, Tv

    @wp.func
    def store_eye_buffer(C: wp.array2d(dtype=EDT), T: wp.array2d(dtype=EDT), p: int,
                         Cv: wp.vec3, Tv: wp.vec3):
        for c in range(3):
            store2(C, p, c, Cv[c])
        for c in range(wp.static(CHE)):
            store2(T, p, c, Tv[c])

    return load_eye_buffer, store_eye_buffer


@build_once
def make_composite_result_kernel(k: KernelSpec):
    """Build ``composite_result_kernel`` for the eye buffer of spec ``k``."""
    EDT = k.eye_dtype
    load_eye_buffer, _ = make_eye_buffer_access(k)

    @wp.kernel(enable_backward=False, module="unique")
    def composite_result_kernel(fcs: wp.array(dtype=FrameConsts), C: wp.array2d(dtype=EDT),
                                T: wp.array2d(dtype=EDT), image: wp.array(dtype=wp.vec3)):
        """:func:`cpu_reference.compositing.composite_result`: the eye buffer
        over the background."""
        p = wp.tid()
        Cv, Tv = load_eye_buffer(C, T, p)
        image[p] = composite_result(Cv, Tv, fcs[0].background)

    return composite_result_kernel
