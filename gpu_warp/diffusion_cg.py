"""The Warp twin of the diffusion solve's linear step: Jacobi-preconditioned
conjugate gradients on the 7-point operator, matrix-free.

``cpu_reference.diffusion`` assembles a ``scipy.sparse`` matrix and calls
``scipy.sparse.linalg.cg``; here the operator is kept as its diagonal and the
conductances of each cell's upper faces (``diffusion_operator_kernel``), and
one CG iteration is six launches (``roll_kernel``, ``matvec_kernel``,
``update_kernel``, ``direction_kernel`` and two ``sum_kernel``), one thread a
cell with the dot products summed by blocks, with every
scalar on the device, so the host reads only the residual, every
:data:`CHECK_EVERY` iterations (on CUDA, that block is one captured graph:
:class:`PCG`). ``warp.optim.linear.cg`` on a ``warp.sparse``
matrix of the same system took 30 ms an iteration on ``warp-cpu`` (32^3
cells, this loaded 2-core CPU), a matrix-free kernel with atomic dot products
19 ms; the row sums below about 1 ms.
"""
from __future__ import annotations

import math

from .device import init_warp
from .kernel_spec import build_once

wp = init_warp()

CHECK_EVERY = 10
#: threads of a block on CUDA (the cells' kernels and the block sums)
BLOCK = 256


@wp.func
def cell_index(k: int, j: int, i: int, ny: int, nx: int):
    return (k * ny + j) * nx + i


@wp.kernel(enable_backward=False)
def diffusion_operator_kernel(D: wp.array3d(dtype=wp.vec3), sig_a: wp.array3d(dtype=wp.vec3),
                              q0: wp.array3d(dtype=wp.vec3), gw: wp.vec3, h: wp.vec3, ch: int,
                              diag: wp.array(dtype=wp.float64), cx: wp.array(dtype=wp.float64),
                              cy: wp.array(dtype=wp.float64), cz: wp.array(dtype=wp.float64),
                              b: wp.array(dtype=wp.float64)):
    """Row of cell ``(k, j, i)``, channel ``ch`` (``cpu_reference.diffusion.diffusion_operator``):
    the diagonal, the right-hand side and the conductance ``D_f / h^2`` of the
    face to the next cell along x, y and z (0 at the border); ``gw = g w_l``."""
    k, j, i = wp.tid()
    nz, ny, nx = D.shape[0], D.shape[1], D.shape[2]
    row = cell_index(k, j, i, ny, nx)
    Di = D[k, j, i][ch]
    qi = q0[k, j, i][ch]
    dg = float(sig_a[k, j, i][ch])
    rhs = float(qi)
    up = wp.vec3(0.0, 0.0, 0.0)
    for f in range(6):
        axis = f // 2
        sign = 2 * (f % 2) - 1                      # -1: the lower face, +1: the upper
        ii, jj, kk = i, j, k
        if axis == 0:
            ii = i + sign
        if axis == 1:
            jj = j + sign
        if axis == 2:
            kk = k + sign
        ha = h[axis]
        if ii < 0 or ii >= nx or jj < 0 or jj >= ny or kk < 0 or kk >= nz:
            ab = 2.0 * Di / ha
            den = (2.0 * ab + 1.0) * ha
            dg += ab / den
            rhs -= 3.0 * Di * float(sign) * qi * gw[axis] / den
        else:
            Df = 0.5 * (Di + D[kk, jj, ii][ch])
            c = Df / (ha * ha)
            dg += c
            rhs -= float(sign) * 3.0 * Df * 0.5 * (qi + q0[kk, jj, ii][ch]) * gw[axis] / ha
            if sign > 0:
                up[axis] = c
    diag[row] = wp.float64(dg)
    cx[row] = wp.float64(up[0])
    cy[row] = wp.float64(up[1])
    cz[row] = wp.float64(up[2])
    b[row] = wp.float64(rhs)


