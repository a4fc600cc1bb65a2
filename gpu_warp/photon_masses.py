"""The photon grid's cell masses on the device: ``int sigma_t dV`` per cell.

:func:`mass_grid_device` is the device twin of :func:`volgi.photon_grid.mass_grid`
(the same 1-D cell weights, applied axis by axis in float64), used by
:func:`gpu_warp.photon_grid.cell_masses` at a resident scene's build.
"""
from __future__ import annotations

import numpy as np

from volgi.medium import GridMedium
from volgi.photon_grid import _cell_weights

from .device import init_warp

wp = init_warp()


@wp.kernel(enable_backward=False)
def contract_sigma_kernel(src: wp.array3d(dtype=float), K: wp.array2d(dtype=wp.float64),
                          lo: wp.array(dtype=int), hi: wp.array(dtype=int),
                          out: wp.array3d(dtype=wp.float64)):
    """``out[c, p, q] = sum_i K[c, i] src[p, q, i]`` over the nonzero range of
    row ``c``: one axis of :func:`volgi.photon_grid.mass_grid`'s separable
    integral, the new axis put first (three passes give ``(gz, gy, gx)``)."""
    c, p, q = wp.tid()
    acc = wp.float64(0.0)
    for i in range(lo[c], hi[c]):
        acc += K[c, i] * wp.float64(src[p, q, i])
    out[c, p, q] = acc


@wp.kernel(enable_backward=False)
def contract_kernel(src: wp.array3d(dtype=wp.float64), K: wp.array2d(dtype=wp.float64),
                    lo: wp.array(dtype=int), hi: wp.array(dtype=int),
                    out: wp.array3d(dtype=wp.float64)):
    """:func:`contract_sigma_kernel` for the later passes (float64 input)."""
    c, p, q = wp.tid()
    acc = wp.float64(0.0)
    for i in range(lo[c], hi[c]):
        acc += K[c, i] * src[p, q, i]
    out[c, p, q] = acc


def mass_grid_device(medium: GridMedium, sigma, shape):
    """:func:`volgi.photon_grid.mass_grid` from the device extinction
    ``sigma``: the same 1-D cell weights (built from the shapes alone), applied
    axis by axis on the device in float64; ``(gz, gy, gx)`` float32."""
    dev = sigma.device
    ext = np.subtract(medium.box_max, medium.box_min).astype(np.float64)   # (x, y, z)
    src, kern = sigma, contract_sigma_kernel
    for axis in (2, 1, 0):                       # x, then y, then z: the last axis each time
        K = _cell_weights(int(sigma.shape[axis]), int(shape[axis]), float(ext[2 - axis]))
        nz = K != 0
        lo = np.where(nz.any(1), nz.argmax(1), 0).astype(np.int32)
        hi = np.where(nz.any(1), K.shape[1] - nz[:, ::-1].argmax(1), 0).astype(np.int32)
        out = wp.empty((K.shape[0], src.shape[0], src.shape[1]), dtype=wp.float64, device=dev)
        wp.launch(kern, dim=out.shape, device=dev,
                  inputs=[src, wp.array(K, dtype=wp.float64, device=dev),
                          wp.array(lo, dtype=int, device=dev), wp.array(hi, dtype=int, device=dev),
                          out])
        src, kern = out, contract_kernel
    return wp.array(src.numpy().astype(np.float32), dtype=float, device=dev)
