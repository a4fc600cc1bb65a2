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


# ---- the one extinction check, the slab closed forms and their scene


@pytest.mark.parametrize("bad, words", [
    (np.nan, "1 NaN voxel"), (np.inf, "1 inf voxel"), (-2.0, "minimum -2 (1 negative voxels)")])
def test_check_extinction_names_what_is_wrong(bad, words):
    from volgi.errors import MethodError, SceneError
    from volgi.medium import check_extinction
    sig = np.ones((2, 3, 4), np.float32)
    check_extinction(sig)                       # finite, non-negative: silent
    check_extinction(np.zeros((0, 2, 2)))       # empty: nothing to refuse
    sig[1, 2, 3] = bad
    with pytest.raises(MethodError) as info:
        check_extinction(sig)
    assert str(info.value) == f"medium.sigma_t: expected finite, non-negative extinction, got {words}"
    with pytest.raises(SceneError, match=r"^s.toml: volume.source: expected finite, "
                                         r"non-negative densities in v.npy, got"):
        check_extinction(sig, "s.toml: volume.source", "densities in v.npy", SceneError)


def test_slab_closed_forms_limits():
    """Closed forms of docs/ALGORITHM.md section 6 at their limits: transmitted
    is continuous at mu = mu0; a thick slab reflects w E p mu0 / (mu0 + mu)."""
    from volgi.closed_forms import (slab_reflected, slab_single_scattering, slab_transmitted,
                                    transmittance)
    w, E, p, mu0, tau = 0.8, 2.0, 0.1, 0.7, 0.9
    limit = slab_transmitted(w, E, p, mu0, mu0, tau)
    assert limit == pytest.approx(w * E * p * tau / mu0 * np.exp(-tau / mu0), rel=1e-15)
    assert slab_transmitted(w, E, p, mu0, mu0 * (1 + 1e-6), tau) == pytest.approx(limit, rel=1e-5)
    assert slab_reflected(w, E, p, mu0, 0.5, 800.0) == pytest.approx(w * E * p * mu0 / 1.2)
    assert transmittance(2.0) == np.exp(-2.0)
    assert slab_single_scattering("reflected", mu0, 0.5, tau, w, p, E) == \
        slab_reflected(w, E, p, mu0, 0.5, tau)
    with pytest.raises(ValueError, match="side"):
        slab_single_scattering("sideways", mu0, 0.5, tau, w, p)


@pytest.mark.parametrize("kw", [dict(), dict(tau=2.5, thickness=0.5, width=2.0, n_xz=3, n_y=2)])
def test_slab_scene_medium_is_what_its_scene_prepares(kw):
    """The builder's scene and medium describe one slab: preparing the scene's
    own volume gives the medium the builder returns."""
    from volgi.closed_forms import slab_scene
    scene, medium, mu0, mu, cos_theta = slab_scene(**kw)
    prepared = prepare_medium(scene)
    np.testing.assert_allclose(prepared.sigma_t, medium.sigma_t, rtol=1e-7)
    np.testing.assert_allclose(prepared.box_min, medium.box_min, rtol=1e-15)
    np.testing.assert_allclose(prepared.box_max, medium.box_max, rtol=1e-15)
    assert prepared.albedo_const == medium.albedo_const
    d_v = np.subtract(scene.camera.target, scene.camera.position)
    d_v /= np.linalg.norm(d_v)
    assert cos_theta == pytest.approx(float(np.dot(scene.light.direction, -d_v)))
    assert mu == pytest.approx(abs(d_v[1])) and mu0 == pytest.approx(-scene.light.direction[1])
