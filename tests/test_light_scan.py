"""Kernel version 3 (``gpu_warp/light_scan.py``, ``gpu_warp/light_fused.py``)
against version 2 and the CPU reference, on every Warp device.

Version 3 forms every per-slice factor as version 2 does and only regroups
the fold along each light ray (the scan) or the order in which texels of a
slice are computed (the fused indirect pass), so:

- with one slice per chunk the scan multiplies (adds) the same factors in the
  same order as the sweep, and the fused pass evaluates the same functions on
  the same values: on the cpu device the light volumes are **bit-identical**
  to version 2's;
- with longer chunks the fold is reassociated. Any order of a float32 product
  of ``n`` factors (or sum of ``n`` non-negative terms) is within
  ``gamma_{n-1} = (n - 1) u / (1 - (n - 1) u)`` relative of the exact one
  (``u = 2^-24``; Higham, *Accuracy and Stability of Numerical Algorithms*,
  sections 3.1 and 4.2), so two orders differ by at most ``2 gamma_{n-1} |D|``
  with ``n`` the number of slices (:func:`reassociation_bound`). The indirect
  light is computed from the direct light (``multiple_ec``) with a gain at
  most ``gain albedo < 1`` per slice, so it is held to the same relative bound
  over the indirect buffer's scale, and the image to the derived tolerance of
  ``tests/test_warp_slicer.py`` against the float32 reference;
- float16 buffers round each stored value once in both versions: values that
  differ by the bound above can round to neighbouring float16 numbers, one
  float16 ulp (``2^-11`` relative) apart.

The identity the scan rests on, ``prod (1 - alpha_j) = exp(-sum tau_j)`` with
``alpha = 1 - exp(-tau)``, is checked on the reference in float64 (the
``shadowed`` light buffer against ``exp(-optical depth)`` of ``octaves`` on the
same frame) and on Warp's float32 volumes within the two stages' tolerances.
"""
import os
import subprocess
import sys

import numpy as np
import pytest

from volgi.models import model_params
from volgi.render import render

from gpu_warp.light_fused import REACH_MARGIN, FusedIndirect, halo_for
from gpu_warp.light_scan import SCAN_THREADS, n_chunks, scan_chunk
from gpu_warp.slicer import HalfAngleRenderer
from tests.test_warp_slicer import (CASES, DEVICES, F16_ULP, SLICES, _scene, reference,
                                    tolerance)

U32 = 2.0 ** -24
TINY_ABS = 2.0 ** -40          # products that underflow towards zero in both orders
#: the cases whose frame has a light volume (the shadow-volume baseline sweeps its own)
# two_stream solves each light ray whole: its own scan, tests/test_two_stream_scan.py
VOLUME_CASES = [n for n in CASES if n not in ("emission_absorption", "single", "shadow_volume")
                and not n.startswith("two_stream")]
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def reassociation_bound(n: int) -> float:
    """``2 gamma_{n-1}``: how far two orders of a float32 fold of ``n`` terms
    can be apart, relative to the result."""
    g = (n - 1) * U32
    return 2.0 * g / (1.0 - g)


def renderers(name, device, chunk, fuse=(4, 3), scene=None, precision="float32"):
    """Version 2 and version 3 renderers of case ``name``, both rendered once."""
    sc, medium, _, _ = reference(name)
    sc = (scene or sc).with_render(precision=precision)
    method = sc.render.method
    feats = render(sc, backend="warp-cpu", medium=medium).features
    rd2 = HalfAngleRenderer(sc, medium, method, device, feats, version=2)
    rd3 = HalfAngleRenderer(sc, medium, method, device, feats, version=3, scan_chunk=chunk,
                            fuse=fuse)
    rd3.D.fill_(float("nan"))                  # poisoned: every slot must be written
    if rd3.spec.indirect:
        rd3.I.fill_(float("nan"))
    img2, _ = rd2.render(sc)
    img3, _ = rd3.render(sc)
    return sc, medium, rd2, rd3, img2, img3


