"""Kernel version 3 of ``two_stream`` (``gpu_warp/two_stream_scan.py``): the
adding method's two sweeps as chunked scans, against version 2's sequential
solve, on every Warp device (small sizes: 24^3, 24^2 light buffer, 16 slices).

What is compared: the direct light ``D`` of every slot and the three runs of
``I`` (``F+``, ``F-``, the forward peak), and the image.

- **One chunk** (``C = 1``): the scan's launches 2 and 3 alone, each the
  version-2 sweep with nothing folded in: bit for bit on the cpu device.
- **One slice per chunk** cannot be bit for bit: a chunk total applied to the
  first sweep's state is the star product ``U' = D' Ed + T (U + Rt D' Eu) /
  (1 - Rt Ra)`` with ``Ed = T S_down``, ``Eu = R S_down + S_up``, and the sweep's
  step is ``U' = T (U + S_down + Rt S_up) / (1 - R Rt)``: equal in exact
  arithmetic, rounded differently (writing the total in the step's form would
  divide by the chunk's transmittance, which underflows in a thick chunk). The
  products ``D`` and ``D'`` keep their order there: bit for bit.
- **Longer chunks**: the products ``D``, ``D'`` are the light-scan fold,
  reassociated: any order of a float32 product of ``n`` factors is within
  ``gamma_{n-1} = (n - 1) u / (1 - (n - 1) u)`` of the exact one (``u = 2^-24``;
  Higham, *Accuracy and Stability of Numerical Algorithms*, 3.1), two orders
  ``2 gamma_{N-1} |D|`` apart; the peak ``D' - D``, ``2 gamma_{N-1} (|D'| + |D|)``.

The fluxes (derived bound, first order). Both versions evaluate the same exact
function of the same float32 per-slice terms (``R``, ``T``, sources, ``1 - alpha'``:
the same ``two_stream_layer`` on the same samples). Every map either applies
to its carried state is non-expansive for physical layers (``R + T <= 1``,
``Rt <= 1``): the gain of ``U`` is ``T / (1 - R Rt) <= 1`` and of ``Rt`` is
``T^2 / (1 - R Rt)^2 <= 1``, since ``T <= 1 - R <= 1 - R Rt``; the second sweep's
gain ``T / (1 - R Rt)`` too; a chunk total is a physical layer, so the same
holds for it. An error made at one step is therefore not amplified later, and
each step makes at most ``K_STEP = 12`` roundings on the way to any output (the
step's products and sums, 8 in ``adding_down``'s ``U`` and 9 in the star product's
``Eu``, and ``R Rt``, ``1 - R Rt`` and its reciprocal) of relative size ``u`` on
terms within the flux scale. The scan forms the second sweep's sources from the
light read back as version 2 reads it, so the per-slice terms are the same floats. A slot's value passes through at most ``2 N`` steps per
sweep (its chunk's total, the totals applied, the chunk again) and two sweeps,
so each version is within ``gamma_{4 K_STEP N}`` of the flux scale of the exact
value and the two within ``2 gamma_{4 K_STEP N} max|F|`` (:func:`flux_bound`).
First order: it assumes ``1 - R Rt`` is not near the ``MIN_ESCAPE`` cap, where
the fold's associativity and this sensitivity argument end (two optically
huge, lossless stacks meeting, where ``T`` underflows). The extremes below
(a thick white slab, density x1e6 and x1e29, albedo 0 and 1) are held to it
all the same (on the cpu device the fluxes differ by at most about ``u`` of
their scale there), and to finite, non-negative volumes and the reference's
image tolerance.
"""
from dataclasses import replace

import numpy as np
import pytest

from volgi.closed_forms import slab_scene
from volgi.render import render

from gpu_warp.slicer import HalfAngleRenderer
from tests.test_calibration import TWO_STREAM_PHYSICAL
from tests.test_warp_slicer import DEVICES, SLICES, _scene, cloud, reference, tolerance

U32 = 2.0 ** -24
K_STEP = 12
CASES = ["two_stream_hg_chromatic_surface", "two_stream_schlick_albedo_ambient"]


def gamma(m: int) -> float:
    return m * U32 / (1.0 - m * U32)


def product_bound(n: int) -> float:
    """``2 gamma_{n-1}``: two orders of a float32 product of ``n`` factors."""
    return 2.0 * gamma(n - 1)


def flux_bound(n: int) -> float:
    """``2 gamma_{4 K_STEP n}``: two orders of the adding method's folds over
    ``n`` slices, relative to the flux scale (module docstring)."""
    return 2.0 * gamma(4 * K_STEP * n)


def renderers(scene, medium, device, chunk, params=None):
    """Version 2 and version 3 (``chunk`` slices per chunk) renderers, each
    rendered once; version 3's buffers poisoned first (every slot written)."""
    feats = render(scene, backend="warp-cpu", medium=medium, params=params).features
    rd2 = HalfAngleRenderer(scene, medium, "two_stream", device, feats, version=2, params=params)
    rd3 = HalfAngleRenderer(scene, medium, "two_stream", device, feats, version=3,
                            scan_chunk=chunk, params=params)
    rd3.D.fill_(float("nan"))
    rd3.I.fill_(float("nan"))
    img2, _ = rd2.render(scene)
    img3, _ = rd3.render(scene)
    return rd2, rd3, img2, img3


