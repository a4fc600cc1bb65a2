"""Compositing of the eye buffer as Warp functions (mirrors
:mod:`cpu_reference.compositing`, same operators, same operation order).

Colours are premultiplied (``c = alpha * s``). The eye buffer holds the
accumulated colour ``C`` and the transmittance ``T = 1 - A`` left behind the
accumulated opacity (a product of ``(1 - alpha)`` factors, exact down to
denormals where ``1 - A`` would cancel). ``T`` and ``alpha`` are RGB ``vec3``
here (all channels equal when extinction is achromatic; the buffer in memory
then stores one channel).
"""
from .device import init_warp

wp = init_warp()


@wp.func
def composite_under_C(C: wp.vec3, T: wp.vec3, c: wp.vec3):
    """Front to back, colour: ``C + T c``."""
    return C + wp.cw_mul(T, c)


@wp.func
def composite_T(T: wp.vec3, alpha: wp.vec3):
    """Transmittance, either order: ``T (1 - alpha)``."""
    return wp.cw_mul(T, wp.vec3(1.0) - alpha)


@wp.func
def composite_over_C(C: wp.vec3, c: wp.vec3, alpha: wp.vec3):
    """Back to front, colour: ``c + (1 - alpha) C``."""
    return c + wp.cw_mul(wp.vec3(1.0) - alpha, C)


@wp.func
def composite_result(C: wp.vec3, T: wp.vec3, background: wp.vec3):
    """Over the background: ``C + (1 - A) bg = C + T bg``."""
    return C + wp.cw_mul(T, background)
