"""The build's check of a medium's extinction, reduced on the device it was
uploaded to (the twin of :func:`volgi.medium.check_extinction` and of the
medium's ``sigma_t_max`` and ``sigma_t_mean``).

A 512^3 grid is half a gigabyte: the host's checks (finite, non-negative, the
maximum, the mean of the voxels that hold medium) are four passes over it, and
cost a GPU build several times its upload. On the device they are one pass,
read once by the thread grid in strides (each thread a coalesced column of
the flattened array, one atomic per statistic per thread).
"""
from __future__ import annotations

from volgi.errors import MethodError
from volgi.medium import GridMedium, extinction_message

from .device import init_warp

wp = init_warp()

#: threads of the reduction (each strides over the flattened grid)
THREADS = 1 << 16


@wp.kernel(enable_backward=False)
def extinction_stats_kernel(sig: wp.array(dtype=float), n: int, stride: int,
                            counts: wp.array(dtype=wp.int64), lo_hi: wp.array(dtype=float),
                            total: wp.array(dtype=wp.float64)):
    """``counts``: NaN, inf, negative and non-zero voxels; ``lo_hi``: the
    finite minimum and maximum; ``total``: the sum of the positive voxels."""
    t = wp.tid()
    nan = wp.int64(0)
    inf = wp.int64(0)
    neg = wp.int64(0)
    nz = wp.int64(0)
    lo = float(3.0e38)
    hi = float(-3.0e38)
    s = wp.float64(0.0)
    i = t
    while i < n:
        v = sig[i]
        if wp.isnan(v):
            nan += wp.int64(1)
        elif wp.isinf(v):
            inf += wp.int64(1)
        else:
            lo = wp.min(lo, v)
            hi = wp.max(hi, v)
            if v < 0.0:
                neg += wp.int64(1)
            elif v > 0.0:
                nz += wp.int64(1)
                s += wp.float64(v)
        i += stride
    wp.atomic_add(counts, 0, nan)
    wp.atomic_add(counts, 1, inf)
    wp.atomic_add(counts, 2, neg)
    wp.atomic_add(counts, 3, nz)
    wp.atomic_min(lo_hi, 0, lo)
    wp.atomic_max(lo_hi, 1, hi)
    wp.atomic_add(total, 0, s)


def extinction_stats(sigma) -> dict:
    """The statistics of :func:`extinction_stats_kernel` for the device array
    ``sigma`` (any shape, contiguous), read back as one small dict."""
    flat = sigma.flatten()
    n, dev = int(flat.size), sigma.device
    counts = wp.zeros(4, dtype=wp.int64, device=dev)
    lo_hi = wp.array([3.0e38, -3.0e38], dtype=float, device=dev)
    total = wp.zeros(1, dtype=wp.float64, device=dev)
    if n:
        wp.launch(extinction_stats_kernel, dim=min(THREADS, n), device=dev,
                  inputs=[flat, n, min(THREADS, n), counts, lo_hi, total])
    (nan, inf, neg, nz), (lo, hi) = counts.numpy().tolist(), lo_hi.numpy().tolist()
    return dict(nan=nan, inf=inf, negative=neg, nonzero=nz, minimum=lo if n else 0.0,
                maximum=hi if n else 0.0, total=float(total.numpy()[0]))


def check_on_device(medium: GridMedium, sigma) -> float:
    """Refuse ``medium`` as :func:`volgi.medium.check_extinction` does, from
    its uploaded extinction ``sigma``, and keep its ``sigma_t_max`` and
    ``sigma_t_mean`` on it (the host's passes are then never made). Returns
    the achromatic maximum (the kernels' ``MediumGrid.sigma_t_max``)."""
    st = extinction_stats(sigma)
    if st["nan"] or st["inf"] or st["negative"]:
        raise MethodError(extinction_message("medium.sigma_t", "extinction", st["nan"],
                                             st["inf"], st["minimum"], st["negative"]))
    scale = max(medium.extinction)
    hi = max(st["maximum"], 0.0)
    medium.__dict__.setdefault("sigma_t_max", float(hi) * scale if sigma.size else 0.0)
    mean = st["total"] / st["nonzero"] * scale if st["nonzero"] else 0.0
    medium.__dict__.setdefault("sigma_t_mean", float(mean))
    return float(hi)
