"""The slicer's frame constants staged on the host (:class:`gpu_warp.frame.FrameStage`).

Expected values: the core's own frame geometry (:func:`volgi.camera.camera_frame`,
:func:`volgi.frame.setup_slicing`) and the scene's constants, rounded to float32
by NumPy where the struct field is float32, as the reference uploads them.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from gpu_warp.frame import FrameStage, setup_frame
from gpu_warp.geometry import FrameConsts
from volgi.camera import camera_frame
from volgi.frame import setup_slicing
from volgi.scene import CameraSpec, LightSpec, MediumSpec, RenderSpec, Scene, VolumeSpec
from volgi.transfer_functions import prepare_medium

from .devices import DEVICES


def _scene(x: float = 0.0) -> Scene:
    return Scene(name="stage", volume=VolumeSpec(source="sphere", resolution=(8, 8, 8)),
                 medium=MediumSpec(density_scale=2.0, albedo=(0.9, 0.8, 0.7),
                                   transport_colour=(0.3, 0.2, 0.1)),
                 light=LightSpec(direction=(0.3, 1.0, 0.2), irradiance=(1.0, 0.7, 0.1),
                                 ambient=(0.05, 0.04, 0.03)),
                 render=RenderSpec(slices=12, light_buffer=16, background=(0.1, 0.2, 0.3)),
                 camera=CameraSpec(position=(x, 0.6, 3.5), width=10, height=6))


@pytest.mark.parametrize("device", DEVICES)
def test_the_uploaded_constants_are_the_frames(device):
    import warp as wp
    sc = _scene()
    med = prepare_medium(sc)
    stage = FrameStage()
    fcs = wp.zeros(1, dtype=FrameConsts, device=device)
    _, sl = setup_frame(sc, med, 12, stage=stage)
    stage.upload(fcs)
    got = fcs.numpy()[0]
    cam = camera_frame(sc.camera)
    ref = setup_slicing(sc, med, 12, None, True, cam.forward)
    np.testing.assert_array_equal(got["camera"]["eye"], cam.eye)
    np.testing.assert_array_equal(got["camera"]["right"], cam.right)
    assert (got["camera"]["width"], got["camera"]["height"]) == (10, 6)
    np.testing.assert_array_equal(got["h"], ref.vectors.h)
    assert (got["s_min"], got["dh"], got["n_slices"]) == (ref.s_min, ref.dh, 12)
    np.testing.assert_array_equal(got["light"]["lu"], ref.light.lu)
    assert (got["light"]["res_u"], got["light"]["du"]) == (ref.light.res_u, ref.light.du)
    assert got["r_tex"] == ref.blur_radius_texels and got["ds_light"] == np.float32(ref.ds_light)
    np.testing.assert_array_equal(got["E"], np.float32(sc.light.irradiance))
    np.testing.assert_array_equal(got["background"], np.float32(sc.render.background))
    np.testing.assert_array_equal(got["transport"],
                                  1.0 - np.asarray(sc.medium.transport_colour, np.float32))
    np.testing.assert_array_equal(got["emission_const"], np.zeros(3, np.float32))
    np.testing.assert_array_equal(got["bmin"], med.box_min)
    assert sl.dh == ref.dh


def test_the_host_constants_follow_the_stage():
    """A renderer keeps one stage: what the host reads after a frame's setup
    is that frame's, also in the nested light frame."""
    sc = _scene()
    med = prepare_medium(sc)
    stage = FrameStage()
    first, _ = setup_frame(sc, med, 12, stage=stage)
    moved = dataclasses.replace(sc, camera=dataclasses.replace(sc.camera, position=(1.5, 0.6, 3.0)))
    again, sl = setup_frame(moved, med, 20, stage=stage)
    assert first is again and again.n_slices == 20
    np.testing.assert_array_equal(again.camera.eye, (1.5, 0.6, 3.0))
    assert again.light.du == sl.light.du and again.r_tex == sl.blur_radius_texels