def volumes(rd):
    out = [rd.light_volume()]
    if rd.spec.indirect:
        out.append(rd.indirect_volume())
    return out


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("name", VOLUME_CASES)
def test_one_slice_chunks_are_the_sweep(device, name):
    """One slice per chunk: the scan is the sweep, the fused pass the per-slice
    launches (bit for bit on the cpu device; within the reassociation bound
    where a compiler may contract differently)."""
    _, _, rd2, rd3, img2, img3 = renderers(name, device, chunk=1)
    assert rd3.light_pass.fused_ok or not rd3.spec.indirect
    for v2, v3 in zip(volumes(rd2), volumes(rd3)):
        assert not np.isnan(v3).any()
        if device == "cpu":
            assert np.array_equal(v2, v3)
        else:
            assert np.abs(v3 - v2).max() <= reassociation_bound(SLICES) * np.abs(v2).max()
    if device == "cpu":
        assert np.array_equal(img2, img3)


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("name", VOLUME_CASES)
def test_chunked_scan_within_reassociation(device, name):
    """Five slices per chunk (four chunks of 17 slots), tiles of 4 texels and 3
    slices per launch (a partial last launch): the light volumes within
    ``2 gamma_{N-1}`` of version 2's, the image within the reference's
    derived tolerance."""
    scene, medium, rd2, rd3, img2, img3 = renderers(name, device, chunk=5)
    assert rd3.light_pass.scan.C == 4
    bound = reassociation_bound(SLICES)
    D2, D3 = rd2.light_volume(), rd3.light_volume()
    assert not np.isnan(D3).any()
    assert np.all(np.abs(D3 - D2) <= bound * np.abs(D2) + TINY_ABS)
    if rd3.spec.indirect:
        I2, I3 = rd2.indirect_volume(), rd3.indirect_volume()
        assert not np.isnan(I3).any()
        assert np.abs(I3 - I2).max() <= bound * np.abs(I2).max() + TINY_ABS
    _, _, r32, r64 = reference(name)
    assert np.abs(img3 - r32.image).max() <= tolerance(r32.image, r64.image)


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("name", ["shadowed", "multiple_propagate_absorption"])
def test_float16_and_texture(device, name):
    """float16 buffers: one float16 ulp (two unit roundoffs) of the volume's
    scale apart at most;
    the texture sampler: the same samples in both versions."""
    _, _, rd2, rd3, _, _ = renderers(name, device, chunk=5, precision="float16")
    for v2, v3 in zip(volumes(rd2), volumes(rd3)):
        assert np.abs(v3 - v2).max() <= (2 * F16_ULP + reassociation_bound(SLICES)) * np.abs(v2).max()
    sc, medium, _, _ = reference(name)
    _, _, rd2, rd3, _, _ = renderers(name, device, chunk=5,
                                     scene=sc.with_render(sampler="texture"))
    for v2, v3 in zip(volumes(rd2), volumes(rd3)):
        assert np.abs(v3 - v2).max() <= reassociation_bound(SLICES) * np.abs(v2).max() + TINY_ABS


@pytest.mark.parametrize("device", DEVICES)
def test_product_of_transmittances_is_exp_of_optical_depth(device):
    """``D_i = prod_{j<i} (1 - alpha_j) = exp(-tau_i)``: the reference's float64
    ``shadowed`` light buffer against its ``octaves`` optical depth on the same
    frame to 1e-12, and Warp's version 3 volumes (product and sum scans) within
    the two stages' tolerances (``exp(-x)`` is 1-Lipschitz for ``x >= 0``)."""
    sh_scene, medium, sh32, sh64 = reference("shadowed")
    oc_scene = _scene("octaves")
    oc32 = render(oc_scene, backend="numpy", medium=medium, trace={"optical_depth"})
    oc64 = render(oc_scene, backend="numpy", medium=medium, trace={"optical_depth"},
                  precision="float64")
    D32, D64 = np.stack(sh32.trace["light_buffer"]), np.stack(sh64.trace["light_buffer"])
    t32, t64 = np.stack(oc32.trace["optical_depth"]), np.stack(oc64.trace["optical_depth"])
    assert np.abs(D64 - np.exp(-t64)).max() <= 1e-12
    feats = {}
    vols = {}
    for sc in (sh_scene, oc_scene):
        m = sc.render.method
        feats[m] = render(sc, backend="warp-cpu", medium=medium).features
        rd = HalfAngleRenderer(sc, medium, m, device, feats[m], version=3, scan_chunk=5)
        rd.render(sc)
        vols[m] = rd.light_volume()[1:]
    tol = 1.25 * (tolerance(D32, D64) + tolerance(t32, t64))
    assert np.abs(vols["shadowed"] - np.exp(-vols["octaves"].astype(np.float64))).max() <= tol


