"""Issue 30: the photon grid's eye lobe matched to the photons' first two moments.

The grid's eye term fits each cell's radiance with one HG lobe of mean cosine
``g_L = |D| / W`` about ``D``; convolved with the phase's HG ``g_p`` it is the HG
of ``g_L g_p`` (HG's Legendre moments are ``g^l``, and a convolution on the sphere
multiplies them). Here each cell also sums ``a d d^T`` over its photons, so the
cell's second Legendre moment about ``D`` is known, ``k2 = (3 <mu^2> - 1) / 2``,
and the radiance is fitted by ``w HG(g) + (1 - w) / 4 pi`` with ``w g = k1`` and
``w g^2 = k2`` (``g = k2 / k1``, ``w = k1^2 / k2``; one HG where ``k2 < k1^2``):
in-scattered, ``(1 - w) / 4 pi + w HG(g g_p)``. A NumPy-twin experiment, patched
at run time, against the committed held-out reference at 32x32:

    PYTHONPATH=. env -u OPENBLAS_CORETYPE .venv/bin/python \\
        bench/results/adhoc_2026-12-24/photon_grid_two_moments.py test02_cloud_behind 1048576
"""
import math
import sys
import time

import numpy as np

import cpu_reference.photon_grid as cpg
from bench.heldout import _reference, _scenes
from measure.metrics import rel_l2
from volgi.render import render
from volgi.transfer_functions import prepare_medium

M2 = {}          # id(C of a grid set) -> its (shape + (6,)) sum of a d d^T
_deposit = cpg._deposit
PAIRS = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))


def deposit(sums, shape, inv_cell, lo, x, w, d):
    _deposit(sums, shape, inv_cell, lo, x, w, d)
    m = M2.setdefault(id(sums[0]), np.zeros(shape + (6,)))
    q = np.floor((x - lo) * inv_cell).astype(np.int64)
    i = [np.clip(q[:, a], 0, shape[2 - a] - 1) for a in range(3)]
    a = w.sum(axis=1)
    dd = np.stack([d[:, p] * d[:, r] for p, r in PAIRS], axis=1)
    np.add.at(m, (i[2], i[1], i[0]), a[:, None] * dd)


_lincomb = cpg._lincomb


def lincomb(terms):
    """The twin's combination of grid sums, carrying the second moments along."""
    out = _lincomb(terms)
    if all(id(a) in M2 for _, a in terms):
        M2[id(out)] = sum(w * M2[id(a)] for w, a in terms)
    return out


def two_moment_phase(D, W, W2, Mx, g, to_eye):
    n2 = (D * D).sum(axis=1)
    den = W * W - W2
    ok = (den > cpg.LOBE_MIN_SPREAD * W * W) & (n2 > 0.0)
    k1 = np.sqrt(np.clip((n2 - W2) / np.where(ok, den, 1.0), 0.0, 1.0))
    u = D / np.sqrt(np.where(ok, n2, 1.0))[:, None]
    mu2 = sum((1.0 if p == r else 2.0) * u[:, p] * u[:, r] * Mx[:, j]
              for j, (p, r) in enumerate(PAIRS)) / np.where(W > 0, W, 1.0)
    k2 = np.clip((3.0 * mu2 - 1.0) / 2.0, 0.0, 1.0)
    mix = ok & (k2 > k1 * k1) & (k1 > 1e-6)
    g_l = np.where(mix, k2 / np.where(k1 > 1e-6, k1, 1.0), k1)
    w = np.where(mix, k1 * k1 / np.where(k2 > 0, k2, 1.0), 1.0)
    cos_t = (u * to_eye).sum(axis=1)
    lobe = cpg._hg(cos_t, np.clip(g * np.clip(g_l, 0.0, 0.999), -0.999, 0.999))
    iso = 1.0 / (4.0 * math.pi)
    return np.where(ok, w * lobe + (1.0 - w) * iso, iso)


def source(medium, grids, settings, x, to_eye, sig, tau, ds, shape, cell, g_phase):
    lo = np.asarray(medium.box_min, np.float64)
    ext = np.asarray(medium.extinction, np.float64)
    gc = cpg.world_to_grid(x[:, 0], x[:, 1], x[:, 2], lo, cell)
    mass = cpg.trilinear(np, grids.M.reshape(-1), shape, *gc)
    pc = np.zeros((x.shape[0], 3))
    for Cg, Dg, W2g in grids.sets():
        C = cpg.trilinear(np, Cg.reshape(-1, 3), shape, *gc, channels=3)
        Dx = cpg.trilinear(np, Dg.reshape(-1, 3), shape, *gc, channels=3)
        Mx = cpg.trilinear(np, M2[id(Cg)].reshape(-1, 6), shape, *gc, channels=6)
        p = two_moment_phase(Dx, C.sum(axis=1), cpg.trilinear_sq(W2g.reshape(-1), shape, *gc),
                             Mx, g_phase, to_eye)
        pc += p[:, None] * C
    alb = cpg._sample(medium, medium.albedo, x, 3) if medium.albedo is not None \
        else np.asarray(medium.albedo_const, np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        src = np.where((mass > 0)[:, None], pc / np.where(mass > 0, mass, 1.0)[:, None], 0.0)
        per = np.where(ext > 0, -np.expm1(-tau) / np.where(ext > 0, ext, 1.0),
                       sig[:, None] * ds[:, None])
    return per * alb * src


def img(scene, **o):
    r = render(scene, "photon_grid", "numpy", medium=prepare_medium(scene), **o)
    return np.asarray(r.image, np.float64)


def main():
    name, ph = sys.argv[1], int(sys.argv[2])
    sc = _scenes()[name]
    ref, _se = _reference(name)
    kw = dict(photons=ph, grid=32, seed=5)
    t = time.time()
    one = img(sc, **kw)
    print(f"{name}: one-moment lobe {rel_l2(ref, one):.4f} (energy {one.sum() / ref.sum():.4f}, "
          f"{time.time() - t:.0f} s)", flush=True)
    cpg._deposit, cpg._source, cpg._lincomb = deposit, source, lincomb
    two = img(sc, **kw)
    print(f"{name}: two-moment lobe {rel_l2(ref, two):.4f} (energy {two.sum() / ref.sum():.4f})")


if __name__ == "__main__":
    main()
