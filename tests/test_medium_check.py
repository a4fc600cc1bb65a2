"""The build's checks where the medium lies: the device reduction of the
extinction (:mod:`gpu_warp.medium_check`) against NumPy's passes over the
same array, and the blur's tap tables made once per renderer
(:class:`gpu_warp.light_buffer.TapTables`) against their closed form."""
from __future__ import annotations

import math

import numpy as np
import pytest

import measure  # noqa: F401  (wires both backend families)
from volgi.errors import MethodError
from volgi.frame import pattern_rotation, tap_pattern
from volgi.medium import GridMedium, check_extinction
from volgi.render import Renderer
from volgi.scene_io import scene_from_dict

from .devices import DEVICES as WARP_DEVICES


def _grid(seed=3, shape=(9, 7, 11)):
    rng = np.random.default_rng(seed)
    sig = rng.exponential(2.0, shape).astype(np.float32)
    sig[rng.random(shape) < 0.3] = 0.0                 # empty voxels: not in the mean
    return sig


@pytest.mark.parametrize("device", WARP_DEVICES)
def test_stats_equal_numpy(device):
    """Counts, extremes and the sum equal NumPy's over the same float32 array
    (the sum to float64 rounding: another order of the same additions)."""
    wp = pytest.importorskip("warp")
    from gpu_warp.medium_check import extinction_stats
    sig = _grid()
    sig[0, 0, :3] = (np.nan, np.inf, -np.inf)
    sig[1, 2, 3], sig[4, 4, 4] = -0.5, -2.0
    st = extinction_stats(wp.array(sig, dtype=float, device=device))
    fin = sig[np.isfinite(sig)]
    assert (st["nan"], st["inf"], st["negative"]) == (1, 2, 2)
    assert st["nonzero"] == int((fin > 0).sum())
    assert st["minimum"] == float(fin.min()) and st["maximum"] == float(fin.max())
    assert st["total"] == pytest.approx(float(fin[fin > 0].sum(dtype=np.float64)), rel=1e-12)


@pytest.mark.parametrize("device", WARP_DEVICES)
def test_more_voxels_than_threads(device, monkeypatch):
    """A grid longer than the thread count is read whole (each thread strides)."""
    wp = pytest.importorskip("warp")
    from gpu_warp import medium_check
    monkeypatch.setattr(medium_check, "THREADS", 7)
    sig = _grid(shape=(5, 6, 7))
    st = medium_check.extinction_stats(wp.array(sig, dtype=float, device=device))
    assert st["nonzero"] == int((sig > 0).sum()) and st["maximum"] == float(sig.max())


def _medium(sig):
    return GridMedium(sig, (-1.0, -1.0, -1.0), (1.0, 1.0, 1.0), extinction=(1.0, 2.0, 0.5))


@pytest.mark.parametrize("device", WARP_DEVICES)
def test_kept_stats_equal_the_hosts(device):
    """The device check keeps ``sigma_t_max`` and ``sigma_t_mean`` on the
    medium, equal to the host properties of an unchecked copy."""
    from gpu_warp.resident import WarpResident
    sig = _grid()
    med = _medium(sig)
    WarpResident(med, device).check_medium(med)
    host = _medium(sig.copy())
    assert med.__dict__["sigma_t_max"] == host.sigma_t_max
    assert med.__dict__["sigma_t_mean"] == pytest.approx(host.sigma_t_mean, rel=1e-12)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -1.0])
@pytest.mark.parametrize("backend", ["numpy", "warp-cpu"])
def test_bad_extinction_refused_in_the_hosts_words(bad, backend):
    """A Renderer on the device refuses NaN, inf and negative extinction with
    the host check's own line."""
    if backend == "warp-cpu":
        pytest.importorskip("warp")
    sig = _grid()
    sig[2, 3, 4] = bad
    with pytest.raises(MethodError) as host:
        check_extinction(sig)
    scene = scene_from_dict({"volume": {"source": "sphere", "resolution": [4, 4, 4]},
                             "camera": {"width": 4, "height": 4}})
    with pytest.raises(MethodError) as dev:
        Renderer(scene, backend, medium=_medium(sig))
    assert str(dev.value) == str(host.value)


@pytest.mark.parametrize("jitter", ["fixed", "rotated", "blue_noise"])
@pytest.mark.parametrize("lookup", [False, True])
def test_tap_tables_closed_form(jitter, lookup):
    """Tap ``k`` of slice ``i``: the Vogel point ``p_k`` turned by the slice's
    angle and scaled by ``r`` (``r sqrt(max(i, 1))`` at lookup, where
    ``blue_noise`` turns as ``rotated``; unturned while propagating, the kernel
    turning it per texel), element by element."""
    pytest.importorskip("warp")
    from gpu_warp.light_buffer import TapTables
    n, taps, r = 5, 6, 1.7
    t = TapTables(jitter, n, taps)
    got = t.lookup(r) if lookup else t.propagate(r)
    pat = tap_pattern(taps)
    for i in range(n):
        rad = r * math.sqrt(max(i, 1)) if lookup else r
        jit = "rotated" if (lookup and jitter == "blue_noise") else jitter
        a = 0.0 if jit == "blue_noise" else pattern_rotation(jit, i, 1, 1)
        for k, (x, y) in enumerate(pat):
            want = (rad * (x * math.cos(a) - y * math.sin(a)),
                    rad * (x * math.sin(a) + y * math.cos(a)))
            np.testing.assert_allclose(got[i, k], want, rtol=1e-6, atol=1e-7)
