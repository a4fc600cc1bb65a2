"""The independent peer renderers (Mitsuba 3, VTK) and their mapping of our scenes.

The Mitsuba tests validate the mapping on its own: the homogeneous slab's
single-scattering closed form (``docs/ALGORITHM.md`` section 6) fixes the
depth correspondence, the HG sign, the light direction and irradiance units;
a box silhouette fixes the camera (fov, orthographic extent, aspect); a
corner-only volume fixes the image orientation.
"""
from __future__ import annotations

import math
import os

import numpy as np
import pytest

from volgi.camera import camera_rays, ray_box
from volgi.medium import GridMedium
from volgi.scene import CameraSpec, LightSpec, MediumSpec, PhaseSpec, Scene, VolumeSpec

pytestmark = pytest.mark.peer

E = (1.0, 2.0, 0.5)


def _slab(g, light_deg, view_deg, tau=0.5, w=0.8, t=0.5, ptype="hg"):
    """Slab y in [-t/2, t/2] (wide in x, z), light and orthographic view in the x-y plane."""
    wl = (math.sin(math.radians(light_deg)), -math.cos(math.radians(light_deg)), 0.0)
    dv = np.array([math.sin(math.radians(view_deg)), -math.cos(math.radians(view_deg)), 0.0])
    top = np.array([0.0, t / 2, 0.0])
    cam = CameraSpec("orthographic", position=tuple(top - 3.0 * dv), target=tuple(top),
                     up=(0.0, 0.0, -1.0), extent=0.1, width=16, height=16)
    scene = Scene("slab", VolumeSpec("constant"),
                  medium=MediumSpec(albedo=(w, w, w), phase=PhaseSpec(ptype, g)),
                  light=LightSpec(direction=wl, irradiance=E), camera=cam)
    medium = GridMedium(np.full((2, 2, 2), tau / t, np.float32), (-20.0, -t / 2, -20.0),
                        (20.0, t / 2, 20.0), albedo_const=(w, w, w))
    mu0, mu = math.cos(math.radians(light_deg)), math.cos(math.radians(view_deg))
    return scene, medium, (wl, dv, mu0, mu, tau, w)


def _closed_form(spec, geom):
    from bench.peers.mitsuba_peer import phase_value
    wl, dv, mu0, mu, tau, w = geom
    p = float(phase_value(spec, np.dot(wl, -dv)))
    return w * np.asarray(E) * p * mu0 / (mu0 + mu) * (1.0 - math.exp(-tau * (1 / mu0 + 1 / mu)))


def _corner_scene(width=32, height=32, cam_type="perspective"):
    """Density only in the +x, +y corner voxels of a 4^3 grid on [-1, 1]^3."""
    sig = np.zeros((4, 4, 4), np.float32)
    sig[:, 3, 3] = 6.0                       # (z, y, x): j = 3 (+y), i = 3 (+x)
    medium = GridMedium(sig, (-1.0, -1.0, -1.0), (1.0, 1.0, 1.0), albedo_const=(0.9, 0.9, 0.9))
    cam = CameraSpec(cam_type, position=(0.0, 0.0, 4.0), target=(0.0, 0.0, 0.0),
                     up=(0.0, 1.0, 0.0), fov=40.0, extent=2.5, width=width, height=height)
    scene = Scene("corner", VolumeSpec("corner"), medium=MediumSpec(albedo=(0.9,) * 3),
                  light=LightSpec(direction=tuple(np.array([0.3, -0.5, -0.8]) /
                                                  np.linalg.norm([0.3, -0.5, -0.8])),
                                  irradiance=(1.0, 1.0, 1.0), ambient=(0.2, 0.2, 0.2)),
                  camera=cam)
    return scene, medium


def _hit_mask(cam, bmin, bmax):
    o, d = camera_rays(cam)
    tn, tf = ray_box(o, d, bmin, bmax)
    return tn < tf


