"""Trilinear volume sampling and bilinear light-buffer lookups in Warp
(mirrors :mod:`cpu_reference.sampling`, operation for operation).

Convention (``docs/ALGORITHM.md`` section 2): voxel ``[k, j, i]`` is a cell
centred at ``box_min + ((i, j, k) + 0.5) * voxel_size``; grid coordinates are
cell-centred (voxel ``i`` at ``gx = i``), clamped at the border, zero outside
the box (cell faces at ``-0.5`` and ``n - 0.5``). Arrays are indexed
``[z, y, x]`` = ``[k, j, i]`` while grid points are passed as ``(gx, gy, gz)``:
the swap happens here and only here.

Two samplers of the same volume:

- :func:`trilinear`: exact float32 trilinear from a ``wp.array3d`` (scalar or
  RGB) (the reference's arithmetic in the reference's order);
- :func:`trilinear_texture`: hardware filtering of a ``wp.Texture3D``
  (unnormalised coordinates, texel ``i`` centred at ``i + 0.5``, so grid
  coordinate ``g`` maps to texture coordinate ``g + 0.5``; CLAMP address mode
  is the reference's clamp at the border). On CUDA the interpolation weights
  are 8-bit fixed point (1/256 steps); on Warp's CPU device the texture is
  filtered in software.

:func:`sample_sigma` picks the one that matches the volume it is given.

Light buffers are ``(slots, Q, C)`` arrays (``Q = R_v * R_u`` texels, ``C``
channels, float32 or float16): slot 0/1 for the ping-pong of the naive
per-slice kernels, one slot per slice for the sweeping kernels.
"""
from typing import Any

from .device import init_warp
from .kernel_spec import build_once

wp = init_warp()


@wp.func
def world_to_grid(p: Any, box_min: Any, voxel_size: Any):
    """World ``(x, y, z)`` to continuous cell-centred grid coordinates
    ``(gx, gy, gz)``: voxel ``i`` has its centre at ``gx = i``."""
    return wp.cw_div(p - box_min, voxel_size) - type(p)(0.5, 0.5, 0.5)


@wp.func
def inside_box(gx: float, gy: float, gz: float, nx: int, ny: int, nz: int):
    """1.0 where a grid coordinate lies inside the box, else 0.0."""
    if (gx >= -0.5 and gx <= float(nx) - 0.5 and gy >= -0.5 and gy <= float(ny) - 0.5
            and gz >= -0.5 and gz <= float(nz) - 0.5):
        return 1.0
    return 0.0


@wp.func
def axis_lo(g: float, n: int):
    """Clamped lower index along one axis (``floor(clip(g, 0, n-1))``)."""
    gc = wp.clamp(g, 0.0, float(n - 1))
    return int(wp.floor(gc))


@wp.func
def axis_frac(g: float, n: int):
    """Fraction along one axis after clamping."""
    gc = wp.clamp(g, 0.0, float(n - 1))
    return gc - wp.floor(gc)


@wp.func
def trilinear(vol: wp.array3d(dtype=Any), gx: float, gy: float, gz: float):
    """Exact float32 trilinear sample of a ``(z, y, x)`` grid at grid
    coordinates ``(gx, gy, gz)``; 0 outside the box. Generic over the grid's
    dtype: ``float`` (sigma_t) or ``wp.vec3`` (albedo, emission, gradient)."""
    nz = vol.shape[0]
    ny = vol.shape[1]
    nx = vol.shape[2]
    mask = inside_box(gx, gy, gz, nx, ny, nz)
    x0 = axis_lo(gx, nx)
    y0 = axis_lo(gy, ny)
    z0 = axis_lo(gz, nz)
    fx = axis_frac(gx, nx)
    fy = axis_frac(gy, ny)
    fz = axis_frac(gz, nz)
    x1 = wp.min(x0 + 1, nx - 1)
    y1 = wp.min(y0 + 1, ny - 1)
    z1 = wp.min(z0 + 1, nz - 1)
    c00 = vol[z0, y0, x0] + fx * (vol[z0, y0, x1] - vol[z0, y0, x0])
    c01 = vol[z0, y1, x0] + fx * (vol[z0, y1, x1] - vol[z0, y1, x0])
    c10 = vol[z1, y0, x0] + fx * (vol[z1, y0, x1] - vol[z1, y0, x0])
    c11 = vol[z1, y1, x0] + fx * (vol[z1, y1, x1] - vol[z1, y1, x0])
    c0 = c00 + fy * (c01 - c00)
    c1 = c10 + fy * (c11 - c10)
    return (c0 + fz * (c1 - c0)) * mask


@wp.func
def trilinear_texture(tex: wp.Texture3D, gx: float, gy: float, gz: float):
    """Hardware-filtered sample of a scalar ``wp.Texture3D`` at grid coordinates
    (texture coordinate = grid coordinate + 0.5, the cell-centred convention);
    0 outside the box."""
    mask = inside_box(gx, gy, gz, tex.width, tex.height, tex.depth)
    v = wp.texture_sample(tex, wp.vec3(gx + 0.5, gy + 0.5, gz + 0.5), dtype=float)
    return v * mask


@wp.func
def sample_sigma(sigma: wp.array3d(dtype=float), gx: float, gy: float, gz: float):
    """Extinction at grid coordinates: exact trilinear from an array..."""
    return trilinear(sigma, gx, gy, gz)


@wp.func
def sample_sigma(sigma: wp.Texture3D, gx: float, gy: float, gz: float):
    """... or hardware-filtered from a texture."""
    return trilinear_texture(sigma, gx, gy, gz)


