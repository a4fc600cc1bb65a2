"""The Warp stages of the fast multiple-scattering models (``gpu_warp/light_models.py``):
their gradients with respect to the models' continuous coefficients through
``wp.Tape``, checked against central finite differences, and the host pieces
against the reference.

The renderers' kernels are built without backward code; the tests here build
small kernels with ``enable_backward=True`` around the very ``wp.func`` stages
the renderers inline (``octave_phase`` of ``octave_phase_table_kernel``,
``in_scattered`` of the eye pass, ``scatter_light`` of the light pass), with
the coefficients read from one differentiable array.

Finite differences are central, ``(f(x + h) - f(x - h)) / 2h``, on the same
float32 kernels (forward only) with the loss summed in float64. Their error
is the truncation ``h^2 |f'''| / 6``, the float32 rounding of the summed terms
divided by ``2h`` (about ``1e-8`` of the loss, measured: ``4e-3`` of a loss of
600 at ``h = 1e-3``) and, for the blur radius, the kinks of bilinear
interpolation that a tap crosses within ``+-h`` (an error growing with ``h``;
the indirect buffer is smooth to keep them small). ``h = 3e-3`` balances them
for coefficients of order one; the tests allow ``RTOL = 2e-3`` of the gradient
plus ``ATOL = 1e-6`` of the loss per unit coefficient.

The Torch autograd side of the same coefficients is the calibration's
(``tests/test_calibrate*.py``).
"""
import math

import numpy as np
import pytest

from volgi.render import render
from volgi.scene import PhaseSpec

from gpu_warp.device import init_warp
from gpu_warp.geometry import FrameConsts
from gpu_warp.kernel_spec import ModelParams
from gpu_warp.light_models import make_scatter_light, mean_cosine, octave_phase
from gpu_warp.methods import get_renderer
from gpu_warp.phase import PhaseParams, phase_params
from gpu_warp.slicer import HalfAngleRenderer
from cpu_reference.light_models import mean_cosine as mean_cosine_reference
from cpu_reference.light_models import scaled_phase as scaled_phase_reference
from cpu_reference.phase import phase_eval

from tests.test_warp_slicer import CASES

wp = init_warp()

H = 3e-3
RTOL = 2e-3
ATOL = 1e-6
N_SAMPLES = 256


def _renderer(case: str, params=None):
    """The version-1 renderer of a conformance case, its frame set up."""
    scene, medium = CASES[case]()
    feats = render(scene, backend="warp-cpu", medium=medium).features
    rd = get_renderer(HalfAngleRenderer, scene, medium, scene.render.method, "cpu", feats, 1,
                      params)
    rd._update_frame(scene)
    return scene, rd


def _grad_and_fd(loss, x0: np.ndarray):
    """``loss(coef, tape)`` launches into a tape and returns the float64 loss
    array; returns (value, tape gradient, central finite differences)."""
    coef = wp.array(x0, dtype=float, requires_grad=True, device="cpu")
    tape = wp.Tape()
    with tape:
        out = loss(coef)
    tape.backward(loss=out)
    grad = coef.grad.numpy().astype(np.float64)
    fd = np.zeros_like(grad)
    for j in range(x0.size):
        e = np.zeros_like(x0)
        e[j] = H
        hi = loss(wp.array(x0 + e, dtype=float, device="cpu")).numpy()[0]
        lo = loss(wp.array(x0 - e, dtype=float, device="cpu")).numpy()[0]
        fd[j] = (hi - lo) / (2.0 * H)
    return float(out.numpy()[0]), grad, fd


def _check(value, grad, fd):
    assert np.all(np.isfinite(grad)), grad
    bound = RTOL * np.abs(fd) + ATOL * abs(value)
    assert np.all(np.abs(grad - fd) <= bound), f"tape {grad} vs finite differences {fd}"


# --- octaves --------------------------------------------------------------------

@wp.kernel(enable_backward=True)
def octave_table_test_kernel(coef: wp.array(dtype=float), phase: PhaseParams,
                             cos_terms: wp.array(dtype=wp.vec3), table: wp.array2d(dtype=float)):
    """The octave phase table from ``(mu, 1 - mu, 1 + mu)``, with ``c = coef[2]``."""
    p, k = wp.tid()
    t = cos_terms[p]
    table[p, k] = octave_phase(phase, wp.float64(coef[2]), k, t[0], t[1], t[2])


