"""Kernel version 3, ``two_stream``: the adding method's two sweeps as chunked scans.

Version 2 solves each light ray in one thread (:func:`gpu_warp.two_stream.make_solve_two_stream`):
a sweep with the light, ``(U, Rt) <- adding_down(U, Rt; layer i)``, and one
against it, ``F- <- adding_up(F-; layer i, U_i, Rt_i)``, ``N`` dependent steps
each, ``R*R`` threads (latency-bound). Both sweeps are folds of associative
operators, so each ray's slots are cut into chunks of ``L`` slices as
:mod:`gpu_warp.light_scan` cuts the direct light's, in three ``C x Q`` launches:

1. ``down_totals_kernel``: each chunk as one layer of the adding method, the
   star product of its slices (reflectance from above and below, transmittance,
   the light its sources send up out of its top and down out of its bottom)
   with the light entering it taken as 1, and the products of ``1 - alpha`` and
   ``1 - alpha'`` across it;
2. ``down_scan_kernel``: the state ``(U, Rt, D', D)`` entering chunk ``c`` (the
   totals of chunks ``0 .. c - 1`` applied in order, their sources scaled by the
   direct light reaching them), then the chunk again with ``adding_down``,
   writing the slots version 2's first sweep writes; on the way, the chunk's map
   of the second sweep, ``F-(top) = a F-(bottom) + b``, affine maps composed top
   down (``a <- a T_i / (1 - R_i Rt_i)``, ``b <- b + a X_i / (1 - R_i Rt_i)``), from
   the ``U_i``, ``Rt_i`` it has just formed: the second sweep's totals need no pass
   of their own over the light volume;
3. ``up_scan_kernel``: ``F-`` leaving the bottom of chunk ``c`` (the maps of the
   chunks below it applied to ``F-_N = 0``), then the chunk with ``adding_up``.

With one chunk (``C = 1``, launches 2 and 3 alone, nothing folded) this is
version 2's solve, bit for bit. With more, every slice's ``R``, ``T`` and
sources are formed as version 2 forms them; only their composition is
regrouped (the star product is associative in exact arithmetic, also while
the ``MIN_ESCAPE`` cap on ``1 - R Rt`` is inactive, i.e. everywhere but where
two nearly lossless, optically huge stacks meet and ``T`` underflows anyway).
``tests/test_two_stream_scan.py`` derives and checks the bound.
"""
from .device import init_warp
from .frame import LightTexels
from .geometry import FrameConsts
from .kernel_spec import KernelSpec, ModelParams, build_once
from .light_scan import n_chunks, scan_chunk
from .medium_grid import MediumGrid
from .sampling import make_load_light, store
from .two_stream import MIN_ESCAPE, adding_down, adding_up, make_two_stream_layer

wp = init_warp()

#: vec3 slots of a chunk of the first sweep: reflectance from above and from
#: below, transmittance, sources out of the top and out of the bottom,
#: products of 1 - alpha' and 1 - alpha
DOWN_FIELDS = 7
#: vec3 slots of a chunk of the second sweep: a, b of ``F -> a F + b``
UP_FIELDS = 2


@wp.func
def add_layer(Ra: wp.vec3, Rb: wp.vec3, Tc: wp.vec3, Eu: wp.vec3, Ed: wp.vec3,
              R: wp.vec3, T: wp.vec3, sc: wp.vec3, back: float):
    """The star product of a stack (above) with one slice (below) whose sources
    sit on its top face (``sc (1 - back)`` down into it, ``sc back`` up)."""
    ra, rb, tc, eu, ed = wp.vec3(Ra), wp.vec3(Rb), wp.vec3(Tc), wp.vec3(Eu), wp.vec3(Ed)
    for c in range(3):
        sd = sc[c] * (1.0 - back)
        eu_l = R[c] * sd + sc[c] * back
        ed_l = T[c] * sd
        inv = 1.0 / wp.max(1.0 - Rb[c] * R[c], MIN_ESCAPE)
        ra[c] = Ra[c] + Tc[c] * Tc[c] * R[c] * inv
        eu[c] = Eu[c] + Tc[c] * (R[c] * Ed[c] + eu_l) * inv
        ed[c] = ed_l + T[c] * (Ed[c] + Rb[c] * eu_l) * inv
        rb[c] = R[c] + T[c] * T[c] * Rb[c] * inv
        tc[c] = Tc[c] * T[c] * inv
    return ra, rb, tc, eu, ed


