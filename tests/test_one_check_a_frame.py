"""A method that adds a part of its own to the slicer's frame checks the sum once.

``diffusion`` and ``photon_grid`` take the Warp slicer's frame unchecked
(:func:`gpu_warp.slicer.render_half_angle_part`) and check what they return:
one count and read-back a frame, and a non-finite pixel of either part still
stops the frame (NaN and inf survive the sum).
"""
from __future__ import annotations

import numpy as np
import pytest

import measure  # noqa: F401  (registers the backends)
import gpu_warp.diffusion as gd
import gpu_warp.photon_grid as gp
from bench.planner_pilots_eval import blob_scene
from gpu_warp.frame_image import DeviceImage
from volgi.render import resident_renderer

MODULES = {"diffusion": gd, "photon_grid": gp}


@pytest.fixture
def blob():
    sc, med = blob_scene("side", size=12, n=12)
    return sc.with_render(slices=16), med


@pytest.mark.parametrize("method", sorted(MODULES))
def test_one_check_a_frame(method, blob, monkeypatch):
    sc, med = blob
    rd = resident_renderer(sc, med, "warp-cpu")
    rd.render(method, scene=sc)
    calls = []
    inner = DeviceImage.check
    monkeypatch.setattr(DeviceImage, "check", lambda self, what: (calls.append(what),
                                                                   inner(self, what))[1])
    r = rd.render(method, scene=sc)
    assert calls == [method] and np.isfinite(r.image).all()


@pytest.mark.parametrize("bad", [np.nan, np.inf])
@pytest.mark.parametrize("method", sorted(MODULES))
def test_a_bad_pixel_in_the_slicers_part_stops_the_frame(method, bad, blob, monkeypatch):
    sc, med = blob
    mod = MODULES[method]
    inner = mod.render_half_angle_part

    def spoiled(*args, **kw):
        res = inner(*args, **kw)
        px = res.device_image.pixels.numpy()
        px[5] = (bad, 0.0, 0.0)
        res.device_image.pixels.assign(px)
        return res
    monkeypatch.setattr(mod, "render_half_angle_part", spoiled)
    with pytest.raises(FloatingPointError, match=method):
        resident_renderer(sc, med, "warp-cpu").render(method, scene=sc)