def make_octave_lookup_loss(k):
    in_scattered = k.light_model.in_scattered(k)

    @wp.kernel(enable_backward=True, module="unique")
    def octave_lookup_loss_kernel(fcs: wp.array(dtype=FrameConsts), coef: wp.array(dtype=float),
                                  D: wp.array3d(dtype=float), I: wp.array3d(dtype=float),
                                  uv: wp.array(dtype=wp.vec2), albedo: wp.array(dtype=wp.vec3),
                                  table: wp.array2d(dtype=float),
                                  taps: wp.array3d(dtype=float), volume: wp.array3d(dtype=wp.vec3),
                                  loss: wp.array(dtype=wp.float64)):
        """``sum_p in_scattered`` at light-buffer points ``uv`` with ``a, b, q``
        from ``coef[0], coef[1], coef[3]``."""
        p = wp.tid()
        mp = ModelParams()
        mp.a = coef[0]
        mp.b = coef[1]
        mp.q = coef[3]
        s = in_scattered(fcs[0], mp, D, I, 0, 0, uv[p][0], uv[p][1], wp.vec3(0.0), albedo[p], 0.0,
                         table, p, taps, wp.vec3(0.0), volume)
        wp.atomic_add(loss, 0, wp.float64(s[0] + s[1] + s[2]))

    return octave_lookup_loss_kernel


def _octave_inputs(rd, rng):
    """Light-buffer texel centres (so the lookup is the stored tau), albedos,
    and the cosine terms of random directions."""
    R = rd._fc_host.light.res_u
    a_, b_ = rng.integers(0, R, N_SAMPLES), rng.integers(0, R, N_SAMPLES)
    tau = rng.uniform(0.0, 4.0, (1, R * R, rd.CH)).astype(np.float32)
    albedo = rng.uniform(0.5, 1.0, (N_SAMPLES, 3)).astype(np.float32)
    mu = rng.uniform(-1.0, 1.0, N_SAMPLES)
    terms = np.stack([mu, 1.0 - mu, 1.0 + mu], 1).astype(np.float32)
    return tau, a_, b_, albedo, terms


def test_octave_lookup_gradient():
    """d/d(a, b, c, q) of the octave sum at lookup (``octave_phase`` table, then
    ``in_scattered``), against central finite differences; the value against
    the closed form in float64."""
    scene, rd = _renderer("octaves_hg_albedo_ambient")
    k, N = rd.spec, rd.spec.octaves
    rng = np.random.default_rng(3)
    tau, a_, b_, albedo, terms = _octave_inputs(rd, rng)
    dev = "cpu"
    D = wp.array(tau, dtype=float, device=dev)
    I = wp.zeros((1, 1, 3), dtype=float, device=dev)
    uv = wp.array(np.stack([a_, b_], 1).astype(np.float32), dtype=wp.vec2, device=dev)
    alb = wp.array(albedo, dtype=wp.vec3, device=dev)
    cos_terms = wp.array(terms, dtype=wp.vec3, device=dev)
    taps = wp.zeros((1, 1, 2), dtype=float, device=dev)
    phase = phase_params(scene.medium.phase)
    lookup = make_octave_lookup_loss(k)

    def loss(coef):
        table = wp.zeros((N_SAMPLES, N), dtype=float, device=dev, requires_grad=True)
        out = wp.zeros(1, dtype=wp.float64, device=dev, requires_grad=True)
        wp.launch(octave_table_test_kernel, dim=(N_SAMPLES, N), device=dev,
                  inputs=[coef, phase, cos_terms, table])
        wp.launch(lookup, dim=N_SAMPLES, device=dev,
                  inputs=[rd.fcs, coef, D, I, uv, alb, table, taps, rd.volume, out])
        return out

    x0 = np.array([0.45, 0.55, 0.6, 0.8], np.float32)                  # a, b, c, q
    value, grad, fd = _grad_and_fd(loss, x0)
    _check(value, grad, fd)
    # the value: sum_k b^k albedo^(q k) HG(mu; g c^k) exp(-a^k tau), float64
    a, b, c, q = x0.astype(np.float64)
    g, t = float(scene.medium.phase.g), tau[0, b_ * rd._fc_host.light.res_u + a_, :]
    mu = terms[:, 0].astype(np.float64)
    exact = 0.0
    for j in range(N):
        gk = g * c ** j
        hg = (1 - gk * gk) / (4 * math.pi * (1 + gk * gk - 2 * gk * mu) ** 1.5)
        exact += np.sum(b ** j * albedo ** (q * j) * hg[:, None] * np.exp(-a ** j * t))
    assert abs(value - exact) <= 1e-5 * abs(exact)


@pytest.mark.parametrize("spec", [PhaseSpec("hg", g=0.6), PhaseSpec("schlick", g=0.9),
                                  PhaseSpec("cornette_shanks", g=-0.4),
                                  PhaseSpec("mix", weight=0.3, a=PhaseSpec("schlick", g=0.5),
                                            b=PhaseSpec("hg", g=-0.2))])