@wp.func
def apply_down(U: wp.vec3, Rt: wp.vec3, Dp: wp.vec3, tot: wp.array3d(dtype=wp.vec3),
               j: int, q: int):
    """The first sweep's state after chunk ``j`` (its total ``tot[j, q]``; its
    sources, formed for unit light entering it, scaled by ``Dp``)."""
    Ra = tot[j, q, 0]
    Rb = tot[j, q, 1]
    Tc = tot[j, q, 2]
    Eu = tot[j, q, 3]
    Ed = tot[j, q, 4]
    U2 = wp.vec3(0.0)
    Rt2 = wp.vec3(0.0)
    for c in range(3):
        inv = 1.0 / wp.max(1.0 - Rt[c] * Ra[c], MIN_ESCAPE)
        U2[c] = Dp[c] * Ed[c] + Tc[c] * (U[c] + Rt[c] * (Dp[c] * Eu[c])) * inv
        Rt2[c] = Rb[c] + Tc[c] * Tc[c] * Rt[c] * inv
    return U2, Rt2


@build_once
def make_down_totals_kernel(k: KernelSpec):
    """Build ``down_totals_kernel`` (launch 1)."""
    layer = make_two_stream_layer(k)

    @wp.kernel(enable_backward=False, module="unique")
    def down_totals_kernel(fcs: wp.array(dtype=FrameConsts), sigma: k.sigma_type,
                           medium: MediumGrid, tex: LightTexels,
                           models: wp.array(dtype=ModelParams), n: int, chunk: int,
                           tot: wp.array3d(dtype=wp.vec3)):
        """Thread ``(c, q)``: slices ``c L .. (c + 1) L - 1`` of texel ``q``'s
        ray as one layer, lit by unit direct light."""
        c, q = wp.tid()
        fc = fcs[0]
        mp = models[0]
        Ra = wp.vec3(0.0)
        Rb = wp.vec3(0.0)
        Eu = wp.vec3(0.0)
        Ed = wp.vec3(0.0)
        Tc = wp.vec3(1.0)
        Dp = wp.vec3(1.0)
        Dv = wp.vec3(1.0)
        for i in range(c * chunk, wp.min((c + 1) * chunk, n)):
            alpha, alpha_p, R, T, sc, alb_p = layer(fc, mp, sigma, medium, tex, q, i, Dp)
            Ra, Rb, Tc, Eu, Ed = add_layer(Ra, Rb, Tc, Eu, Ed, R, T, sc, mp.back)
            Dp = wp.cw_mul(Dp, wp.vec3(1.0) - alpha_p)
            Dv = wp.cw_mul(Dv, wp.vec3(1.0) - alpha)
        tot[c, q, 0] = Ra
        tot[c, q, 1] = Rb
        tot[c, q, 2] = Tc
        tot[c, q, 3] = Eu
        tot[c, q, 4] = Ed
        tot[c, q, 5] = Dp
        tot[c, q, 6] = Dv

    return down_totals_kernel


@wp.func
def up_map(a: wp.vec3, b: wp.vec3, U: wp.vec3, Rt: wp.vec3, R: wp.vec3, T: wp.vec3,
           sc: wp.vec3, back: float):
    """The second sweep's map of a chunk, ``F(top) = a F(bottom) + b``, extended
    by the slice below it (``F -> (T F + X) / (1 - R Rt)``, ``adding_up``'s step)."""
    a2 = wp.vec3(0.0)
    b2 = wp.vec3(0.0)
    for c in range(3):
        inv = 1.0 / wp.max(1.0 - R[c] * Rt[c], MIN_ESCAPE)
        X = R[c] * (U[c] + sc[c] * (1.0 - back)) + sc[c] * back
        b2[c] = b[c] + a[c] * (X * inv)
        a2[c] = a[c] * T[c] * inv
    return a2, b2


