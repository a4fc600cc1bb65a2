"""Opacity as Warp functions (mirrors the opacity helpers and
:func:`cpu_reference.transfer.slice_opacity`; the transfer functions themselves run once, in
NumPy, in :func:`cpu_reference.transfer.prepare_medium`, and both backends
render the same :class:`volgi.medium.GridMedium`).

``alpha = 1 - exp(-tau) = -expm1(-tau)``. Warp has no ``expm1`` builtin, so
:func:`expm1` uses Kahan's trick ``(u - 1) * x / log(u)`` with ``u = exp(x)``,
accurate to a few ulps in float32 for every ``x`` (no cancellation for small
``|x|``, exact 0 at ``x = 0``, -1 once ``exp`` underflows).
"""
from .device import init_warp
from .kernel_spec import build_once

wp = init_warp()


@wp.func
def expm1(x: float):
    """``exp(x) - 1`` without cancellation (Kahan)."""
    u = wp.exp(x)
    if u == 1.0:
        return x
    um1 = u - 1.0
    if um1 == -1.0:
        return -1.0
    return um1 * x / wp.log(u)


@wp.func
def opacity(sigma_t: float, ds: float):
    """Opacity of a segment of length ``ds`` through extinction ``sigma_t``:
    ``-expm1(-sigma_t ds)`` in [0, 1]."""
    tau = sigma_t * ds
    if wp.isnan(tau) and not wp.isnan(sigma_t):   # inf * 0: no opacity
        tau = 0.0
    return -expm1(-tau)


@wp.func
def opacity_tau(tau: float):
    """Opacity of optical depth ``tau``: ``-expm1(-tau)`` (``inf * 0`` taken as 0)."""
    if wp.isnan(tau):
        return 0.0
    return -expm1(-tau)


@wp.func
def opacity3(tau: wp.vec3):
    """Per-channel opacity of an RGB optical depth."""
    return wp.vec3(opacity_tau(tau[0]), opacity_tau(tau[1]), opacity_tau(tau[2]))


@build_once
def make_slice_opacity(chromatic: bool):
    """Build :func:`slice_opacity` for achromatic or chromatic extinction."""

    @wp.func
    def slice_opacity(sigma_t: float, ds: float, extinction: wp.vec3):
        """Opacity of one slice, ``alpha = 1 - exp(-sigma_t ds)``, as RGB (all
        channels equal unless extinction is chromatic, ``sigma_t * extinction``)."""
        if wp.static(chromatic):
            return opacity3((sigma_t * extinction) * ds)
        return wp.vec3(opacity_tau(sigma_t * ds))

    return slice_opacity