def _quadrant_fractions(img):
    lum = img.sum(axis=-1)
    h, w = lum.shape
    tot = lum.sum()
    return {"top_right": lum[: h // 2, w // 2:].sum() / tot,
            "top_left": lum[: h // 2, : w // 2].sum() / tot,
            "bottom_right": lum[h // 2:, w // 2:].sum() / tot}


# --- Mitsuba ---------------------------------------------------------------------------

@pytest.mark.parametrize("ptype,g,light_deg,view_deg", [
    ("hg", 0.6, 30.0, -40.0),
    ("hg", -0.5, 50.0, 10.0),
    ("isotropic", 0.0, 0.0, 20.0),
    ("schlick", 0.5, 30.0, 40.0),      # tabulated: checks tabphase's cosine convention
])
def test_mitsuba_slab_single_scattering_closed_form(ptype, g, light_deg, view_deg):
    pytest.importorskip("mitsuba")
    from bench.peers.mitsuba_peer import render_mitsuba
    scene, medium, geom = _slab(g, light_deg, view_deg, ptype=ptype)
    img, _ = render_mitsuba(scene, medium, spp=32, max_depth=1, seed=3)
    pix = img.reshape(-1, 3).astype(np.float64)
    mean = pix.mean(axis=0)
    se = pix.std(axis=0) / math.sqrt(pix.shape[0])
    ref = _closed_form(scene.medium.phase, geom)
    assert np.all(np.abs(mean - ref) <= 4.0 * se + 1e-3 * ref), (mean, ref, se)
    assert np.all(se < 0.05 * ref)


def test_mitsuba_depth_correspondence():
    """Our depth 1 = Mitsuba max_depth 2; depth 0 sees no scattered light; depth 2 adds."""
    pytest.importorskip("mitsuba")
    from bench.peers.mitsuba_peer import mitsuba_max_depth, mitsuba_scene_dict, render_mitsuba
    assert mitsuba_max_depth(1) == 2 and mitsuba_max_depth(-1) == -1
    scene, medium, geom = _slab(0.6, 30.0, 40.0)
    assert mitsuba_scene_dict(scene, medium, max_depth=1, spp=4)["integrator"]["max_depth"] == 2
    d0, _ = render_mitsuba(scene, medium, spp=8, max_depth=0)
    d1, _ = render_mitsuba(scene, medium, spp=16, max_depth=1)
    d2, _ = render_mitsuba(scene, medium, spp=16, max_depth=2)
    assert d0.max() == 0.0
    ref = _closed_form(scene.medium.phase, geom)
    assert abs(d1.mean(axis=(0, 1))[1] / ref[1] - 1.0) < 0.05
    assert d2.mean() > 1.3 * d1.mean()


def test_mitsuba_chromatic_extinction_and_albedo_grid():
    """Per-channel extinction (3-channel raw grid) and an albedo grid map channel by channel."""
    pytest.importorskip("mitsuba")
    from dataclasses import replace
    from bench.peers.mitsuba_peer import phase_value, render_mitsuba
    scene, medium, (wl, dv, mu0, mu, tau, w) = _slab(0.6, 30.0, -40.0)
    ext, alb = (1.0, 2.0, 0.5), (0.8, 0.4, 0.2)
    albedo = np.broadcast_to(np.asarray(alb, np.float32), (2, 2, 2, 3)).copy()
    medium = replace(medium, extinction=ext, albedo=albedo)
    img, _ = render_mitsuba(scene, medium, spp=32, max_depth=1, seed=5)
    p = float(phase_value(scene.medium.phase, np.dot(wl, -dv)))
    ref = np.array([alb[c] * E[c] * p * mu0 / (mu0 + mu)
                    * (1.0 - math.exp(-tau * ext[c] * (1 / mu0 + 1 / mu))) for c in range(3)])
    pix = img.reshape(-1, 3).astype(np.float64)
    se = pix.std(axis=0) / math.sqrt(pix.shape[0])
    assert np.all(np.abs(pix.mean(axis=0) - ref) <= 4.0 * se + 1e-3 * ref), (pix.mean(0), ref)


def test_mitsuba_white_furnace_ambient():
    """Albedo 1 under uniform ambient, background = ambient, unbounded depth: L = ambient."""
    pytest.importorskip("mitsuba")
    from dataclasses import replace
    from bench.peers.mitsuba_peer import render_mitsuba
    scene, _ = _corner_scene(16, 16)
    scene = replace(scene, light=LightSpec(irradiance=(0.0, 0.0, 0.0), ambient=(0.5, 0.5, 0.5)),
                    render=replace(scene.render, background=(0.5, 0.5, 0.5)))
    sig = np.random.default_rng(0).uniform(0.0, 4.0, (4, 4, 4)).astype(np.float32)
    medium = GridMedium(sig, (-1.0, -1.0, -1.0), (1.0, 1.0, 1.0))
    img, _ = render_mitsuba(scene, medium, spp=32, max_depth=-1)
    assert abs(img.mean() - 0.5) < 0.01, img.mean()


@pytest.mark.parametrize("cam_type", ["perspective", "orthographic"])
def test_mitsuba_camera_silhouette(cam_type):
    """A dense box covers exactly the pixels whose camera_rays hit it (non-square image)."""
    pytest.importorskip("mitsuba")
    from bench.peers.mitsuba_peer import render_mitsuba
    scene, _ = _corner_scene(width=40, height=24, cam_type=cam_type)
    bmin, bmax = (-0.8, -0.5, -0.6), (0.6, 0.7, 0.6)
    medium = GridMedium(np.full((2, 2, 2), 20.0, np.float32), bmin, bmax,
                        albedo_const=(0.9, 0.9, 0.9))
    img, _ = render_mitsuba(scene, medium, spp=16, max_depth=1)
    ours = _hit_mask(scene.camera, bmin, bmax)
    theirs = img.sum(axis=-1) > 0.0
    iou = (ours & theirs).sum() / (ours | theirs).sum()
    assert iou > 0.85, iou
    # interior pixels (away from the silhouette) agree exactly
    from scipy.ndimage import binary_erosion
    assert np.all(theirs[binary_erosion(ours)])
    assert not np.any(theirs[binary_erosion(~ours)])


def test_mitsuba_orientation_corner():
    pytest.importorskip("mitsuba")
    from bench.peers.mitsuba_peer import render_mitsuba
    scene, medium = _corner_scene()
    # where our convention puts the corner: the region where trilinear density is > 0
    ours = _hit_mask(scene.camera, (0.25, 0.25, -1.0), (1.0, 1.0, 1.0))
    h, w = ours.shape
    assert ours[: h // 2, w // 2:].sum() == ours.sum() > 0       # top right in ours
    img, _ = render_mitsuba(scene, medium, spp=16, max_depth=1)
    assert np.isfinite(img).all() and img.max() > 0
    assert _quadrant_fractions(img)["top_right"] > 0.95


# --- VTK -------------------------------------------------------------------------------

def _vtk_or_skip(scene, medium):
    pytest.importorskip("vtk")
    pytest.importorskip("pyvista")
    from bench.peers.vtk_peer import VTKUnavailable, render_vtk
    if not os.environ.get("DISPLAY"):
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkOSOpenGLRenderWindow")
        try:
            import ctypes.util
            if ctypes.util.find_library("OSMesa") is None:
                pytest.skip("no display and no libOSMesa (apt-get install libosmesa6)")
        except Exception:
            pass
    try:
        return render_vtk(scene, medium)
    except VTKUnavailable as exc:
        pytest.skip(f"VTK cannot make an off-screen OpenGL context: {exc}")


def test_vtk_renders_corner_offscreen():
    scene, medium = _corner_scene()
    img, seconds, notes = _vtk_or_skip(scene, medium)
    assert img.shape == (32, 32, 3) and img.dtype == np.float32
    assert np.isfinite(img).all() and img.max() > 0.0
    assert notes and all(isinstance(n, str) for n in notes)
    fr = _quadrant_fractions(img)
    assert fr["top_right"] > 0.9, fr


def test_vtk_silhouette_orthographic():
    scene, _ = _corner_scene(width=40, height=24, cam_type="orthographic")
    bmin, bmax = (-0.8, -0.5, -0.6), (0.6, 0.7, 0.6)
    medium = GridMedium(np.full((4, 4, 4), 20.0, np.float32), bmin, bmax,
                        albedo_const=(0.9, 0.9, 0.9))
    img, _, _ = _vtk_or_skip(scene, medium)
    # VTK stops at the outer voxel centres: compare with the box shrunk by half a voxel
    vs = np.subtract(bmax, bmin) / 4
    inner = _hit_mask(scene.camera, np.add(bmin, vs / 2), np.subtract(bmax, vs / 2))
    lum = img.sum(axis=-1)
    theirs = lum > 0.75 * lum.max()       # VTK's edge fragments are partly covered
    iou = (inner & theirs).sum() / (inner | theirs).sum()
    assert iou > 0.85, iou
    assert not np.any(lum[~inner] > 0.75 * lum.max())


def test_vtk_anisotropy_sign_matches_ours():
    """VTK's ScatteringAnisotropy g > 0 is bright when the light shines towards the eye."""
    from dataclasses import replace
    scene, _ = _corner_scene(32, 32)
    medium = GridMedium(np.full((8, 8, 8), 1.0, np.float32), (-0.5,) * 3, (0.5,) * 3,
                        albedo_const=(0.9,) * 3)
    towards_eye = tuple(np.array([0.0, -0.3, 1.0]) / np.linalg.norm([0.0, -0.3, 1.0]))
    means = {}
    for g in (0.7, -0.7):
        s = replace(scene, light=LightSpec(direction=towards_eye),
                    medium=replace(scene.medium, phase=PhaseSpec("hg", g)))
        means[g] = _vtk_or_skip(s, medium)[0].mean()
    assert means[0.7] > 3.0 * means[-0.7], means
