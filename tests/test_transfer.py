"""Transfer functions and opacity.

Expected values come from closed forms: alpha = 1 - exp(-sigma_t ds) (Beer-Lambert
over a homogeneous segment, evaluated here in float64 with numpy.exp), opacity
correction exact for homogeneous segments, and piecewise-linear maps at their
control points. The opacity helpers run on NumPy arrays and Torch tensors."""
from __future__ import annotations

import numpy as np
import pytest

from cpu_reference.transfer import correct_opacity, correct_premultiplied, opacity
from volgi.transfer_functions import prepare_medium
from volgi.medium import Volume
from volgi.scene_io import scene_from_dict

torch = pytest.importorskip("torch")

DTYPES = ("float32", "float64")
NAMESPACES = ("numpy", "torch")


def _arr(values, ns, dtype):
    a = np.asarray(values, dtype=dtype)
    return a if ns == "numpy" else torch.from_numpy(a.copy())


def _np(x):
    return x.numpy() if hasattr(x, "numpy") else np.asarray(x)


def _rtol(dtype):
    return 1e-6 if dtype == "float32" else 1e-13


@pytest.mark.parametrize("ns", NAMESPACES)
@pytest.mark.parametrize("dtype", DTYPES)
class TestOpacity:
    def test_closed_form(self, ns, dtype):
        sigma_t = np.array([1e-8, 1e-3, 0.1, 1.0, 3.0, 20.0])
        ds = 0.37
        got = opacity(_arr(sigma_t, ns, dtype), ds)
        assert str(got.dtype).endswith(dtype)
        expected = -np.expm1(-sigma_t * ds)  # float64 reference
        np.testing.assert_allclose(_np(got), expected, rtol=_rtol(dtype))

    def test_small_tau_relative_precision(self, ns, dtype):
        """alpha ~ tau for tiny tau: no cancellation in 1 - exp(-tau)."""
        tau = 1e-10
        got = _np(opacity(_arr([tau], ns, dtype), 1.0))
        np.testing.assert_allclose(got, [tau - tau * tau / 2], rtol=_rtol(dtype))

    def test_extremes(self, ns, dtype):
        got = _np(opacity(_arr([0.0, 1e30, np.inf], ns, dtype), 0.5))
        np.testing.assert_array_equal(got, [0.0, 1.0, 1.0])
        got0 = _np(opacity(_arr([0.0, 1e30, np.inf], ns, dtype), 0.0))
        np.testing.assert_array_equal(got0, [0.0, 0.0, 0.0])  # inf * 0 taken as 0
        assert not np.isnan(got).any() and not np.isnan(got0).any()

    def test_correct_round_trip(self, ns, dtype):
        alpha = _arr([0.0, 1e-6, 0.01, 0.3, 0.9, 0.999], ns, dtype)
        ds0, ds = 0.1, 0.0371
        back = correct_opacity(correct_opacity(alpha, ds, ds0), ds0, ds)
        np.testing.assert_allclose(_np(back), _np(alpha), rtol=20 * _rtol(dtype), atol=0)

    def test_correct_matches_beer_lambert(self, ns, dtype):
        sigma_t = np.array([0.0, 0.01, 0.5, 2.0, 30.0])
        ds0, ds = 0.2, 0.07
        alpha0 = opacity(_arr(sigma_t, ns, dtype), ds0)
        got = _np(correct_opacity(alpha0, ds, ds0))
        np.testing.assert_allclose(got, -np.expm1(-sigma_t * ds), rtol=20 * _rtol(dtype))

    def test_correct_extremes(self, ns, dtype):
        alpha = _arr([0.0, 1.0, 1.0 + 1e-7], ns, dtype)
        np.testing.assert_array_equal(_np(correct_opacity(alpha, 0.5, 0.1)), [0.0, 1.0, 1.0])
        np.testing.assert_array_equal(_np(correct_opacity(alpha, 0.0, 0.1)), [0.0, 0.0, 0.0])
        np.testing.assert_array_equal(_np(correct_opacity(alpha, 0.1, 0.1)), [0.0, 1.0, 1.0])

    def test_premultiplied(self, ns, dtype):
        alpha = _arr([0.0, 0.5, 0.2], ns, dtype)
        alpha_new = _arr([0.0, 0.25, 0.4], ns, dtype)
        c = _arr([[0.0, 0.0, 0.0], [0.5, 0.25, 0.1], [0.2, 0.2, 0.2]], ns, dtype)
        got = _np(correct_premultiplied(c, alpha, alpha_new))
        np.testing.assert_allclose(got, [[0, 0, 0], [0.25, 0.125, 0.05], [0.4, 0.4, 0.4]],
                                   rtol=_rtol(dtype))
        assert np.isfinite(got).all()


