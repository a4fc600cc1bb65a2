"""Trilinear volume sampling and bilinear light-buffer lookups.

Convention (``docs/ALGORITHM.md`` section 2): voxel ``[k, j, i]`` is a cell
centred at ``box_min + ((i, j, k) + 0.5) * voxel_size``; values are
interpolated between centres, clamped at the border, and zero outside the box.
Both functions take coordinates already converted to *grid* units and gather
from a flattened array with ``xp.take`` so they run on NumPy and Torch alike.
"""
from __future__ import annotations


def world_to_grid(p_x, p_y, p_z, box_min, voxel_size):
    """World ``(x, y, z)`` to continuous cell-centred grid coordinates
    ``(gx, gy, gz)``: voxel ``i`` has its centre at ``gx = i``."""
    return ((p_x - box_min[0]) / voxel_size[0] - 0.5,
            (p_y - box_min[1]) / voxel_size[1] - 0.5,
            (p_z - box_min[2]) / voxel_size[2] - 0.5)


def inside_box(xp, gx, gy, gz, shape_zyx):
    """True where a grid coordinate lies inside the box (cell faces at -0.5
    and n - 0.5)."""
    nz, ny, nx = shape_zyx
    return ((gx >= -0.5) & (gx <= nx - 0.5) & (gy >= -0.5) & (gy <= ny - 0.5)
            & (gz >= -0.5) & (gz <= nz - 0.5))


def _axis(xp, g, n):
    """Clamped lower index, upper index and fraction along one axis."""
    g = xp.clip(g, 0.0, float(n - 1))
    i0f = xp.floor(g)
    frac = g - i0f
    i0 = xp.astype(i0f, xp.int64)
    i1 = xp.clip(i0 + 1, 0, n - 1)
    return i0, i1, frac


def trilinear(xp, flat, shape_zyx, gx, gy, gz, *, channels: int = 0):
    """Sample a ``(z, y, x)`` grid (flattened, C order) at grid coordinates.

    Parameters
    ----------
    flat : array, shape (nz*ny*nx,) or (nz*ny*nx, C)
        The grid, flattened with ``reshape(-1)`` (or ``reshape(-1, C)``).
    shape_zyx : tuple of int
    gx, gy, gz : arrays of one shape
        Cell-centred grid coordinates (see :func:`world_to_grid`). Points
        outside the box return 0 (density is zero outside the box).
    channels : int
        0 for a scalar grid, else the channel count C.

    Returns
    -------
    array of the coordinates' shape (plus ``(C,)``).
    """
    nz, ny, nx = shape_zyx
    inside = inside_box(xp, gx, gy, gz, shape_zyx)
    x0, x1, fx = _axis(xp, gx, nx)
    y0, y1, fy = _axis(xp, gy, ny)
    z0, z1, fz = _axis(xp, gz, nz)
    r00, r01 = (z0 * ny + y0) * nx, (z0 * ny + y1) * nx
    r10, r11 = (z1 * ny + y0) * nx, (z1 * ny + y1) * nx

    def tap(idx):
        v = xp.take(flat, idx, axis=0)
        return v

    if channels:
        fx, fy, fz = fx[..., None], fy[..., None], fz[..., None]
        mask = xp.astype(inside, flat.dtype)[..., None]
    else:
        mask = xp.astype(inside, flat.dtype)
    c00 = tap(r00 + x0) + fx * (tap(r00 + x1) - tap(r00 + x0))
    c01 = tap(r01 + x0) + fx * (tap(r01 + x1) - tap(r01 + x0))
    c10 = tap(r10 + x0) + fx * (tap(r10 + x1) - tap(r10 + x0))
    c11 = tap(r11 + x0) + fx * (tap(r11 + x1) - tap(r11 + x0))
    c0 = c00 + fy * (c01 - c00)
    c1 = c10 + fy * (c11 - c10)
    return (c0 + fz * (c1 - c0)) * mask


def sample_albedo(xp, albedo_flat, albedo_const, shape_zyx, g):
    """Albedo at grid coordinates ``g`` (3 arrays): trilinear from the
    flattened ``(V, 3)`` grid, or ``albedo_const`` ``(3,)`` when there is none."""
    if albedo_flat is None:
        return albedo_const
    return trilinear(xp, albedo_flat, shape_zyx, g[0], g[1], g[2], channels=3)


def bilinear(xp, flat, shape_vu, tu, tv, *, channels: int = 0):
    """Bilinear lookup in a 2-D buffer ``(R_v, R_u)`` (flattened) at texel
    coordinates ``(tu, tv)`` (texel ``a`` centred at ``tu = a``), clamped at
    the border (the light buffer covers the whole box, so clamping only
    touches points on its rim)."""
    nv, nu = shape_vu
    u0, u1, fu = _axis(xp, tu, nu)
    v0, v1, fv = _axis(xp, tv, nv)
    if channels:
        fu, fv = fu[..., None], fv[..., None]
    a = xp.take(flat, v0 * nu + u0, axis=0)
    b = xp.take(flat, v0 * nu + u1, axis=0)
    c = xp.take(flat, v1 * nu + u0, axis=0)
    d = xp.take(flat, v1 * nu + u1, axis=0)
    top = a + fu * (b - a)
    bot = c + fu * (d - c)
    return top + fv * (bot - top)
