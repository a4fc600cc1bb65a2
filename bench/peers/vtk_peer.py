"""VTK's GPU ray-cast volume mapper as a (rough, interactive-grade) peer renderer.

:func:`render_vtk` renders a :class:`volgi.scene.Scene` with its
:class:`volgi.medium.GridMedium` through pyvista off screen. Without a display
it asks for VTK's OSMesa window (``VTK_DEFAULT_OPENGL_WINDOW =
vtkOSOpenGLRenderWindow``, Debian's ``libosmesa6``, Mesa llvmpipe); set the
variable before VTK creates its first window. VTK and pyvista are imported
lazily.

What maps:

- sigma_t becomes the scalar field of a ``vtkImageData`` (points at our voxel
  centres: origin ``box_min + voxel / 2``, spacing = voxel size, x fastest,
  which is the C-order ravel of our ``(z, y, x)`` array), linearly
  interpolated. The scalar opacity transfer function maps ``s`` to
  ``1 - exp(-s * u)`` with ``SetScalarOpacityUnitDistance(u)``; VTK corrects
  an opacity ``a`` at sample spacing ``ds`` to ``1 - (1 - a)^(ds / u)``, which
  then equals ``1 - exp(-sigma_t ds)``, our per-sample opacity. The function is
  tabulated at :data:`OPACITY_POINTS` points (VTK interpolates linearly).
- Colour = constant albedo (colour transfer function).
- Light: a scene light (``positional = False``) from ``-w_l`` towards the
  origin, colour ``E / max(E)``, intensity 1; shading on, diffuse 1,
  specular 0, ambient coefficient ``mean(ambient) / max(E)``.
- Volumetric scattering: ``SetVolumetricScatteringBlending(2)`` (volumetric
  only, no gradient shading), ``SetGlobalIlluminationReach(1)`` (shadow rays
  across the whole volume), ``SetScatteringAnisotropy(g)`` for HG (VTK's own
  Henyey-Greenstein; isotropic -> 0). Its sign is ours: g > 0 is bright when
  the light shines towards the eye (checked in ``tests/test_peers.py``).
- Camera: position, focal point, view up, vertical view angle (perspective) or
  parallel projection with parallel scale ``extent / 2``; window size W x H;
  black background.
- Frame buffer: VTK writes the shaded colours into an 8-bit RGB buffer
  without any transfer curve (``UseSRGBColorSpace`` off), so code values
  ``/ 255`` are taken as linear, in units of ``max(E)``, and multiplied by it.
  With ``framebuffer="srgb"`` they are instead decoded with the sRGB EOTF
  (for comparing against viewers that treat VTK's output as sRGB).
  pyvista's screenshot already flips OpenGL's bottom-up rows, so row 0 is the
  top (checked with an asymmetric volume in ``tests/test_peers.py``).

What does not map (returned as ``notes``):

- absolute radiance: VTK's shading is a lighting model, not the RTE (no
  ``1/(4 pi)`` normalisation, single scattering only, shadows by VTK's own
  shadow rays); compare shapes and orientation, not values;
- values above ``max(E)`` clip and everything is quantised to 8 bits;
- spatially varying albedo (its mean is used), chromatic extinction (its mean
  is used), emission, phase functions other than HG/isotropic (HG with the
  scene's ``g`` if it has one, else isotropic), multiple scattering;
- VTK renders between the outer voxel centres: the half-voxel shell at the
  box faces, which our clamp-at-border convention fills, is missing.
"""
from __future__ import annotations

import os
import time

import numpy as np

from volgi.medium import GridMedium
from volgi.scene import Scene

OPACITY_POINTS = 64


class VTKUnavailable(RuntimeError):
    """VTK could not create an off-screen OpenGL context."""


def srgb_to_linear(v: np.ndarray) -> np.ndarray:
    """The sRGB EOTF: code values in [0, 1] to linear."""
    v = np.asarray(v, dtype=np.float32)
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4).astype(np.float32)


def _vtk_image(medium: GridMedium, values: np.ndarray):
    import vtk
    from vtk.util.numpy_support import numpy_to_vtk
    nz, ny, nx = values.shape
    vs = medium.voxel_size
    img = vtk.vtkImageData()
    img.SetDimensions(nx, ny, nz)
    img.SetSpacing(*vs)
    img.SetOrigin(*(medium.box_min[a] + 0.5 * vs[a] for a in range(3)))
    arr = numpy_to_vtk(np.ascontiguousarray(values, dtype=np.float32).ravel(), deep=True)
    arr.SetName("sigma_t")
    img.GetPointData().SetScalars(arr)
    return img


