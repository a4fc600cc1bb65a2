"""Sample streams: a small image traced in several streams a pixel.

On CUDA a pixel of a small image is traced in several sample streams, each
with rows of its own in the sums, added in stream order at the end
(:func:`gpu_warp.pathtrace.sample_streams`). The kernel's logic is the same on
every device, so these checks run on Warp's CPU device with ``streams`` given.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import measure  # noqa: F401  (registers the backends)
from bench.planner_pilots_eval import blob_scene
from gpu_warp.pathtrace import STREAM_THREADS, render_pathtrace, sample_streams
from volgi.features import plan_features
from volgi.render import resident_renderer

from tests.devices import DEVICES


@pytest.fixture(scope="module")
def blob():
    sc, med = blob_scene("side", size=16, n=16)
    return sc, med, resident_renderer(sc, med, "warp-cpu")


def test_every_stream_traces_its_share_of_the_samples(blob):
    """An empty medium: every path sees the background once, so the image is
    the background exactly when the streams' counts add up to ``spp`` (10
    samples over 4 streams: 3, 3, 2, 2 a launch of 10; one launch more or less
    anywhere would scale it)."""
    sc, med, _ = blob
    empty = dataclasses.replace(med, sigma_t=np.zeros_like(med.sigma_t))
    scene = sc.with_render(background=(0.3, 0.5, 0.7))
    rd = resident_renderer(scene, empty, "warp-cpu")
    for spp, batch in ((10, 1), (10, 16), (7, 2)):
        r = rd.render("pathtrace", scene=scene, spp=spp, seed=1, streams=4, batch_spp=batch)
        assert r.info["spp"] == spp and r.info["streams"] == 4
        np.testing.assert_allclose(r.image.reshape(-1, 3), [[0.3, 0.5, 0.7]] * (16 * 16),
                                   rtol=1e-6)


def test_streams_agree_with_one_stream_within_their_standard_errors(blob):
    """Four streams against one (other seeds, so independent): over the pixels
    the medium covers, the mean squared z-score of their difference is 1
    within 0.25 (348 pixels x 3 channels, heavy-tailed: two one-stream renders
    give 1.06 here), and the standard errors match to 10%."""
    _, _, rd = blob
    one = rd.render("pathtrace", spp=256, seed=5, streams=1)
    four = rd.render("pathtrace", spp=256, seed=3, streams=4)
    s = np.sqrt(one.std_error ** 2 + four.std_error ** 2)
    m = s > 0
    z = (one.image - four.image)[m] / s[m]
    assert m.sum() > 300 and 0.75 < float(np.mean(z * z)) < 1.25
    assert float(np.mean(four.std_error)) == pytest.approx(float(np.mean(one.std_error)),
                                                           rel=0.1)


@pytest.mark.parametrize("device", DEVICES)
def test_the_streams_a_device_picks_agree_with_one_stream(device):
    """On each device, :func:`sample_streams`' own choice (on CUDA at 16x16 and
    256 spp: 256 streams of one sample a launch) against one stream, with the
    criterion of the test above."""
    sc, med = blob_scene("side", size=16, n=16)
    feats = plan_features(sc, "pathtrace", med)
    auto = render_pathtrace(sc, med, device, feats, spp=256, seed=3)
    one = render_pathtrace(sc, med, device, feats, spp=256, seed=5, streams=1)
    assert auto.info["streams"] == sample_streams(device, (16, 16), 256, 16)
    s = np.sqrt(one.std_error ** 2 + auto.std_error ** 2)
    m = s > 0
    z = (one.image - auto.image)[m] / s[m]
    assert m.sum() > 300 and 0.75 < float(np.mean(z * z)) < 1.25


def test_a_streamed_image_is_the_same_every_run(blob):
    _, _, rd = blob
    a = rd.render("pathtrace", spp=64, seed=3, streams=4)
    b = rd.render("pathtrace", spp=64, seed=3, streams=4)
    np.testing.assert_array_equal(a.image, b.image)
    np.testing.assert_array_equal(a.std_error, b.std_error)


def test_the_guides_are_the_streams_mean(blob):
    """The denoiser's first-hit albedo guide over four streams is the blob's
    constant albedo (0.95) times the share of a pixel's samples that hit it: at
    most 1 (a guide summed over streams but divided by one stream's samples would
    reach 4), the same in every channel, and near one stream's guide."""
    _, _, rd = blob
    four = rd.render("pathtrace", spp=64, seed=3, streams=4, aov=True).info["aov_albedo"]
    one = rd.render("pathtrace", spp=64, seed=5, streams=1, aov=True).info["aov_albedo"]
    hit = four.max(axis=-1) > 0
    assert four.shape == (16, 16, 3) and hit.sum() > 50
    frac = four[hit] / 0.95
    assert float(frac.max()) <= 1.0 + 1e-5 and np.allclose(frac[:, 0], frac[:, 2], rtol=1e-5)
    assert float(four.mean()) == pytest.approx(float(one.mean()), rel=0.05)


def test_how_many_streams():
    """One on a CPU device; on CUDA enough for STREAM_THREADS threads, at most
    one a sample."""
    assert sample_streams("cpu", (32, 32), 4096, 16) == 1
    assert sample_streams("cuda:0", (32, 32), 4096, 16) == STREAM_THREADS // 1024
    assert sample_streams("cuda:0", (16, 16), 32, 16) == 32
    assert sample_streams("cuda:0", (512, 512), 4096, 16) == 1
    assert sample_streams("cuda:0", (32, 32), 4, 16) == 4
    assert sample_streams("cuda:0", (1, 1), 1, 16) == 1
