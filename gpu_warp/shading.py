"""Shading of one eye sample as Warp functions (mirrors
:mod:`cpu_reference.shading`: ``s = albedo E [p L_direct + p_indirect
L_indirect] + albedo ambient + emission``, blended with gradient Blinn-Phong).

The gradient volume and its reference magnitude ``g_ref`` are computed once
per medium by :func:`volgi.transfer_functions.gradient_volume` (NumPy) and
uploaded, so both backends shade from the same gradients.
"""
import math

from volgi import constants

from .device import init_warp

wp = init_warp()

P_INDIRECT = wp.constant(constants.P_INDIRECT)
SHININESS = wp.constant(constants.SHININESS)
SPECULAR = wp.constant(constants.SPECULAR)
INV_PI = wp.constant(1.0 / math.pi)


@wp.func
def surface_shading(grad: wp.vec3, g_ref: float, w_l: wp.vec3, d: wp.vec3, albedo: wp.vec3,
                    E: wp.vec3, L_direct: wp.vec3, weight: float, s_volume: wp.vec3,
                    ambient: wp.vec3):
    """Blend gradient Blinn-Phong into the volume shading ``s_volume``; the
    weight is ``weight * min(|grad| / g_ref, 1)`` (world vectors ``(x, y, z)``)."""
    mag = wp.sqrt(wp.dot(grad, grad))
    n = -grad / wp.max(mag, 1.0e-20)
    to_light = -w_l
    diffuse = wp.max(wp.dot(n, to_light), 0.0)
    half = to_light - d
    half = half / wp.max(wp.sqrt(wp.dot(half, half)), 1.0e-20)
    spec = wp.pow(wp.max(wp.dot(n, half), 0.0), SHININESS)
    if not (diffuse > 0.0):
        spec = 0.0
    # a Lambertian surface under uniform ambient radiance reflects albedo * ambient
    s_surf = wp.cw_mul(wp.cw_mul(E, L_direct), albedo * diffuse + wp.vec3(SPECULAR * spec)) * INV_PI \
        + wp.cw_mul(albedo, ambient)
    w = weight * wp.clamp(mag / g_ref, 0.0, 1.0)
    return (1.0 - w) * s_volume + w * s_surf
