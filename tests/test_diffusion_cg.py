"""The diffusion solve's CG workspace (:class:`gpu_warp.diffusion_cg.PCG`):
its solution against SciPy's direct solve of the same assembled matrix, and,
on CUDA, the captured block equal to the same launches made one by one."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .devices import DEVICES, NO_CUDA

wp = pytest.importorskip("warp")


def _system(device, shape=(5, 6, 7), seed=2):
    from gpu_warp.diffusion_cg import PCG, diffusion_operator_kernel
    rng = np.random.default_rng(seed)
    vec3 = lambda lo, hi: wp.array(rng.uniform(lo, hi, shape + (3,)).astype(np.float32),  # noqa
                                   dtype=wp.vec3, device=device)
    cg = PCG(shape, device)
    wp.launch(diffusion_operator_kernel, dim=shape, device=device,
              inputs=[vec3(0.05, 0.5), vec3(0.1, 2.0), vec3(0.0, 1.0), wp.vec3(0.1, -0.2, 0.3),
                      wp.vec3(0.2, 0.25, 0.3), 1, *cg.op, cg.b])
    return cg


def _matrix(cg) -> sp.csr_matrix:
    """``A`` from the workspace's rows: the diagonal less each upper face's
    conductance, to the next cell along x (1), y (nx) and z (nx ny), symmetric."""
    nz, ny, nx = cg.shape
    d, cx, cy, cz = (a.numpy() for a in cg.op)
    n = d.size
    A = sp.diags(d)
    for c, step in ((cx, 1), (cy, nx), (cz, nx * ny)):
        off = sp.diags(-c[:n - step], step, shape=(n, n))
        A = A + off + off.T
    return sp.csr_matrix(A)


@pytest.mark.parametrize("device", DEVICES)
def test_pcg_solves_the_assembled_system(device):
    cg = _system(device)
    its, res = cg.solve(1e-10, 2000)
    want = spla.spsolve(_matrix(cg), cg.b.numpy())
    assert res <= 1e-10 and its > 0
    np.testing.assert_allclose(cg.x.numpy(), want, rtol=1e-7, atol=1e-9 * np.abs(want).max())


@NO_CUDA
def test_captured_block_equals_launches():
    a, b = _system("cuda:0"), _system("cuda:0")
    b.use_graph = False
    ra, rb = a.solve(1e-9, 500), b.solve(1e-9, 500)
    assert a.graph is not None and b.graph is None
    assert ra == rb
    np.testing.assert_array_equal(a.x.numpy(), b.x.numpy())