def _mapped_medium(scene: Scene, medium: GridMedium):
    """What of the medium VTK gets: ``(sigma_t, albedo, g, notes)`` (see the module notes)."""
    notes = ["absolute radiance: VTK's lighting model is not the RTE (single scattering, "
             "own phase normalisation); compare shapes, not values",
             "8-bit frame buffer: values clip at max(E) and are quantised",
             "the half-voxel shell at the box faces is not rendered (VTK stops at voxel centres)"]
    sig = np.asarray(medium.sigma_t, dtype=np.float32)
    if len(set(medium.extinction)) > 1:
        notes.append("chromatic extinction: mean extinction used")
    sig = sig * np.float32(np.mean(medium.extinction))
    if medium.albedo is not None:
        albedo = tuple(float(c) for c in medium.albedo.reshape(-1, 3).mean(axis=0))
        notes.append("spatially varying albedo: its mean is used")
    else:
        albedo = tuple(float(c) for c in medium.albedo_const)
    if medium.emission is not None or scene.medium.emission is not None:
        notes.append("emission: not mapped")
    phase = scene.medium.phase
    if phase.type == "hg":
        g = float(phase.g)
    elif phase.type == "isotropic":
        g = 0.0
    else:
        g = float(getattr(phase, "g", 0.0))
        notes.append(f"phase {phase.type!r}: VTK has only HG; used HG with g={g}")
    if any(c != 0.0 for c in scene.render.background):
        notes.append("background: rendered black")
    return sig, albedo, g, notes


def _volume_property(sig: np.ndarray, unit: float, albedo, g: float, ambient: float):
    """Opacity ``1 - exp(-s * unit)`` per unit distance ``unit``, colour = albedo,
    shading with VTK's HG anisotropy ``g``, ambient coefficient ``ambient``."""
    import vtk
    smax = float(sig.max()) if sig.size else 0.0
    otf = vtk.vtkPiecewiseFunction()
    if smax > 0.0:
        for s in np.linspace(0.0, smax, OPACITY_POINTS):
            otf.AddPoint(float(s), float(-np.expm1(-s * unit)))
    else:
        otf.AddPoint(0.0, 0.0)
        otf.AddPoint(1.0, 0.0)
    ctf = vtk.vtkColorTransferFunction()
    ctf.AddRGBPoint(0.0, *albedo)
    ctf.AddRGBPoint(max(smax, 1.0), *albedo)
    prop = vtk.vtkVolumeProperty()
    prop.SetScalarOpacity(otf)
    prop.SetColor(ctf)
    prop.SetScalarOpacityUnitDistance(unit)
    prop.SetInterpolationTypeToLinear()
    prop.ShadeOn()
    prop.SetAmbient(ambient)
    prop.SetDiffuse(1.0)
    prop.SetSpecular(0.0)
    prop.SetScatteringAnisotropy(max(-0.99, min(0.99, g)))
    return prop


def _volume(medium: GridMedium, sig: np.ndarray, prop, sample_distance: float):
    """The ``vtkVolume``: GPU ray casting, volumetric scattering only, shadow rays
    across the whole volume."""
    import vtk
    mapper = vtk.vtkGPUVolumeRayCastMapper()
    mapper.SetInputData(_vtk_image(medium, sig))
    mapper.SetBlendModeToComposite()
    mapper.SetAutoAdjustSampleDistances(False)
    mapper.SetSampleDistance(float(sample_distance))
    mapper.SetVolumetricScatteringBlending(2.0)
    mapper.SetGlobalIlluminationReach(1.0)
    volume = vtk.vtkVolume()
    volume.SetMapper(mapper)
    volume.SetProperty(prop)
    return volume


def _set_camera(vc, cam) -> None:
    """Our camera on VTK's: position, focal point, view up, fov or parallel scale."""
    vc.SetPosition(*map(float, cam.position))
    vc.SetFocalPoint(*map(float, cam.target))
    vc.SetViewUp(*map(float, cam.up))
    if cam.type == "orthographic":
        vc.ParallelProjectionOn()
        vc.SetParallelScale(0.5 * float(cam.extent))
    else:
        vc.ParallelProjectionOff()
        vc.SetUseHorizontalViewAngle(False)
        vc.SetViewAngle(float(cam.fov))