@wp.func
def apply(x: wp.array(dtype=wp.float64), diag: wp.array(dtype=wp.float64),
          cx: wp.array(dtype=wp.float64), cy: wp.array(dtype=wp.float64),
          cz: wp.array(dtype=wp.float64), k: int, j: int, i: int, nz: int, ny: int, nx: int):
    """``(A x)`` at cell ``(k, j, i)``: the diagonal less the six conductances."""
    r = cell_index(k, j, i, ny, nx)
    y = diag[r] * x[r]
    if i + 1 < nx:
        y -= cx[r] * x[r + 1]
    if i > 0:
        y -= cx[r - 1] * x[r - 1]
    if j + 1 < ny:
        y -= cy[r] * x[r + nx]
    if j > 0:
        y -= cy[r - nx] * x[r - nx]
    if k + 1 < nz:
        y -= cz[r] * x[r + ny * nx]
    if k > 0:
        y -= cz[r - ny * nx] * x[r - ny * nx]
    return y


# The kernels below run one thread per ``span`` consecutive cells (1 on CUDA,
# a grid row on the CPU device, where a thread is a core), in blocks of
# ``wp.block_dim()`` threads (``wp.launch_tiled``; one thread a block on the
# CPU device). Each
# block leaves its share of a dot product in ``part[q, block]`` (a tile sum),
# and ``sum_kernel`` adds the blocks, in a fixed order per device: the sums are
# deterministic, with no atomics (Warp's CPU atomics cost 15 ms a launch on a
# 32^3 grid). One thread per grid row, as before, left a 32^3 solve 1,024
# threads and a one-thread sum: 0.26 ms an iteration on an H200.


@wp.func
def next_cell(k: int, j: int, i: int, ny: int, nx: int):
    """The flat order's next cell after ``(k, j, i)``."""
    i += 1
    if i == nx:
        i = 0
        j += 1
        if j == ny:
            j = 0
            k += 1
    return k, j, i


def cg_kernels(tiled: bool) -> dict:
    """The per-cell kernels, their block shares summed by a tile sum
    (``tiled``, CUDA) or stored as they are (the CPU device's one-thread blocks)."""
    return {**_operator_kernels(tiled), **_update_kernels(tiled)}


@build_once
def make_block_share(tiled: bool):
    @wp.func
    def block_share(part: wp.array2d(dtype=wp.float64), q: int, blk: int, v: wp.float64):
        """``part[q, blk]``: the sum of ``v`` over the block's threads."""
        if wp.static(tiled):
            wp.tile_store(part[q], wp.tile_sum(wp.tile(v)), offset=blk)
        else:
            part[q, blk] = v

    return block_share


@build_once
def _operator_kernels(tiled: bool) -> dict:
    """``residual`` (the start of a solve) and ``matvec``."""
    block_share = make_block_share(tiled)

    @wp.kernel(enable_backward=False)
    def residual_kernel(x: wp.array(dtype=wp.float64), b: wp.array(dtype=wp.float64),
                        diag: wp.array(dtype=wp.float64), cx: wp.array(dtype=wp.float64),
                        cy: wp.array(dtype=wp.float64), cz: wp.array(dtype=wp.float64),
                        nz: int, ny: int, nx: int, r: wp.array(dtype=wp.float64),
                        z: wp.array(dtype=wp.float64), p: wp.array(dtype=wp.float64),
                        part: wp.array2d(dtype=wp.float64), span: int):
        """``r = b - A x``, ``z = p = r / diag``; the block's ``b . b``
        (``part[0]``), ``r . z`` (``part[2]``) and ``r . r`` (``part[3]``)."""
        blk, lane = wp.tid()
        n0 = (blk * wp.block_dim() + lane) * span
        bb = wp.float64(0.0)
        rz = wp.float64(0.0)
        rr = wp.float64(0.0)
        k, j, i = n0 // (ny * nx), (n0 // nx) % ny, n0 % nx
        for n in range(n0, wp.min(n0 + span, nz * ny * nx)):
            rv = b[n] - apply(x, diag, cx, cy, cz, k, j, i, nz, ny, nx)
            zv = rv / diag[n]
            r[n] = rv
            z[n] = zv
            p[n] = zv
            bb += b[n] * b[n]
            rz += rv * zv
            rr += rv * rv
            k, j, i = next_cell(k, j, i, ny, nx)
        block_share(part, 0, blk, bb)
        block_share(part, 1, blk, wp.float64(0.0))
        block_share(part, 2, blk, rz)
        block_share(part, 3, blk, rr)

    @wp.kernel(enable_backward=False)
    def matvec_kernel(p: wp.array(dtype=wp.float64), diag: wp.array(dtype=wp.float64),
                      cx: wp.array(dtype=wp.float64), cy: wp.array(dtype=wp.float64),
                      cz: wp.array(dtype=wp.float64), nz: int, ny: int, nx: int,
                      Ap: wp.array(dtype=wp.float64), part: wp.array2d(dtype=wp.float64),
                      span: int):
        """``Ap = A p``; the block's ``p . Ap`` (``part[1]``)."""
        blk, lane = wp.tid()
        n0 = (blk * wp.block_dim() + lane) * span
        acc = wp.float64(0.0)
        k, j, i = n0 // (ny * nx), (n0 // nx) % ny, n0 % nx
        for n in range(n0, wp.min(n0 + span, nz * ny * nx)):
            v = apply(p, diag, cx, cy, cz, k, j, i, nz, ny, nx)
            Ap[n] = v
            acc += p[n] * v
            k, j, i = next_cell(k, j, i, ny, nx)
        block_share(part, 1, blk, acc)

    return dict(residual=residual_kernel, matvec=matvec_kernel)


