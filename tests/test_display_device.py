"""The explorer's display on a Warp device against its NumPy twin on the host.

:class:`volgi_explore.display.DeviceDisplay` (kernels of :mod:`gpu_warp.display`)
makes the sRGB bytes, the error map and the relative L2 that
:func:`volgi_explore.display.image_url` and :func:`~volgi_explore.display.compare`
make in NumPy (the expected values: :func:`volgi.imageio.to_srgb8`,
:func:`bench.thumbnails.heat_rgb8` of :func:`bench.thumbnails.error_map`, and
scikit-image's ``normalized_root_mse``). Both compute in float64; a value on a
rounding boundary may land one code apart (a power or a logarithm one ulp
apart), so bytes may differ by at most 1 in at most 1e-4 of the values, and the
relative L2 agrees to 1e-9. Images hold the edges: black, the sRGB break, white,
over-white, negative, NaN and inf pixels.
"""
from __future__ import annotations

import base64
import io

import numpy as np
import pytest
from PIL import Image

from bench.thumbnails import error_map, heat_rgb8
from measure.metrics import exposure_for, rel_l2
from tests.devices import DEVICES
from volgi.imageio import to_srgb8
from volgi_explore import display


def _decode(url: str) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(base64.b64decode(url.split(",", 1)[1]))))


def _images(seed=3, h=48, w=40):
    rng = np.random.default_rng(seed)
    img = (rng.random((h, w, 3)) * 1.5).astype(np.float32)
    truth = (img * (1.0 + 0.2 * rng.standard_normal((h, w, 3)))).astype(np.float64)
    edges = np.array([0.0, 0.0031308, 0.0031308 * (1 + 1e-9), 1.0, 3.0, -1.0, np.nan, np.inf],
                     np.float32)
    img[0, :edges.size, 0] = edges
    img[1, :edges.size] = edges[:, None]
    return img, np.abs(truth)


def _close_bytes(a: np.ndarray, b: np.ndarray):
    diff = np.abs(a.astype(np.int64) - b.astype(np.int64))
    assert a.shape == b.shape and diff.max() <= 1 and np.mean(diff > 0) <= 1e-4


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("exposure", [1.0, 0.37, 12.0])
def test_device_srgb_equals_host(device, exposure):
    img, _ = _images()
    dd = display.DeviceDisplay(device)
    got = _decode(dd.image_url(img, exposure))
    _close_bytes(got, to_srgb8(img, exposure))
    _close_bytes(_decode(display.image_url(img, exposure)), to_srgb8(img, exposure))


@pytest.mark.parametrize("device", DEVICES)
def test_device_error_map_and_rel_l2_equal_host(device):
    img, truth = _images()
    img = np.nan_to_num(img, nan=0.0, posinf=2.0)      # the live image is finite
    scale = exposure_for(truth)
    dd = display.DeviceDisplay(device)
    heat_url, rel = dd.compare(img, truth, scale, key=("t", 1))
    _close_bytes(_decode(heat_url), heat_rgb8(error_map(img, truth, scale)))
    assert rel == pytest.approx(rel_l2(truth, img), rel=1e-9)
    host_url, host_rel = display.compare(img, truth, scale)
    assert host_rel == pytest.approx(rel, rel=1e-9)
    _close_bytes(_decode(heat_url), _decode(host_url))
    assert dd.compare(img, truth[:4], scale, key=("t", 2)) == (None, None)
    black = np.zeros_like(truth)
    _, rel0 = dd.compare(img, black, 1.0, key=("t", 3))
    assert rel0 == pytest.approx(rel_l2(black, img), rel=1e-9)


@pytest.mark.parametrize("backend, on_device", [
    ("numpy", False), ("torch", False), ("warp-cpu", False),
    pytest.param("warp-cuda", True, marks=pytest.mark.skipif(
        "not __import__('gpu_warp.device', fromlist=['x']).cuda_available()",
        reason="no CUDA device"))])
def test_engine_displays_on_the_device_only_for_warp_on_cuda(backend, on_device):
    from types import SimpleNamespace

    from volgi_explore.engine import Engine
    stub = SimpleNamespace(_displays={})
    got = Engine._device_display(stub, backend)
    assert (got is not None) == on_device
    if on_device:
        assert Engine._device_display(stub, backend) is got      # one per backend