def _medium(volume_scalar, transfer=None, medium=None, labels=False):
    d = {"volume": {"source": "empty"}, "medium": medium or {}}
    if transfer:
        d["transfer"] = transfer
    scene = scene_from_dict(d)
    vol = Volume(np.asarray(volume_scalar, dtype=np.float32), (-1.0, -1.0, -1.0),
                 (1.0, 1.0, 1.0), is_labels=labels)
    return prepare_medium(scene, vol)


def test_identity_density():
    s = np.linspace(0, 1, 8, dtype=np.float32).reshape(2, 2, 2)
    m = _medium(s, medium={"density_scale": 3.0, "albedo": [0.5, 0.6, 0.7]})
    assert m.sigma_t.dtype == np.float32 and m.sigma_t.shape == (2, 2, 2)
    np.testing.assert_allclose(m.sigma_t, 3.0 * s, rtol=1e-6)
    assert m.albedo is None and m.albedo_const == (0.5, 0.6, 0.7)
    assert m.emission is None


def test_density_albedo_emission_maps():
    s = np.array([0.0, 0.25, 0.5, 1.0], dtype=np.float32).reshape(1, 1, 4)
    m = _medium(s, transfer={"density": [[0.0, 0.0], [0.5, 1.0], [1.0, 1.0]],
                             "albedo": [[0.0, 1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 1.0]],
                             "emission": [[0.0, 0.0, 0.0, 0.0], [1.0, 2.0, 2.0, 2.0]]},
                medium={"density_scale": 2.0})
    np.testing.assert_allclose(m.sigma_t[0, 0], [0.0, 1.0, 2.0, 2.0])
    assert m.albedo.shape == (1, 1, 4, 3)
    np.testing.assert_allclose(m.albedo[0, 0, 1], [0.75, 0.0, 0.25])
    np.testing.assert_allclose(m.emission[0, 0, 2], [1.0, 1.0, 1.0])


def test_constant_emission_grid():
    m = _medium(np.ones((2, 2, 2)), medium={"emission": [0.1, 0.2, 0.3]})
    assert m.emission.shape == (2, 2, 2, 3)
    np.testing.assert_allclose(m.emission[1, 1, 1], [0.1, 0.2, 0.3])


def test_labels():
    s = np.array([0, 1, 2, 3], dtype=np.float32).reshape(1, 1, 4)
    m = _medium(s, transfer={"labels": {"1": {"density": 0.5, "albedo": [1, 0, 0]},
                                        "2": {"density": 1.0, "albedo": [0, 1, 0],
                                              "emission": [0, 0, 1]}}},
                medium={"density_scale": 4.0}, labels=True)
    np.testing.assert_allclose(m.sigma_t[0, 0], [0.0, 2.0, 4.0, 0.0])  # 3: not in table
    np.testing.assert_allclose(m.albedo[0, 0, 1], [1, 0, 0])
    np.testing.assert_allclose(m.albedo[0, 0, 2], [0, 1, 0])
    np.testing.assert_allclose(m.emission[0, 0, 2], [0, 0, 1])
    np.testing.assert_allclose(m.emission[0, 0, 1], [0, 0, 0])


def test_labels_same_albedo_no_grid():
    s = np.array([0, 1, 2], dtype=np.float32).reshape(1, 1, 3)
    m = _medium(s, transfer={"labels": {"1": {"albedo": [0.3, 0.3, 0.3]},
                                        "2": {"albedo": [0.3, 0.3, 0.3]}}}, labels=True)
    assert m.albedo is None and m.albedo_const == (0.3, 0.3, 0.3)


def test_prepare_loads_volume():
    scene = scene_from_dict({"volume": {"source": "sphere", "resolution": 8},
                             "medium": {"density_scale": 2.0}})
    m = prepare_medium(scene)
    assert m.sigma_t.shape == (8, 8, 8) and m.sigma_t.max() == pytest.approx(2.0)
    assert m.box_min == (-1.0, -1.0, -1.0)