@build_once
def _update_kernels(tiled: bool) -> dict:
    """``update`` (x, r and z of an iteration) and ``sum`` (the blocks' shares)."""
    block_share = make_block_share(tiled)

    @wp.kernel(enable_backward=False)
    def update_kernel(p: wp.array(dtype=wp.float64), Ap: wp.array(dtype=wp.float64),
                      diag: wp.array(dtype=wp.float64), N: int,
                      x: wp.array(dtype=wp.float64), r: wp.array(dtype=wp.float64),
                      z: wp.array(dtype=wp.float64), s: wp.array(dtype=wp.float64),
                      part: wp.array2d(dtype=wp.float64), span: int):
        """``x += alpha p``, ``r -= alpha Ap``, ``z = r / diag`` with ``alpha =
        s[0] / s[1]``; the block's new ``r . z`` and ``r . r``."""
        blk, lane = wp.tid()
        n0 = (blk * wp.block_dim() + lane) * span
        alpha = wp.float64(0.0)
        if s[1] > wp.float64(0.0):
            alpha = s[0] / s[1]
        rz = wp.float64(0.0)
        rr = wp.float64(0.0)
        for n in range(n0, wp.min(n0 + span, N)):
            x[n] = x[n] + alpha * p[n]
            rv = r[n] - alpha * Ap[n]
            zv = rv / diag[n]
            r[n] = rv
            z[n] = zv
            rz += rv * zv
            rr += rv * rv
        block_share(part, 2, blk, rz)
        block_share(part, 3, blk, rr)

    @wp.kernel(enable_backward=False)
    def sum_kernel(part: wp.array2d(dtype=wp.float64), first: int, last: int,
                   s: wp.array(dtype=wp.float64)):
        """``s[q] = sum of part[q]`` for ``first <= q <= last``: one block,
        each thread a strided share, then the block's sum."""
        _, lane = wp.tid()
        for q in range(first, last + 1):
            acc = wp.float64(0.0)
            n = lane
            while n < part.shape[1]:
                acc += part[q, n]
                n += wp.block_dim()
            if wp.static(tiled):
                wp.tile_store(s, wp.tile_sum(wp.tile(acc)), offset=q)
            else:
                s[q] = acc

    return dict(update=update_kernel, sum=sum_kernel)


@wp.kernel(enable_backward=False)
def direction_kernel(z: wp.array(dtype=wp.float64), p: wp.array(dtype=wp.float64),
                     s: wp.array(dtype=wp.float64)):
    """``p = z + beta p`` with ``beta = s[2] / s[0]``."""
    n = wp.tid()
    beta = wp.float64(0.0)
    if s[0] > wp.float64(0.0):
        beta = s[2] / s[0]
    p[n] = z[n] + beta * p[n]


@wp.kernel(enable_backward=False)
def roll_kernel(s: wp.array(dtype=wp.float64)):
    """Each iteration's start: the last ``r . z`` moves to ``s[0]``."""
    s[0] = s[2]