def runs(rd):
    """``D``, ``F+``, ``F-`` and the peak, each ``(N + 1, R, R, .)``."""
    D, I = rd.light_volume(), rd.indirect_volume()
    n1 = D.shape[0]
    return D, I[:n1], I[n1:2 * n1], I[2 * n1:]


def check_within_bounds(rd2, rd3, n):
    D2, down2, up2, pk2 = runs(rd2)
    D3, down3, up3, pk3 = runs(rd3)
    for v in (D3, down3, up3, pk3):
        assert np.all(np.isfinite(v)) and v.min() >= 0.0
    pb = product_bound(n)
    assert np.all(np.abs(D3 - D2) <= pb * np.abs(D2))
    dv = D2 if D2.shape[-1] == 3 else np.repeat(D2, 3, axis=-1)
    assert np.all(np.abs(pk3 - pk2) <= pb * (np.abs(pk2 + dv) + np.abs(dv)))
    scale = max(float(np.abs(down2).max()), float(np.abs(up2).max()))
    for a, b in ((down2, down3), (up2, up3)):
        err = float(np.abs(b - a).max())
        assert err <= flux_bound(n) * scale, f"{err:.3g} > {flux_bound(n) * scale:.3g}"


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("name", CASES)
def test_one_chunk_is_the_sequential_solve(device, name):
    """``C = 1``: two launches, version 2's sweeps, bit for bit on the cpu device."""
    scene, medium, _, _ = reference(name)
    rd2, rd3, img2, img3 = renderers(scene, medium, device, chunk=SLICES + 1)
    assert rd3.light_pass.scan.C == 1 and rd3.light_pass.launches() == 2
    if device == "cpu":
        for a, b in zip(runs(rd2), runs(rd3)):
            assert np.array_equal(a, b)
        assert np.array_equal(img2, img3)
    else:
        check_within_bounds(rd2, rd3, SLICES)


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("name", CASES)
@pytest.mark.parametrize("chunk", [1, 5])
def test_chunked_scan_within_derived_bound(device, name, chunk):
    """One slice per chunk (17 chunks) and five (four chunks of 17 slots, a
    partial last one): the volumes within the module's bounds of version 2's,
    the image within the reference's derived tolerance; ``D`` and the peak keep
    the sweep's order with one slice per chunk (bit for bit on the cpu device)."""
    scene, medium, _, r64 = reference(name)
    _, _, r32, _ = reference(name)
    rd2, rd3, img2, img3 = renderers(scene, medium, device, chunk=chunk)
    assert rd3.light_pass.scan.C == -(-(SLICES + 1) // chunk)
    assert rd3.light_pass.launches() == 3
    check_within_bounds(rd2, rd3, SLICES)
    if chunk == 1 and device == "cpu":
        for i in (0, 3):
            assert np.array_equal(runs(rd2)[i], runs(rd3)[i])
    assert np.abs(img3 - r32.image).max() <= tolerance(r32.image, r64.image)


def _check_extreme(sc, med, device, chunks, params=None):
    """Version 3 in ``chunks`` chunks of 5: every slot finite and non-negative
    and within the bounds of version 2's (which held here too, the cap
    notwithstanding), both versions' images within the reference's derived
    tolerance."""
    rd2, rd3, img2, img3 = renderers(sc, med, device, chunk=5, params=params)
    assert rd3.light_pass.scan.C == chunks
    check_within_bounds(rd2, rd3, sc.render.slices)
    for v in runs(rd3):
        assert np.all(np.isfinite(v)) and v.min() >= 0.0
    assert np.all(np.isfinite(img3))
    r32 = render(sc, "two_stream", "numpy", medium=med, params=params).image
    r64 = render(sc, "two_stream", "numpy", medium=med, params=params, precision="float64").image
    tol = tolerance(r32, r64)
    assert np.abs(img2 - r32).max() <= tol
    assert np.abs(img3 - r32).max() <= tol


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("scale", [1.0, 1e6, 1e29])
def test_thick_white_slab_is_finite(device, scale):
    """A white slab (albedo 1, optical depth 30 through 32 slices), its
    density x1e6 and x1e29, scanned in 7 chunks of 5 slots."""
    sc, med, *_ = slab_scene(tau=30.0 * scale, albedo=1.0, pixels=12, slices=32,
                             light_buffer=12, method="two_stream")
    _check_extreme(sc, med, device, 7, TWO_STREAM_PHYSICAL)


@pytest.mark.parametrize("device", DEVICES)
def test_black_and_white_cloud_x1e6_is_finite(device):
    """The cloud at density x1e6 with albedo 0 in one half and 1 in the other
    (a uniformly black medium has no light pass: nothing scatters), in four
    chunks; and the black slab, whose plan drops the light pass."""
    base = cloud("albedo")
    x = np.arange(base.sigma_t.shape[2])
    alb = np.zeros(base.sigma_t.shape + (3,), np.float32)
    alb[:, :, x >= x.size // 2] = 1.0
    med = replace(base, sigma_t=base.sigma_t * 1e6, albedo=alb)
    _check_extreme(_scene("two_stream"), med, device, 4)
    sc, black, *_ = slab_scene(tau=30.0e6, albedo=0.0, pixels=12, slices=32, light_buffer=12,
                               method="two_stream")
    feats = render(sc, backend="warp-cpu", medium=black).features
    rd3 = HalfAngleRenderer(sc, black, "two_stream", device, feats, version=3, scan_chunk=5)
    assert not rd3.spec.light and rd3.light_pass.scan is None
    assert np.all(np.isfinite(rd3.render(sc)[0]))