@pytest.mark.parametrize("device", DEVICES)
def test_wider_blur_falls_back_to_per_slice(device):
    """A renderer built for ``multiple_ec``'s default radius has the halo of
    that blur; coefficients that blur further take version 2's per-slice
    launches (and give its image), the defaults again the fused pass."""
    name = "multiple_ec_rotated_chromatic"
    scene, medium, _, _ = reference(name)
    feats = render(scene, backend="warp-cpu", medium=medium).features
    rd3 = HalfAngleRenderer(scene, medium, "multiple_ec", device, feats, version=3, fuse=(4, 3))
    rd2 = HalfAngleRenderer(scene, medium, "multiple_ec", device, feats, version=2)
    default = model_params("multiple_ec")["c_r"]
    assert default < 10.0
    wide = {"c_r": 10.0}                           # the largest radius a coefficient may ask
    img3, _ = rd3.render(scene, params=wide)
    assert not rd3.light_pass.fused_ok
    img2, _ = rd2.render(scene, params=wide)
    assert np.array_equal(img2, img3) if device == "cpu" else np.allclose(img2, img3, atol=1e-6)
    rd3.render(scene, params={"c_r": default})
    assert rd3.light_pass.fused_ok


def test_chunking_and_halo():
    """Chunks cover every slot; the scan aims for about :data:`SCAN_THREADS`
    threads; the halo is the least that holds the blur's reach.

    Expected values from the rules in the docstrings, computed here: chunks
    per ray ``c = min(slots, ceil(SCAN_THREADS / texels))``, slices per chunk
    ``L = ceil(slots / c)`` (at 513 slots and a 256^2 light buffer: c = 2^20 /
    2^16 = 16, L = ceil(513 / 16) = 33, and 16 chunks of 33 cover 513); the
    halo ``h`` is the smallest integer >= 1 with ``reach + REACH_MARGIN < h``
    (:meth:`FusedIndirect.fits`)."""
    for slots, q in ((513, 65536), (17, 576), (1, 4), (7, 1), (4096, 3), (100, 1 << 20)):
        c = min(slots, -(-SCAN_THREADS // q))
        L = scan_chunk(slots, q)
        assert L == max(1, -(-slots // c)), (slots, q)
        assert (n_chunks(slots, L) - 1) * L < slots <= n_chunks(slots, L) * L
        assert n_chunks(slots, L) <= c         # never more threads than aimed for
    assert scan_chunk(513, 65536) == 33 and n_chunks(513, 33) == 16     # worked above
    f = FusedIndirect.__new__(FusedIndirect)
    for reach in (0.0, 0.2, 0.98, 1 - REACH_MARGIN, 0.995, 1.5, 2.99, 3.0, 7.25):
        h = halo_for(reach)
        f.halo = h
        assert h >= 1 and f.fits(reach), reach
        f.halo = h - 1
        assert h == 1 or not f.fits(reach), reach       # the least halo that fits
    # at the margin: 0.98 + 0.01 < 1 fits one texel, 0.995 + 0.01 does not
    assert [halo_for(r) for r in (0.0, 0.98, 0.995, 1.5)] == [1, 1, 2, 2]


LANES_SCRIPT = """
import numpy as np, warp as wp
wp.config.enable_cpu_blocks = True
import measure  # noqa: F401  (wires both backend families, as tests/conftest.py does)
from volgi.models import model_params
from volgi.render import render
from gpu_warp.slicer import HalfAngleRenderer
from tests.test_warp_slicer import reference
for name in ("multiple_propagate_absorption", "multiple_ec_blue_noise_albedo"):
    scene, medium, _, _ = reference(name)
    f = render(scene, backend="warp-cpu", medium=medium).features
    m = scene.render.method
    rd2 = HalfAngleRenderer(scene, medium, m, "cpu", f, version=2)
    rd3 = HalfAngleRenderer(scene, medium, m, "cpu", f, version=3, scan_chunk=1, fuse=(4, 3))
    rd3.I.fill_(float("nan"))
    rd2.render(scene)
    rd3.render(scene)
    assert rd3.light_pass.fused.block_dim > 32
    assert np.array_equal(rd2.indirect_volume(), rd3.indirect_volume()), name
print("lanes ok")
"""


def test_fused_pass_with_cooperative_cpu_lanes():
    """The fused pass with many lanes per block on the cpu device
    (``wp.config.enable_cpu_blocks``: CPU fibers, as CUDA runs a block): the
    lanes' share of the texels, the barriers of ``tile_scatter_masked``, the
    ping-pong halves; bit-identical to version 2. In a subprocess: the setting
    is process-wide."""
    r = subprocess.run([sys.executable, "-c", LANES_SCRIPT], cwd=ROOT, capture_output=True,
                       text=True, timeout=900)
    assert r.returncode == 0 and "lanes ok" in r.stdout, r.stdout[-2000:] + r.stderr[-4000:]