class PCG:
    """The workspace of one grid's solves on ``device``: the operator's rows
    (``diag``, ``cx``, ``cy``, ``cz``, ``b``, filled by
    :func:`diffusion_operator_kernel`), the CG vectors and the warm start
    ``x``, made once, so that every solve of a light (each channel, each outer
    step) launches into the same arrays. On CUDA a block of
    :data:`CHECK_EVERY` iterations is captured once as a graph and replayed:
    sixty launches become one, the host's launch cost being most of a solve on
    a coarse grid."""

    def __init__(self, shape, device: str):
        self.shape, self.device = tuple(int(v) for v in shape), device
        nz, ny, nx = self.shape
        N = nz * ny * nx
        vec = lambda: wp.zeros(N, dtype=wp.float64, device=device)  # noqa: E731
        self.diag, self.cx, self.cy, self.cz, self.b = (vec() for _ in range(5))
        self.r, self.z, self.p, self.Ap, self.x = (vec() for _ in range(5))
        cuda = wp.get_device(device).is_cuda
        self.block = BLOCK if cuda else 1          # the CPU device's tiles are one thread
        self.kernels = cg_kernels(cuda)
        self.span = 1 if cuda else nx              # cells a thread
        threads = math.ceil(N / self.span)
        self.blocks = math.ceil(threads / self.block)
        self.s = wp.zeros(4, dtype=wp.float64, device=device)
        self.part = wp.zeros((4, self.blocks), dtype=wp.float64, device=device)
        self.graph = None
        self.use_graph = cuda

    @property
    def op(self):
        return (self.diag, self.cx, self.cy, self.cz)

    def _start(self) -> tuple[float, float]:
        """``r = b - A x`` and its norm, with ``||b||``: ``(||r||, ||b||)``."""
        nz, ny, nx = self.shape
        self._cells("residual", [self.x, self.b, *self.op, nz, ny, nx, self.r, self.z,
                                 self.p, self.part])
        self._sum(0, 3)
        s = self.s.numpy()
        return math.sqrt(max(float(s[3]), 0.0)), math.sqrt(max(float(s[0]), 0.0))

    def _block(self) -> None:
        """:data:`CHECK_EVERY` iterations, every scalar on the device."""
        nz, ny, nx = self.shape
        dev, N = self.device, nz * ny * nx
        for _ in range(CHECK_EVERY):
            wp.launch(roll_kernel, dim=1, device=dev, inputs=[self.s])
            self._cells("matvec", [self.p, *self.op, nz, ny, nx, self.Ap, self.part])
            self._sum(1, 1)
            self._cells("update", [self.p, self.Ap, self.diag, N, self.x, self.r, self.z,
                                   self.s, self.part])
            self._sum(2, 3)
            wp.launch(direction_kernel, dim=N, device=dev, inputs=[self.z, self.p, self.s])

    def _cells(self, name: str, inputs) -> None:
        """The kernel ``name`` over every cell, in blocks of :attr:`block` threads."""
        wp.launch_tiled(self.kernels[name], dim=[self.blocks], inputs=inputs + [self.span],
                        block_dim=self.block, device=self.device)

    def _sum(self, first: int, last: int) -> None:
        wp.launch_tiled(self.kernels["sum"], dim=[1], inputs=[self.part, first, last, self.s],
                        block_dim=self.block, device=self.device)

    def _run_block(self) -> None:
        if not self.use_graph:
            self._block()
            return
        if self.graph is None:
            with wp.ScopedCapture(device=self.device) as cap:
                self._block()
            self.graph = cap.graph
        wp.capture_launch(self.graph)

    def solve(self, rtol: float, maxiter: int) -> tuple[int, float]:
        """Solve ``A x = b`` from ``x`` in place until ``||b - A x|| <= rtol
        ||b||`` (checked every :data:`CHECK_EVERY` iterations); returns
        ``(iterations, relative residual)``."""
        rn, bn = self._start()
        if bn == 0.0:
            self.x.zero_()
            return 0, 0.0
        res, it = rn / bn, 0
        while res > rtol and it < maxiter:
            self._run_block()
            it += CHECK_EVERY
            res = math.sqrt(max(float(self.s.numpy()[3]), 0.0)) / bn
        return it, res