@build_once
def make_sample_albedo(heterogeneous: bool):
    """Build :func:`sample_albedo` for a constant or a gridded albedo."""

    @wp.func
    def sample_albedo(albedo_grid: wp.array3d(dtype=wp.vec3), albedo_const: wp.vec3, g: wp.vec3):
        """Albedo at grid coordinates ``g``: trilinear from the grid, or the constant."""
        if wp.static(heterogeneous):
            return trilinear(albedo_grid, g[0], g[1], g[2])
        return albedo_const

    return sample_albedo


@wp.func
def bilinear_corners(res_u: int, res_v: int, tu: float, tv: float):
    """The four texels (columns ``u0, u1``, rows ``v0, v1``) and the weights
    ``(fu, fv)`` of a bilinear lookup at texel coordinates ``(tu, tv)`` (texel
    ``a`` centred at ``tu = a``), clamped at the border."""
    u0 = axis_lo(tu, res_u)
    v0 = axis_lo(tv, res_v)
    fu = axis_frac(tu, res_u)
    fv = axis_frac(tv, res_v)
    return u0, wp.min(u0 + 1, res_u - 1), v0, wp.min(v0 + 1, res_v - 1), fu, fv


@wp.func
def bilinear(buf: wp.array3d(dtype=Any), slot: int, res_u: int, res_v: int, c: int,
             tu: float, tv: float):
    """Bilinear lookup of channel ``c`` of slot ``slot`` of a light buffer at
    texel coordinates ``(tu, tv)`` (texel ``a`` centred at ``tu = a``),
    clamped at the border. Returns float32 whatever the storage precision."""
    u0, u1, v0, v1, fu, fv = bilinear_corners(res_u, res_v, tu, tv)
    a = wp.float32(buf[slot, v0 * res_u + u0, c])
    b = wp.float32(buf[slot, v0 * res_u + u1, c])
    cc = wp.float32(buf[slot, v1 * res_u + u0, c])
    d = wp.float32(buf[slot, v1 * res_u + u1, c])
    top = a + fu * (b - a)
    bot = cc + fu * (d - cc)
    return top + fv * (bot - top)


@wp.func
def bilinear3(buf: wp.array3d(dtype=Any), slot: int, res_u: int, res_v: int,
              tu: float, tv: float):
    """:func:`bilinear` of all three channels of an RGB light buffer."""
    return wp.vec3(bilinear(buf, slot, res_u, res_v, 0, tu, tv),
                   bilinear(buf, slot, res_u, res_v, 1, tu, tv),
                   bilinear(buf, slot, res_u, res_v, 2, tu, tv))


@wp.func
def trilinear_slots(buf: wp.array3d(dtype=Any), res_u: int, res_v: int, c: int,
                    tu: float, tv: float, gk: float):
    """Trilinear lookup of a ``(N, R_v * R_u, C)`` light-attenuation volume (the
    shadow-volume baseline) at texel coordinates ``(tu, tv)`` and plane
    coordinate ``gk``; 0 outside (as :func:`cpu_reference.sampling.trilinear`)."""
    n = buf.shape[0]
    mask = inside_box(tu, tv, gk, res_u, res_v, n)
    k0 = axis_lo(gk, n)
    fk = axis_frac(gk, n)
    k1 = wp.min(k0 + 1, n - 1)
    # the reference interpolates x (u) first, then y (v), then z (k): bilinear per
    # plane does u then v, and the final lerp is along k, the same order
    c0 = bilinear(buf, k0, res_u, res_v, c, tu, tv)
    c1 = bilinear(buf, k1, res_u, res_v, c, tu, tv)
    return (c0 + fk * (c1 - c0)) * mask


@build_once
def make_load_light(channels: int):
    """``load_light(buf, slot, q)``: texel ``q`` of a light buffer's ``slot`` as a
    ``vec3`` in float32 (a one-channel buffer's value in all three), either precision."""

    @wp.func
    def load_light(buf: Any, slot: int, q: int):
        if wp.static(channels == 3):
            return wp.vec3(float(buf[slot, q, 0]), float(buf[slot, q, 1]), float(buf[slot, q, 2]))
        return wp.vec3(float(buf[slot, q, 0]))

    return load_light


@wp.func
def store(buf: wp.array3d(dtype=wp.float32), slot: int, q: int, c: int, v: float):
    """Write a float32 value into a light buffer of either precision."""
    buf[slot, q, c] = v


@wp.func
def store(buf: wp.array3d(dtype=wp.float16), slot: int, q: int, c: int, v: float):
    buf[slot, q, c] = wp.float16(v)


@wp.func
def store2(buf: wp.array2d(dtype=wp.float32), p: int, c: int, v: float):
    """Write a float32 value into an eye buffer of either precision."""
    buf[p, c] = v


@wp.func
def store2(buf: wp.array2d(dtype=wp.float16), p: int, c: int, v: float):
    buf[p, c] = wp.float16(v)


@wp.func
def tile_bilinear3(t: Any, base: int, ox: int, oy: int, W: int, res_u: int, res_v: int,
                   tu: float, tv: float):
    """:func:`gpu_warp.sampling.bilinear3` (clamped at the buffer's border) of a
    block's shared tile: texel ``(u, v)`` of the buffer is element ``base + (v -
    oy) W + (u - ox)``."""
    u0, u1, v0, v1, fu, fv = bilinear_corners(res_u, res_v, tu, tv)
    a = wp.tile_extract(t, base + (v0 - oy) * W + (u0 - ox))
    b = wp.tile_extract(t, base + (v0 - oy) * W + (u1 - ox))
    cc = wp.tile_extract(t, base + (v1 - oy) * W + (u0 - ox))
    d = wp.tile_extract(t, base + (v1 - oy) * W + (u1 - ox))
    top = a + fu * (b - a)
    bot = cc + fu * (d - cc)
    return top + fv * (bot - top)