@build_once
def make_down_scan_kernel(k: KernelSpec):
    """Build ``down_scan_kernel`` (launch 2): version 2's first sweep, chunk by
    chunk, and the chunk's map of the second sweep."""
    LDT, CH = k.light_dtype, k.light_channels
    layer = make_two_stream_layer(k)

    @wp.kernel(enable_backward=False, module="unique")
    def down_scan_kernel(fcs: wp.array(dtype=FrameConsts), sigma: k.sigma_type,
                         medium: MediumGrid, tex: LightTexels,
                         models: wp.array(dtype=ModelParams), chunk: int,
                         tot: wp.array3d(dtype=wp.vec3), D: wp.array3d(dtype=LDT),
                         I: wp.array3d(dtype=float), up: wp.array3d(dtype=wp.vec3)):
        """Thread ``(c, q)``: the state entering chunk ``c``, then slots ``c L ..
        (c + 1) L - 1``: ``D``, the peak ``D' - D``, ``U`` and ``Rt``; and
        ``F-`` at the chunk's top as ``a F- + b`` of ``F-`` at its bottom, each
        slice's sources formed from the light read back as the second sweep
        reads it (``(D' - D) + D``, rounded as stored)."""
        c, q = wp.tid()
        fc = fcs[0]
        mp = models[0]
        n = D.shape[0] - 1
        up0 = n + 1
        pk0 = 2 * (n + 1)
        U = wp.vec3(0.0)
        Rt = wp.vec3(0.0)
        Dp = wp.vec3(1.0)
        Dv = wp.vec3(1.0)
        for j in range(c):
            U, Rt = apply_down(U, Rt, Dp, tot, j, q)
            Dp = wp.cw_mul(Dp, tot[j, q, 5])
            Dv = wp.cw_mul(Dv, tot[j, q, 6])
        a = wp.vec3(1.0)
        b = wp.vec3(0.0)
        end = wp.min((c + 1) * chunk, n + 1)
        for i in range(c * chunk, end):
            pk = Dp - Dv
            for ch in range(3):
                I[i, q, ch] = U[ch]
                I[up0 + i, q, ch] = Rt[ch]
                I[pk0 + i, q, ch] = pk[ch]
            for ch in range(wp.static(CH)):
                store(D, i, q, ch, Dv[ch])
            if i < n:
                alpha, alpha_p, R, T, sc, alb_p = layer(fc, mp, sigma, medium, tex, q, i, Dp)
                Dvi = wp.vec3(Dv[0])
                if wp.static(CH == 3):
                    Dvi = Dv
                sc_up = wp.cw_mul(wp.cw_mul(alb_p, pk + Dvi), alpha_p)
                a, b = up_map(a, b, U, Rt, R, T, sc_up, mp.back)
                U, Rt = adding_down(U, Rt, R, T, sc, mp.back)
                Dp = wp.cw_mul(Dp, wp.vec3(1.0) - alpha_p)
                Dv = wp.cw_mul(Dv, wp.vec3(1.0) - alpha)
        if end == n + 1:
            for ch in range(3):
                I[up0 + n, q, ch] = 0.0     # nothing comes back from beyond the last slice
        up[c, q, 0] = a
        up[c, q, 1] = b

    return down_scan_kernel


@build_once
def make_up_layer(k: KernelSpec):
    """Build ``up_layer``: slice ``i``'s ``R``, ``T`` and sources as version 2's
    second sweep recomputes them (from the slots the first sweep wrote)."""
    LDT, CH = k.light_dtype, k.light_channels
    layer = make_two_stream_layer(k)
    load_light, load_light3 = make_load_light(CH), make_load_light(3)

    @wp.func
    def up_layer(fc: FrameConsts, mp: ModelParams, sigma: k.sigma_type, medium: MediumGrid,
                 tex: LightTexels, q: int, i: int, D: wp.array3d(dtype=LDT),
                 I: wp.array3d(dtype=float)):
        pk0 = 2 * D.shape[0]
        Dpi = load_light3(I, pk0 + i, q)
        Dvi = load_light(D, i, q)
        alpha, alpha_p, R, T, sc, alb_p = layer(fc, mp, sigma, medium, tex, q, i, Dpi + Dvi)
        return R, T, sc

    return up_layer


