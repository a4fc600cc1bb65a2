"""Kernel version 3, direct light: the light pass as a scan along each light ray.

The direct light reaching slice ``i`` of texel ``q``'s light ray is a fold of
per-slice factors, ``D_i = prod_{j < i} (1 - alpha_j)`` (and ``octaves``' optical
depth ``tau_i = sum_{j < i} sigma_t ds``): the factors of different slices are
independent, only their fold is sequential. Version 2 walks each ray in one
thread (``R*R`` threads, ``N`` dependent steps each: latency-bound at 65k
threads). Here each ray's slots are cut into chunks of ``L`` slices:

1. ``light_chunk_totals_kernel`` (``C x Q`` threads): the fold of each chunk
   alone (``light_step`` from the identity, ``light_identity``);
2. ``light_chunk_scan_kernel`` (``C x Q`` threads): the fold of the totals of
   the chunks before (``light_combine``, at most ``C - 1`` of them), then the
   chunk again from that prefix, writing slot ``i`` of the light volume before
   slice ``i``'s step, as the sweep does.

Every sample's factor is formed as version 2 forms it (same ``light_step``:
``1 - alpha`` with ``alpha = -expm1(-sigma_t ds)``, not ``exp(-tau)``); only the
product (or sum) is reassociated: ``(T_0 T_1 ... T_{c-1}) f_{cL} ...`` for
``((f_0 f_1) f_2) ...``. Each order is within ``(n - 1) u`` relative of the exact
product of the float32 factors (``u = 2^-24``, ``n`` factors; for sums of
non-negative terms, of the exact sum), so version 3 and version 2 differ by at
most ``2 (n - 1) u |D|`` (``tests/test_light_scan.py`` checks that bound).
With ``C = 1`` the scan is the sweep, bit for bit.

Both kernels sample the extinction once per (slice, texel); the chunk totals are
not stored (``C x Q`` vec3), so the light volume is written once and the
samples are taken twice (cached reads of the volume instead of a second
``(N + 1) R R`` buffer).
"""
import math

from .device import init_warp
from .frame import LightTexels
from .geometry import FrameConsts, slice_offset
from .kernel_spec import KernelSpec, build_once
from .sampling import sample_sigma, store

wp = init_warp()

#: threads the scan aims for (an H100 holds 132 x 2048 resident): chunks per ray
#: = this over the texel count, so that every slice of every texel is in flight
SCAN_THREADS = 1 << 20


def scan_chunk(n_slots: int, n_texels: int, threads: int = SCAN_THREADS) -> int:
    """Slices per chunk ``L`` for ``n_slots`` slots and ``n_texels`` rays: about
    ``threads`` threads in all, at least one slice per chunk."""
    chunks = max(1, min(n_slots, -(-threads // max(n_texels, 1))))
    return max(1, -(-n_slots // chunks))


def n_chunks(n_slots: int, chunk: int) -> int:
    return int(math.ceil(n_slots / chunk))


@build_once
def make_light_chunk_totals_kernel(k: KernelSpec):
    """Build ``light_chunk_totals_kernel``: the fold of each chunk of slices."""
    light_step, light_identity, _ = k.light_model.light_step(k)

    @wp.kernel(enable_backward=False, module="unique")
    def light_chunk_totals_kernel(fcs: wp.array(dtype=FrameConsts), sigma: k.sigma_type,
                                  tex: LightTexels, n_slots: int, chunk: int,
                                  totals: wp.array2d(dtype=wp.vec3)):
        """Thread ``(c, q)``: the light pass of slices ``c L .. (c + 1) L - 1``
        of texel ``q``'s ray, from the identity (slices outside the ray's range
        in the box pass the light unchanged)."""
        c, q = wp.tid()
        fc = fcs[0]
        rng = tex.slice_range[q]
        g0 = tex.g0[q]
        gs = tex.gs[q]
        acc = light_identity()
        lo = wp.max(c * chunk, rng[0])
        hi = wp.min(wp.min((c + 1) * chunk, n_slots) - 1, rng[1])
        for i in range(lo, hi + 1):
            g = g0 + float(slice_offset(fc, i)) * gs
            acc = light_step(fc, acc, sample_sigma(sigma, g[0], g[1], g[2]))
        totals[c, q] = acc

    return light_chunk_totals_kernel


@build_once
def make_light_chunk_scan_kernel(k: KernelSpec):
    """Build ``light_chunk_scan_kernel``: every slot of the light volume."""
    LDT, CH = k.light_dtype, k.light_channels
    light_step, light_identity, light_combine = k.light_model.light_step(k)

    @wp.kernel(enable_backward=False, module="unique")
    def light_chunk_scan_kernel(fcs: wp.array(dtype=FrameConsts), sigma: k.sigma_type,
                                tex: LightTexels, chunk: int,
                                totals: wp.array2d(dtype=wp.vec3), D: wp.array3d(dtype=LDT)):
        """Thread ``(c, q)``: the light entering chunk ``c`` (the totals of
        chunks ``0 .. c - 1`` combined in order), then slots ``c L .. (c + 1)
        L - 1`` of ``D`` (slot ``i``: the light reaching slice ``i``)."""
        c, q = wp.tid()
        fc = fcs[0]
        rng = tex.slice_range[q]
        g0 = tex.g0[q]
        gs = tex.gs[q]
        acc = light_identity()
        for j in range(c):
            acc = light_combine(acc, totals[j, q])
        for i in range(c * chunk, wp.min((c + 1) * chunk, D.shape[0])):
            for ch in range(wp.static(CH)):
                store(D, i, q, ch, acc[ch])
            if i >= rng[0] and i <= rng[1]:
                g = g0 + float(slice_offset(fc, i)) * gs
                acc = light_step(fc, acc, sample_sigma(sigma, g[0], g[1], g[2]))

    return light_chunk_scan_kernel


class LightScan:
    """The two launches of the scan for one renderer's light volume ``D``
    (``(N + 1, Q, C)``), with its ``(C, Q)`` chunk totals; ``chunk``: slices
    per chunk (None: :func:`scan_chunk` on CUDA; one chunk per ray on the cpu
    device, whose few cores the texels alone keep busy: the sweep's order)."""

    def __init__(self, k: KernelSpec, n_slots: int, n_texels: int, device: str, chunk=None):
        if chunk is None:
            chunk = scan_chunk(n_slots, n_texels) if wp.get_device(device).is_cuda else n_slots
        self.chunk = int(chunk)
        self.C, self.Q, self.n_slots, self.device = n_chunks(n_slots, self.chunk), n_texels, \
            n_slots, device
        self.totals = wp.zeros((self.C, self.Q), dtype=wp.vec3, device=device)   # (C, Q)
        self.kernels = (make_light_chunk_totals_kernel(k), make_light_chunk_scan_kernel(k))

    @property
    def launches(self) -> int:
        return 2 if self.C > 1 else 1      # one chunk: no totals to combine, the sweep

    def launch(self, fcs, sigma, texels, D):
        totals_k, scan_k = self.kernels
        if self.C > 1:
            wp.launch(totals_k, dim=(self.C, self.Q), device=self.device,
                      inputs=[fcs, sigma, texels, self.n_slots, self.chunk, self.totals])
        wp.launch(scan_k, dim=(self.C, self.Q), device=self.device,
                  inputs=[fcs, sigma, texels, self.chunk, self.totals, D])