def test_octave_phase_is_the_scaled_lobe(spec):
    """``octave_phase`` (the lobes re-formed in float64 on the device) is the
    reference's phase of :func:`cpu_reference.light_models.scaled_phase` to
    float32 rounding, octave by octave."""
    mu = np.linspace(-1.0, 1.0, 101)
    c = 0.7
    t32 = np.stack([mu, 1 - mu, 1 + mu], 1).astype(np.float32)      # what the kernel sees
    terms = wp.array(t32, dtype=wp.vec3, device="cpu")
    table = wp.zeros((mu.size, 4), dtype=float, device="cpu")
    coef = wp.array([0.0, 0.0, c, 0.0], dtype=float, device="cpu")
    wp.launch(octave_table_test_kernel, dim=table.shape, device="cpu",
              inputs=[coef, phase_params(spec), terms, table])
    got = table.numpy()
    for k in range(4):
        t = t32.astype(np.float64)
        ref = phase_eval(scaled_phase_reference(spec, float(np.float32(c)) ** k), t[:, 0],
                         t[:, 1], t[:, 2])
        np.testing.assert_allclose(got[:, k], ref, rtol=2e-5)


@pytest.mark.parametrize("spec", [PhaseSpec("isotropic"), PhaseSpec("hg", g=0.8),
                                  PhaseSpec("schlick", g=0.7), PhaseSpec("cornette_shanks", g=0.5),
                                  PhaseSpec("mie_hazy"), PhaseSpec("mie_murky"),
                                  PhaseSpec("mix", weight=0.7, a=PhaseSpec("hg", g=0.7),
                                            b=PhaseSpec("mie_hazy"))])
def test_mean_cosine_matches_reference(spec):
    """Warp's mean cosine (closed forms and Gauss-Legendre on Warp's phase)
    against the reference's (closed forms and Simpson in float64)."""
    assert abs(mean_cosine(spec) - mean_cosine_reference(spec)) <= 1e-6


# --- multiple_ec -------------------------------------------------------------------

def make_scatter_loss(k):
    scatter_light = make_scatter_light(k)

    @wp.kernel(enable_backward=True, module="unique")
    def scatter_loss_kernel(fcs: wp.array(dtype=FrameConsts), coef: wp.array(dtype=float),
                            I: wp.array3d(dtype=float), sig: wp.array(dtype=wp.vec3),
                            albedo: wp.array(dtype=wp.vec3), removed: wp.array(dtype=wp.vec3),
                            weight: wp.array(dtype=wp.vec3), taps: wp.array3d(dtype=float),
                            slice_i: int, loss: wp.array(dtype=wp.float64)):
        """``sum_q weight . scatter_light`` with ``gain, c_s, c_r, 1 - g`` from ``coef``."""
        q = wp.tid()
        out = scatter_light(fcs[0], I, 0, q, slice_i, sig[q], albedo[q], removed[q], coef[0],
                            coef[1], coef[2], coef[3], taps)
        wp.atomic_add(loss, 0, wp.float64(wp.dot(weight[q], out)))

    return scatter_loss_kernel


@pytest.mark.parametrize("case", ["multiple_ec_rotated_chromatic", "multiple_ec_blue_noise_albedo"])
def test_scattered_light_gradient(case):
    """d/d(gain, c_s, c_r, 1 - g) of the light pass's ``scatter_light`` (blur over
    the per-texel diffusion radius, similarity-relation loss, gain of the
    scattered-out light) against central finite differences."""
    scene, rd = _renderer(case)
    R = rd._fc_host.light.res_u
    rng = np.random.default_rng(5)
    # a smooth indirect buffer, two periods across (so the blur changes it, and
    # the bilinear kinks the taps cross are small)
    y, x = np.mgrid[0:R, 0:R] * (2.0 * 2.0 * math.pi / R)
    I0 = np.stack([0.5 + 0.3 * np.sin(x + 1), 0.4 + 0.3 * np.cos(y),
                   0.3 + 0.2 * np.sin(x + y)], -1).reshape(1, R * R, 3)
    Q, dev = R * R, "cpu"
    vec = lambda a: wp.array(a.astype(np.float32), dtype=wp.vec3, device=dev)  # noqa: E731
    sig = vec(rng.uniform(0.5, 8.0, (Q, 3)))
    alb = vec(rng.uniform(0.6, 0.99, (Q, 3)))
    removed = vec(rng.uniform(0.0, 0.3, (Q, 3)))
    weight = vec(rng.uniform(0.5, 1.5, (Q, 3)))
    I = wp.array(I0.astype(np.float32), dtype=float, device=dev)
    kern = make_scatter_loss(rd.spec)

    def loss(coef):
        out = wp.zeros(1, dtype=wp.float64, device=dev, requires_grad=True)
        wp.launch(kern, dim=Q, device=dev,
                  inputs=[rd.fcs, coef, I, sig, alb, removed, weight, rd.tap_prop, 3, out])
        return out

    x0 = np.array([0.8, 1.3, 3.0, 1.0 - mean_cosine(scene.medium.phase)], np.float32)
    value, grad, fd = _grad_and_fd(loss, x0)
    _check(value, grad, fd)
    assert abs(grad[2]) > 1e-3 * abs(value)            # the radius matters here