@build_once
def make_up_scan_kernel(k: KernelSpec):
    """Build ``up_scan_kernel`` (launch 3): version 2's second sweep, chunk by chunk."""
    LDT = k.light_dtype
    up_layer = make_up_layer(k)

    @wp.kernel(enable_backward=False, module="unique")
    def up_scan_kernel(fcs: wp.array(dtype=FrameConsts), sigma: k.sigma_type,
                       medium: MediumGrid, tex: LightTexels,
                       models: wp.array(dtype=ModelParams), chunk: int, n_chunk: int,
                       tot: wp.array3d(dtype=wp.vec3), D: wp.array3d(dtype=LDT),
                       I: wp.array3d(dtype=float)):
        """Thread ``(c, q)``: ``F-`` below chunk ``c`` (the chunks under it,
        bottom up, from ``F-_N = 0``), then its slices bottom up: the fluxes."""
        c, q = wp.tid()
        fc = fcs[0]
        mp = models[0]
        n = D.shape[0] - 1
        F = wp.vec3(0.0)
        for jj in range(n_chunk - 1 - c):
            j = n_chunk - 1 - jj
            F = wp.cw_mul(tot[j, q, 0], F) + tot[j, q, 1]
        lo = c * chunk
        hi = wp.min((c + 1) * chunk, n)
        for j in range(hi - lo):
            i = hi - 1 - j
            R, T, sc = up_layer(fc, mp, sigma, medium, tex, q, i, D, I)
            F = adding_up(I, q, i, n + 1, F, R, T, sc, mp.back)

    return up_scan_kernel


class TwoStreamScan:
    """The launches of the scan for renderer ``rd`` (its ``D`` and ``I``),
    with the chunk totals of both sweeps; ``chunk``: slices per chunk (None:
    :func:`gpu_warp.light_scan.scan_chunk` on CUDA; one chunk on the cpu
    device, whose few cores the texels alone keep busy: version 2's order)."""

    def __init__(self, rd, chunk=None):
        k, n1 = rd.spec, rd.n + 1
        if chunk is None:
            chunk = scan_chunk(n1, rd.Q) if wp.get_device(rd.device).is_cuda else n1
        self.rd, self.chunk = rd, int(chunk)
        self.C = n_chunks(n1, self.chunk)
        z = lambda *s: wp.zeros(s, dtype=wp.vec3, device=rd.device)  # noqa: E731
        folded = self.C > 1
        self.down = z(self.C, rd.Q, DOWN_FIELDS) if folded else z(1, 1, DOWN_FIELDS)
        self.up = z(self.C, rd.Q, UP_FIELDS) if folded else z(1, rd.Q, UP_FIELDS)
        self.kernels = (make_down_totals_kernel(k), make_down_scan_kernel(k),
                        make_up_scan_kernel(k))

    @property
    def launches(self) -> int:
        return 3 if self.C > 1 else 2      # one chunk: no totals, version 2's two sweeps

    def totals_bytes(self) -> int:
        """Bytes of the chunk totals, written once and read once (lower bound)."""
        return 0 if self.C == 1 else 2 * 12 * self.C * self.rd.Q * (DOWN_FIELDS + UP_FIELDS)

    def launch(self):
        rd = self.rd
        d_tot, d_scan, u_scan = self.kernels
        base = [rd.fcs, rd.sigma, rd.grid, rd.texels, rd.models]
        dim, dev = (self.C, rd.Q), rd.device
        if self.C > 1:
            wp.launch(d_tot, dim=dim, device=dev, inputs=base + [rd.n, self.chunk, self.down])
        wp.launch(d_scan, dim=dim, device=dev,
                  inputs=base + [self.chunk, self.down, rd.D, rd.I, self.up])
        wp.launch(u_scan, dim=dim, device=dev,
                  inputs=base + [self.chunk, self.C, self.up, rd.D, rd.I])
