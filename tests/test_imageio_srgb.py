"""``volgi.imageio.to_srgb8``: the 8-bit display encoding of linear radiance.

It runs :func:`volgi.imageio.to_srgb_float`'s operations in place (the explorer
encodes every 512^2 frame with it). The expected values are
``round(255 to_srgb_float(x))``, the documented composition, and colour-science's
sRGB encoding (``colour.cctf_encoding``, IEC 61966-2-1) of the clipped input, on
random values and on the curve's edges: its break point, black, white, over-white,
negative, NaN and both infinities.
"""
from __future__ import annotations

import warnings

import colour
import numpy as np
import pytest

from volgi.imageio import to_srgb8, to_srgb_float

EDGES = np.array([0.0, 1e-30, 0.0031308, 0.0031308 * (1 + 1e-9), 0.0031308 * (1 - 1e-9),
                  1e-3, 0.5, 0.9999, 1.0, 1.0 + 1e-7, 2.0, -1.0, 3e38, -3e38,
                  np.nan, np.inf, -np.inf])


@pytest.mark.parametrize("exposure", [1.0, 1.3, 0.01, 77.0])
def test_to_srgb8_is_the_documented_composition(exposure):
    rng = np.random.default_rng(7)
    for x in (rng.random((64, 64, 3)).astype(np.float32), EDGES.reshape(1, -1, 1).repeat(3, 2),
              np.linspace(0.0, 1.0, 100001).reshape(1, -1, 1).repeat(3, 2)):
        want = np.round(to_srgb_float(x, exposure) * 255.0).astype(np.uint8)
        with warnings.catch_warnings():
            warnings.simplefilter("error")      # no NaN reaches a cast to uint8
            got = to_srgb8(x, exposure)
        assert got.dtype == np.uint8 and np.array_equal(got, want)


def test_to_srgb8_against_colour_science():
    lin = np.linspace(0.0, 1.0, 4097)
    want = np.round(np.asarray(colour.cctf_encoding(lin, function="sRGB")) * 255.0)
    got = to_srgb8(lin.reshape(1, -1, 1).repeat(3, 2))[0, :, 0]
    assert np.max(np.abs(got.astype(np.int64) - want.astype(np.int64))) == 0
    edges = to_srgb8(EDGES.reshape(1, -1, 1).repeat(3, 2), 1.0)[0, :, 0]
    assert list(edges[-3:]) == [0, 255, 0] and edges[0] == 0 and edges[8] == 255