def _screenshot(scene: Scene, volume, colour: np.ndarray) -> np.ndarray:
    """Render ``volume`` off screen under the sun (light colour ``colour``);
    the 8-bit RGB(A) frame buffer, row 0 at the top."""
    import pyvista as pv
    import vtk
    cam = scene.camera
    pl = pv.Plotter(off_screen=True, window_size=(int(cam.width), int(cam.height)),
                    lighting="none")
    try:
        pl.set_background("black")
        pl.renderer.AddVolume(volume)
        light = vtk.vtkLight()
        light.SetLightTypeToSceneLight()
        light.SetPositional(False)
        wl = np.asarray(scene.light.direction, dtype=np.float64)
        light.SetFocalPoint(0.0, 0.0, 0.0)
        light.SetPosition(*(-wl))            # light travels from Position to FocalPoint
        light.SetColor(*colour)
        light.SetIntensity(1.0)
        light.SetAmbientColor(1.0, 1.0, 1.0)
        pl.renderer.AddLight(light)
        _set_camera(pl.renderer.GetActiveCamera(), cam)
        pl.renderer.ResetCameraClippingRange()
        pl.camera_set = True                 # keep pyvista from resetting our camera
        try:
            shot = pl.screenshot(return_img=True)
        except Exception as exc:  # no context, shader compile failure
            raise VTKUnavailable(f"VTK off-screen render failed: {exc}") from exc
    finally:
        pl.close()
    if shot is None or shot.size == 0:
        raise VTKUnavailable("VTK returned no frame buffer")
    return shot


def render_vtk(scene: Scene, medium: GridMedium, *, framebuffer: str = "linear",
               sample_distance: float | None = None) -> tuple[np.ndarray, float, list[str]]:
    """Render ``scene`` with VTK's GPU ray caster (volumetric scattering mode).

    Parameters
    ----------
    scene : Scene
    medium : GridMedium
    framebuffer : {"linear", "srgb"}
        How the 8-bit frame buffer is turned into floats (see module notes).
    sample_distance : float, optional
        Ray-cast step in world units; default a quarter of the smallest voxel
        side.

    Returns
    -------
    image : ndarray
        ``(H, W, 3)`` float32, row 0 at the top, roughly linear (see notes).
    seconds : float
        Wall time of setup plus the render and read-back.
    notes : list of str
        What of the scene could not be mapped.

    Raises
    ------
    VTKUnavailable
        When no off-screen OpenGL context can be made.
    """
    if framebuffer not in ("linear", "srgb"):
        raise ValueError(f"framebuffer: expected 'linear' or 'srgb', got {framebuffer!r}")
    if not os.environ.get("DISPLAY"):
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkOSOpenGLRenderWindow")
    t0 = time.perf_counter()
    sig, albedo, g, notes = _mapped_medium(scene, medium)
    unit = float(min(medium.voxel_size))
    e = np.asarray(scene.light.irradiance, dtype=np.float64)
    emax = float(e.max()) if e.max() > 0 else 1.0
    prop = _volume_property(sig, unit, albedo, g, float(np.mean(scene.light.ambient)) / emax)
    volume = _volume(medium, sig, prop, sample_distance or 0.25 * unit)
    shot = _screenshot(scene, volume, e / emax)
    code = np.asarray(shot[..., :3], dtype=np.float32) / 255.0   # row 0 = top (pyvista flips)
    lin = code if framebuffer == "linear" else srgb_to_linear(code)
    image = np.nan_to_num(lin * np.float32(emax)).astype(np.float32)
    return image, time.perf_counter() - t0, notes


def bench_render(scene: Scene, medium: GridMedium, *, spp: int, max_depth: int,
                 gpu: bool) -> tuple[np.ndarray, float, list[str]]:
    """The :data:`bench.peers.PEERS` entry: :func:`render_vtk` with its defaults
    (a ray caster: ``spp``, ``max_depth`` and ``gpu`` do not apply; VTK picks
    its OpenGL device itself)."""
    return render_vtk(scene, medium)
