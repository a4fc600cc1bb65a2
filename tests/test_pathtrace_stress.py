"""``pathtrace`` on media built to stress its majorant grid (issue 27).

The companion of :mod:`tests.test_majorant_invariants` (which checks the
majorant grid's bound and the tracker directly; its media and quadrature are
shared from there): ``pathtrace`` matches the closed-form transmittance
(albedo 0) and, at ``max_depth=1``, ``raymarch_single`` (exact single
scattering) on a density step across a block boundary, a one-voxel wall and a
checkerboard of dense and empty blocks. With the one-voxel dilation dropped
from the device reduction these fail (``python -m tests.mutate majorant``).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from tests.devices import DEVICES
from tests.test_majorant_invariants import BLOCK, BOX, _checker, _optical_depth, _sheet, _step
from volgi.camera import ray_box as np_ray_box
from volgi.medium import GridMedium

from gpu_warp.pathtrace import render_pathtrace
from gpu_warp.raymarch import render_raymarch_single
from volgi.camera import camera_rays
from volgi.features import plan_features
from volgi.scene import (CameraSpec, LightSpec, MediumSpec, PhaseSpec, RenderSpec,
                         Scene, VolumeSpec)

#: the three media of issue 27 (16^3 on [-1, 1]^3, voxel 0.125 world units)
STRESS = {
    "step_across_block_boundary": _step((16, 16, 16), 2, BLOCK, value=1.5),
    "one_voxel_wall": _sheet((16, 16, 16), 2, BLOCK, value=10.0),
    "checkerboard_blocks": _checker((16, 16, 16), BLOCK, dense=1.2),
}


def _stress_scene(sigma, camera, albedo=0.8, extinction=(1.0, 1.0, 1.0),
                  background=(0.0, 0.0, 0.0), irradiance=(1.0, 1.0, 1.0)):
    scene = Scene("stress", VolumeSpec("stress"),
                  medium=MediumSpec(albedo=(albedo,) * 3, phase=PhaseSpec("hg", g=0.5),
                                    extinction=extinction),
                  light=LightSpec(direction=(0.45, -0.8, -0.4), irradiance=irradiance),
                  camera=camera, render=RenderSpec(method="pathtrace", background=background))
    medium = GridMedium(sigma_t=sigma, box_min=BOX[0], box_max=BOX[1],
                        albedo_const=(albedo,) * 3, extinction=extinction)
    return scene, medium


def _ortho_z(px=8):
    """Orthographic camera looking down -z at ``x, y in [-0.25, 0.25]``: pixel
    columns half a voxel apart across the block face ``x = 0`` (voxel 8)."""
    return CameraSpec(type="orthographic", position=(0.0, 0.0, 4.0), target=(0.0, 0.0, 0.0),
                      up=(0.0, 1.0, 0.0), extent=0.5, width=px, height=px)


def _ortho_x(px=8):
    """Orthographic camera looking along +x, through the one-voxel wall."""
    return CameraSpec(type="orthographic", position=(-4.0, 0.1, 0.05), target=(0.0, 0.1, 0.05),
                      up=(0.0, 1.0, 0.0), extent=1.0, width=px, height=px)


def _step_closed_form(camera):
    """Transmittance through the step along z: at voxel ``u`` across x the
    trilinear extinction is ``1.5 clamp(u - 7.5, 0, 1)``, constant along the
    chord of length 2 (closed form)."""
    o, _d = camera_rays(camera)
    u = (o[..., 0] + 1.0) / 0.125
    return np.exp(-1.5 * np.clip(u - 7.5, 0.0, 1.0) * 2.0)


#: (medium, camera, expected transmittance (H, W) or None for the quadrature)
TRANSMITTANCE_CASES = {
    "step_across_block_boundary": ("step_across_block_boundary", _ortho_z, _step_closed_form),
    # the wall's tent of width two voxels and height 10 integrates to 10 x 0.125
    "one_voxel_wall": ("one_voxel_wall", _ortho_x,
                       lambda cam: np.full((cam.height, cam.width), math.exp(-1.25))),
    "checkerboard_blocks": ("checkerboard_blocks",
                            lambda px=8: CameraSpec(position=(2.2, 1.4, 3.1), fov=30.0,
                                                    width=px, height=px), None),
}


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("case", list(TRANSMITTANCE_CASES))
def test_pathtrace_transmittance_on_stress_media(device, case):
    """Albedo 0 in front of a white background: each pixel is the chord's
    transmittance, the closed form (step, wall) or ``exp(-tau)`` of the
    quadrature (checkerboard); ``raymarch_single`` to 1e-4 and ``pathtrace``
    (binomial, 512 paths a pixel) within 4.5 standard errors per pixel and 4
    on the image mean."""
    name, cam_fn, closed = TRANSMITTANCE_CASES[case]
    cam = cam_fn()
    scene, medium = _stress_scene(STRESS[name], cam, albedo=0.0, background=(1.0, 1.0, 1.0))
    if closed is not None:
        expected = closed(cam)
    else:
        o, d = camera_rays(cam)
        o, d = o.reshape(-1, 3), d.reshape(-1, 3)
        t0, t1 = np_ray_box(o, d, *BOX)
        hit = t1 > t0
        tau = np.zeros(len(o))
        tau[hit] = _optical_depth(medium, o[hit], d[hit], (t0[hit], t1[hit]))[1][:, -1]
        expected = np.exp(-tau).reshape(cam.height, cam.width)
    assert expected.min() < 0.5       # the pixels see the medium
    feats = plan_features(scene, "pathtrace", medium)
    rm = render_raymarch_single(scene, medium, device, feats, tol=1e-5)
    np.testing.assert_allclose(rm.image[..., 0], expected, rtol=1e-4, atol=1e-6)
    pt = render_pathtrace(scene, medium, device, feats, spp=512, seed=4)
    img, se = pt.image[..., 0].astype(np.float64), pt.std_error[..., 0].astype(np.float64)
    binom = np.sqrt(expected * (1 - expected) / 512)
    assert np.all(np.abs(img - expected) <= 4.5 * binom), np.abs(img - expected) / binom
    assert abs(img.mean() - expected.mean()) <= 4 * np.sqrt((binom ** 2).sum()) / img.size
    # its own error bars too: the RMS standard error is the binomial one (to 10 %)
    np.testing.assert_allclose(np.sqrt(np.mean(se ** 2)), np.sqrt(np.mean(binom ** 2)), rtol=0.1)


@pytest.mark.parametrize("device", DEVICES)
def test_pathtrace_chromatic_step(device):
    """Chromatic extinction (1, 2.5, 0.4) on the step: channel ``c`` is the
    closed form at ``extinction[c] x`` the depth, each path tracking one channel
    at weight 3 (so 3 x binomial errors at a third of the paths)."""
    ext = (1.0, 2.5, 0.4)
    cam = _ortho_z()
    scene, medium = _stress_scene(STRESS["step_across_block_boundary"], cam, albedo=0.0,
                                  background=(1.0, 1.0, 1.0), extinction=ext)
    base = _step_closed_form(cam)
    pt = render_pathtrace(scene, medium, device, plan_features(scene, "pathtrace", medium),
                          spp=768, seed=12)
    for c, e in enumerate(ext):
        expected = base ** e
        # one channel a path: the estimate is 3 x Bernoulli(T) with probability 1/3
        sd = np.sqrt((3.0 * expected - expected ** 2) / 768)
        got = pt.image[..., c].astype(np.float64)
        assert np.all(np.abs(got - expected) <= 4.5 * sd)
        assert abs(got.mean() - expected.mean()) <= 4 * np.sqrt((sd ** 2).sum()) / got.size


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("name", list(STRESS))
def test_pathtrace_depth1_matches_raymarch_on_stress_media(device, name):
    """Lit by the sun, HG 0.5, albedo 0.8: ``pathtrace`` at ``max_depth=1`` is
    ``raymarch_single`` (exact single scattering, converged to 3e-4) within 4
    standard errors on the image mean and ``|z| < 3.5`` on 97 % of the lit
    pixels."""
    cam = CameraSpec(position=(0.9, 1.1, 3.2), fov=38.0, width=12, height=12)
    scene, medium = _stress_scene(STRESS[name], cam)
    feats = plan_features(scene, "pathtrace", medium)
    rm = render_raymarch_single(scene, medium, device, feats, tol=3e-4)
    pt = render_pathtrace(scene, medium, device, feats, spp=384, max_depth=1, seed=21)
    assert rm.info["converged"] and rm.image.max() > 0.005
    diff = pt.image.astype(np.float64) - rm.image
    se = pt.std_error.astype(np.float64)
    assert abs(diff.mean()) < 4 * np.sqrt((se ** 2).sum()) / diff.size
    lit = se > 1e-4
    assert lit.mean() > 0.15          # the wall is seen edge-on by few pixels
    assert np.mean(np.abs(diff[lit] / se[lit]) < 3.5) > 0.97
