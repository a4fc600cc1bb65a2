"""Compositing of the eye buffer as Warp functions (mirrors
:mod:`cpu_reference.compositing`, same operators, same operation order).

Colours are premultiplied (``c = alpha * s``); opacity is an RGB ``vec3``
here (all three channels equal when extinction is achromatic; the buffer in
memory then stores one channel).
"""
from .device import init_warp

wp = init_warp()


@wp.func
def composite_under_C(C: wp.vec3, A: wp.vec3, c: wp.vec3):
    """Front to back, colour: ``C + (1 - A) c``."""
    return C + wp.cw_mul(wp.vec3(1.0) - A, c)


@wp.func
def composite_under_A(A: wp.vec3, alpha: wp.vec3):
    """Front to back, opacity: ``A + (1 - A) alpha``."""
    return A + wp.cw_mul(wp.vec3(1.0) - A, alpha)


@wp.func
def composite_over_C(C: wp.vec3, c: wp.vec3, alpha: wp.vec3):
    """Back to front, colour: ``c + (1 - alpha) C``."""
    return c + wp.cw_mul(wp.vec3(1.0) - alpha, C)


@wp.func
def composite_over_A(A: wp.vec3, alpha: wp.vec3):
    """Back to front, opacity: ``alpha + (1 - alpha) A``."""
    return alpha + wp.cw_mul(wp.vec3(1.0) - alpha, A)


@wp.func
def composite_result(C: wp.vec3, A: wp.vec3, background: wp.vec3):
    """Over the background: ``C + (1 - A) bg``."""
    return C + wp.cw_mul(wp.vec3(1.0) - A, background)
