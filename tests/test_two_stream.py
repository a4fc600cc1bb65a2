"""The ``two_stream`` model: its solver against the two-stream equations'
closed forms, and its gradients.

Closed forms (the two-stream equations of ``cpu_reference.two_stream.layer_terms``):

- adding ``n`` layers of thickness ``d`` gives the layer of thickness ``n d``
  (the closed-form ``R`` and ``T`` obey the adding relations exactly, so the
  solver's sweeps must reproduce the thick layer to rounding);
- a semi-infinite stack reflects ``(g1 - k) / g2`` of the diffuse light
  falling on it;
- with albedo 1 nothing is absorbed: the reflected and transmitted fluxes and
  the direct light leaving the far side sum to the light that came in;
- a ray cut into few thick slices reflects at most the light that came in,
  and more slices converge on the finely sliced answer (the sources of a
  slice enter it through its top face, so a thick slice reflects what it
  scatters on rather than letting it out below).

Extremes: an albedo-1 slab whose density grows by 1e29 levels off instead of
growing with it, finite, and the same with float16 buffers on Warp.

Gradients: the image's derivative with respect to every coefficient through
the Torch CPU reference (autograd, float64, as ``volgi calibrate`` uses it)
and through Warp's ``wp.Tape`` for the per-slice stages (``layer_terms``,
``scaled_medium``), each against central finite differences.
"""
import math

import array_api_compat.numpy as xnp
import numpy as np
import pytest

from cpu_reference.backend import get_backend
from cpu_reference.two_stream import (delta_scaling, layer_terms, scaled_medium,
                                     solve_two_stream)
from cpu_reference.slicer import render_half_angle_array
from volgi.features import plan_features
from volgi.models import PARAMS, model_params

from tests.test_calibration import TWO_STREAM_PHYSICAL
from tests.test_warp_slicer import CASES

P_PHYS = {"c_d": 2.0}


def _stack(sigma, albedo, one_minus_g, d, n, c_d=2.0):
    r, t = layer_terms(xnp, np.full((1, 3), sigma), np.full((1, 3), albedo), d, one_minus_g,
                       {"c_d": c_d})
    return [r] * n, [t] * n


def _reflect_transmit(R, T):
    """Reflectance and transmittance of a stack for unit diffuse light falling
    on its top: a vacuum layer on top whose downward source is that light."""
    z, one = np.zeros((1, 3)), np.ones((1, 3))
    down, up = solve_two_stream(xnp, [z] + R, [one] + T, [z] * (len(R) + 1),
                                [one] + [z] * len(R))
    return up[1], down[-1]


@pytest.mark.parametrize("sigma,albedo,g", [(1.0, 0.9, 0.0), (5.0, 0.999, 0.6),
                                            (0.3, 0.5, -0.4), (20.0, 1.0, 0.2)])
def test_adding_thin_layers_gives_the_thick_layer(sigma, albedo, g):
    R, T = _stack(sigma, albedo, 1.0 - g, 0.05, 40)
    r_thick, t_thick = layer_terms(xnp, np.full((1, 3), sigma), np.full((1, 3), albedo), 2.0,
                                   1.0 - g, P_PHYS)
    r, t = _reflect_transmit(R, T)
    np.testing.assert_allclose(r, r_thick, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(t, t_thick, rtol=1e-10, atol=1e-14)


def test_semi_infinite_reflectance():
    """``R_inf = (g1 - k) / g2`` with ``g1 = 2 (sigma_a + sigma_s (1 - g) / 2)``,
    ``g2 = sigma_s (1 - g)``, ``k = sqrt(g1^2 - g2^2)``."""
    sigma, albedo, g = 2.0, 0.95, 0.3
    g2 = sigma * albedo * (1.0 - g)
    g1 = 2.0 * sigma * (1.0 - albedo) + g2
    exact = (g1 - math.sqrt(g1 * g1 - g2 * g2)) / g2
    r, t = _reflect_transmit(*_stack(sigma, albedo, 1.0 - g, 0.1, 2000))
    assert float(t.max()) < 1e-12
    np.testing.assert_allclose(r, exact, rtol=1e-9)


@pytest.mark.parametrize("tau", [0.1, 1.0, 30.0])
def test_white_stack_absorbs_nothing(tau):
    """Albedo 1, the direct beam feeding the fluxes: every bit of it leaves."""
    n = 100
    d = tau / n
    R, T = _stack(1.0, 1.0, 1.0, d, n)
    D, S_up, S_down = 1.0, [], []
    for _ in range(n):
        alpha = -math.expm1(-d)
        S_up.append(np.full((1, 3), 0.5 * D * alpha))
        S_down.append(np.full((1, 3), 0.5 * D * alpha))
        D *= 1.0 - alpha
    down, up = solve_two_stream(xnp, R, T, S_up, S_down)
    np.testing.assert_allclose(up[0] + down[-1] + D, 1.0, rtol=1e-12)


def _direct_reflectance(tau, n, albedo):
    d = tau / n
    R, T = _stack(1.0, albedo, 1.0, d, n)
    D, S_up, S_down = 1.0, [], []
    for _ in range(n):
        alpha = -math.expm1(-d)
        S_up.append(np.full((1, 3), 0.5 * albedo * D * alpha))
        S_down.append(np.full((1, 3), 0.5 * albedo * D * alpha))
        D *= 1.0 - alpha
    _, up = solve_two_stream(xnp, R, T, S_up, S_down)
    return float(up[0][0, 0])


@pytest.mark.parametrize("albedo", [1.0, 0.9])
def test_thick_slices_are_bounded_and_converge(albedo):
    """Optical depth 30 in 1, 10, 100 slices against 1000: never above the
    light that came in, and closer with every tenfold refinement."""
    fine = _direct_reflectance(30.0, 1000, albedo)
    coarse = [_direct_reflectance(30.0, n, albedo) for n in (1, 10, 100)]
    assert all(r <= 1.0 for r in coarse)
    gaps = [abs(r - fine) for r in coarse]
    # first order in the slice thickness: 0.3 optical depths a slice is within 10%
    assert gaps[0] > gaps[1] > gaps[2] and gaps[2] < 0.1 * fine, (coarse, fine)


def test_dense_white_slab_levels_off():
    """Albedo 1, density x1e3 / x1e4 / x1e29: the image stops changing (a
    thick white medium reflects what it reflects) and stays finite; Warp's
    float16 buffers give the same image (its light buffers stay float32)."""
    from volgi.closed_forms import slab_scene
    from volgi.render import render
    maxima = []
    for scale in (1e3, 1e4, 1e29):
        sc, med, *_ = slab_scene(tau=scale, albedo=1.0, pixels=12, slices=32, light_buffer=12)
        img = render(sc, "two_stream", "numpy", medium=med, params=TWO_STREAM_PHYSICAL).image
        h16 = render(sc.with_render(precision="float16"), "two_stream", "warp-cpu", medium=med,
                     params=TWO_STREAM_PHYSICAL).image
        assert np.all(np.isfinite(img)) and np.all(np.isfinite(h16))
        np.testing.assert_allclose(h16, img, rtol=2e-3, atol=1e-4)
        maxima.append(float(img.max()))
    np.testing.assert_allclose(maxima, maxima[0], rtol=1e-3)


def test_delta_scaling():
    """``f = g^2``, ``g' = g / (1 + g)``; a backward lobe keeps no peak; the
    scaled medium keeps the scattering that is not in the peak."""
    f, g_rest = delta_scaling(0.8)
    assert f == pytest.approx(0.64) and g_rest == pytest.approx(0.8 / 1.8)
    assert delta_scaling(-0.5) == (0.0, -0.5)
    sig, alb = scaled_medium(np.array([2.0]), np.array([0.9]), 0.64)
    assert float(sig[0] * alb[0]) == pytest.approx(2.0 * 0.9 * (1.0 - 0.64))
    assert float(sig[0] * (1.0 - alb[0])) == pytest.approx(2.0 * 0.1)


# --- gradients --------------------------------------------------------------------

H = 1e-5
NAMES = tuple(p.name for p in PARAMS["two_stream"])
AT = {"gain": 0.7, "c_d": 1.5, "c_b": 0.6, "c_a": 0.4}


@pytest.mark.parametrize("case", ["two_stream_hg_chromatic_surface",
                                  "two_stream_schlick_albedo_ambient"])
def test_torch_gradient_matches_finite_differences(case):
    """d(sum of the image, weighted)/d(coefficient) through the Torch CPU
    reference in float64 against central differences (truncation ~H^2)."""
    import torch
    scene, medium = CASES[case]()
    scene = scene.with_render(slices=8)
    B = get_backend("torch", "float64")
    feats = plan_features(scene, "two_stream", medium)
    w = torch.from_numpy(np.random.default_rng(3).uniform(0.5, 1.5, (scene.camera.width *
                                                                       scene.camera.height, 3)))

    def loss(values):
        img, _ = render_half_angle_array(B, scene, medium, "two_stream", feats, params=values)
        return (img * w).sum()

    x = {k: torch.tensor(v, dtype=torch.float64, requires_grad=True) for k, v in AT.items()}
    loss(x).backward()
    for k in NAMES:
        hi = float(loss({**AT, k: AT[k] + H}))
        lo = float(loss({**AT, k: AT[k] - H}))
        fd = (hi - lo) / (2.0 * H)
        assert float(x[k].grad) == pytest.approx(fd, rel=1e-5, abs=1e-9), k
    assert abs(float(x["c_d"].grad)) > 1e-6 and abs(float(x["gain"].grad)) > 1e-6


def test_warp_layer_gradient_matches_finite_differences():
    """d/d(c_d, peak f) of the Warp stages ``scaled_medium`` then ``layer_terms``
    (one slice's R and T) through ``wp.Tape``, against central differences on
    the same float32 kernel."""
    from gpu_warp.device import init_warp
    from gpu_warp.two_stream import layer_terms as wp_layer_terms
    from gpu_warp.two_stream import scaled_medium as wp_scaled_medium
    wp = init_warp()

    @wp.kernel(enable_backward=True)
    def layer_loss_kernel(coef: wp.array(dtype=float), sig: wp.array(dtype=wp.vec3),
                          alb: wp.array(dtype=wp.vec3), loss: wp.array(dtype=float)):
        q = wp.tid()
        s, a = wp_scaled_medium(sig[q], alb[q], coef[1])
        for c in range(3):
            r, t = wp_layer_terms(s[c], a[c], 0.05, 0.6, coef[0])
            wp.atomic_add(loss, 0, r + 0.5 * t)

    rng = np.random.default_rng(2)
    n = 64
    sig = wp.array(rng.uniform(0.5, 30.0, (n, 3)).astype(np.float32), dtype=wp.vec3, device="cpu")
    alb = wp.array(rng.uniform(0.5, 0.999, (n, 3)).astype(np.float32), dtype=wp.vec3,
                   device="cpu")

    def run(x, grad=False):
        coef = wp.array(x, dtype=float, requires_grad=grad, device="cpu")
        out = wp.zeros(1, dtype=float, requires_grad=grad, device="cpu")
        tape = wp.Tape()
        with tape:
            wp.launch(layer_loss_kernel, dim=n, inputs=[coef, sig, alb, out], device="cpu")
        if grad:
            tape.backward(loss=out)
            return coef.grad.numpy().astype(np.float64)
        return float(out.numpy()[0])

    x0 = np.array([1.5, 0.3], np.float32)
    grad = run(x0, grad=True)
    h = 1e-2
    for j in range(2):
        e = np.zeros(2, np.float32)
        e[j] = h
        fd = (run(x0 + e) - run(x0 - e)) / (2 * h)
        assert grad[j] == pytest.approx(fd, rel=2e-3), (j, grad, fd)


def test_defaults_are_in_range():
    P = model_params("two_stream")
    assert set(P) == set(NAMES) and 0.0 < P["gain"] and 0.0 < P["c_d"]
