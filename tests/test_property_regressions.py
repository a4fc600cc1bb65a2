"""Failing examples the property suite (:mod:`tests.test_properties`) found,
each as a fixed, minimal regression test with its physical expectation.

Fixed at the root: the surface-shading gradient overflowing float32,
ray_box dividing by a denormal direction component, and an all-zero emission
map letting [medium] emission through. A known limitation that stays (the
denoiser does not keep a constant image) is pinned as measured, so the test
fails when it changes either way; :mod:`tests.test_properties` leaves that
case out of its furnace property and names this test.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from cpu_reference.phase import phase_mean_cosine
from volgi.render import render
from volgi.scene import PhaseSpec
from volgi.scene_io import scene_from_dict
from volgi.transfer_functions import gradient_volume, prepare_medium


def _scene(**sections):
    """A 4^3 sphere filling a unit box, seen from inside, at 6x6 pixels."""
    d = {"volume": {"source": "sphere", "resolution": 4, "size": [1.0, 1.0, 1.0]},
         "medium": {"density_scale": 1.0, "albedo": 1.0, "phase": {"type": "isotropic"}},
         "light": {"direction": [0.0, -1.0, 0.0], "irradiance": 1.0},
         "camera": {"position": [0.0, 0.0, 0.25], "target": [0.0, -1.0, 0.25],
                    "up": [1.0, 0.0, 0.0], "fov": 179.9, "width": 6, "height": 6},
         "render": {"slices": 1, "light_buffer": 8}}
    for name, keys in sections.items():
        for key, value in keys.items():           # None removes a key
            if value is None:
                d.setdefault(name, {}).pop(key, None)
            else:
                d.setdefault(name, {})[key] = value
    return scene_from_dict(d, "regression.toml")


# --- fixed: surface shading on a dense medium ---------------------------------

@pytest.mark.parametrize("backend", ["numpy", "warp-cpu"])
@pytest.mark.parametrize("density", [1e30, 1e-25])
def test_surface_shading_of_a_dense_or_faint_medium_is_finite(backend, density):
    """Found by the bound property: density_scale 1e30, surface_shading 1,
    ambient 1 (sun off) gave NaN pixels on both backends, because |grad|^2
    (grad ~ 4e30 per world unit on 0.25-unit voxels) overflowed float32 in
    the shader and g_ref was inf. The blend only reads the gradient's
    direction and |grad| / g_ref, so the gradient is stored normalised (the
    same image at any density scale); expected: finite, within [0, ambient]
    (each sample blends albedo * ambient = 1 with a sun-lit surface term of 0)."""
    sc = _scene(medium={"density_scale": density},
                light={"irradiance": 0.0, "ambient": 1.0}, render={"surface_shading": 1.0})
    img = render(sc, "single", backend).image
    assert np.all(np.isfinite(img)) and img.min() >= 0.0 and img.max() <= 1.0 + 1e-6


def test_gradient_is_stored_normalised():
    """The largest stored gradient is 1 long and g_ref a quarter of it, for
    densities whose world-space gradient squared overflows float32 (1e30 on
    0.25-unit voxels) or underflows the shaders' 1e-20 floor (1e-25)."""
    for scale in (1e30, 1.0, 1e-25):
        med = prepare_medium(_scene(medium={"density_scale": scale}))
        g, g_ref = gradient_volume(med.sigma_t, med.voxel_size)
        mag = np.sqrt((g.astype(np.float64) ** 2).sum(-1))
        assert g.dtype == np.float32 and abs(mag.max() - 1.0) < 1e-6 and g_ref == 0.25


@pytest.mark.filterwarnings("error::RuntimeWarning")
@pytest.mark.parametrize("method", ["shadowed", "shadow_volume"])
def test_denormal_light_component_renders_without_a_warning(method):
    """Found by the bound property with RuntimeWarnings as errors: light
    direction (1e-320, -1, 0) (a denormal left after normalising) made
    ray_box divide by 1e-320 (overflow warning). Expected: no warning and
    the image of (0, -1, 0), which it is to float32 rounding."""
    base = _scene(camera={"position": [0.0, 0.0, 4.0], "target": [0.0, 0.0, 0.0],
                          "up": [0.0, 1.0, 0.0], "fov": 40.0, "width": 8, "height": 8},
                  render={"slices": 16, "light_buffer": 16}, volume={"resolution": 8})
    tiny = _scene(camera={"position": [0.0, 0.0, 4.0], "target": [0.0, 0.0, 0.0],
                          "up": [0.0, 1.0, 0.0], "fov": 40.0, "width": 8, "height": 8},
                  render={"slices": 16, "light_buffer": 16}, volume={"resolution": 8},
                  light={"direction": [1e-320, -1.0, 0.0]})
    assert tiny.light.direction[0] != 0.0
    a, b = (render(s, method, "numpy").image for s in (base, tiny))
    np.testing.assert_allclose(b, a, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("backend", ["numpy", "warp-cpu"])
def test_zero_emission_map_overrides_medium_emission(backend):
    """Found by the bound property: [medium] emission 1 with a [transfer]
    emission map of 0 everywhere. The map replaces [medium] emission, so
    nothing emits (and with albedo 0 and no light the image is black, its
    bound); prepare_medium dropped the all-zero grid, and both backends then
    fell back on [medium] emission (0.00135 at density 1e-6)."""
    sc = _scene(medium={"density_scale": 1e-6, "albedo": 0.0, "emission": 1.0},
                light={"irradiance": 0.0},
                transfer={"emission": [[0.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]]})
    assert render(sc, "single", backend).image.max() == 0.0
    lit = _scene(medium={"density_scale": 1e-6, "albedo": 0.0, "emission": 1.0},
                 light={"irradiance": 0.0})
    assert render(lit, "single", backend).image.max() > 0.0     # the map is what darkens it


# --- found by the properties, fixed at their roots ---------------------------------

@pytest.mark.parametrize("spec", [PhaseSpec("hg", g=0.999), PhaseSpec("cornette_shanks", g=0.9999),
                                  PhaseSpec("hg", g=-0.9999)], ids=str)
def test_mean_cosine_of_a_peaked_lobe(spec):
    """|<mu>| <= 1 for any normalised phase function (|mu| <= 1), and HG's
    mean cosine is g (closed form). Got 3.64 for HG g = 0.999 and 333 for
    Cornette-Shanks g = 0.9999; the similarity relation of multiple_ec then
    takes 1 - g < 0, its loss turns negative and exp overflows."""
    m = phase_mean_cosine(spec)
    assert abs(m) <= 1.0
    if spec.type == "hg":
        assert abs(m - spec.g) < 1e-6


def test_multiple_ec_with_a_peaked_cornette_shanks_lobe():
    """Found by the linearity property: multiple_ec on numpy, density 1000,
    albedo 1, Cornette-Shanks g = 0.9999, light along +z, 2 slices: expected
    finite pixels (warp-cpu gave them: max 0.0395 then); got FloatingPointError.
    Expected now: the Warp twin's image (agreement with the other backend, to
    float32 rounding; both max 0.0192, 2026-12-24), and not dark."""
    sc = _scene(medium={"density_scale": 1000.0,
                        "phase": {"type": "cornette_shanks", "g": 0.9999}},
                light={"direction": [0.0, 0.0, 1.0]},
                camera={"position": [0.0, 0.0, 0.0], "target": [0.0, -1.0, 0.0]},
                render={"slices": 2})
    img = render(sc, "multiple_ec", "numpy").image
    assert np.all(np.isfinite(img))
    np.testing.assert_allclose(img, render(sc, "multiple_ec", "warp-cpu").image, rtol=1e-5,
                               atol=1e-7)
    assert img.max() > 0.01


@pytest.mark.parametrize("ambient", [0.0, 1.0])
def test_octaves_on_warp_with_the_sun_off(ambient):
    """Found by the linearity and furnace properties: octaves at irradiance 0
    on warp-cpu; expected the NumPy reference's image (0, or the unshadowed
    albedo * ambient of the other slicers: mean 0.174 here); got ValueError
    'params.octaves: this renderer sums 0 octaves (built in), got 6'."""
    sc = _scene(medium={"albedo": 0.9, "phase": {"type": "hg", "g": 0.5}},
                light={"irradiance": 0.0, "ambient": ambient},
                camera={"position": [0.0, 0.0, 4.0], "target": [0.0, 0.0, 0.0],
                        "up": [0.0, 1.0, 0.0], "fov": 40.0})
    ref = render(sc, "octaves", "numpy").image
    got = render(sc, "octaves", "warp-cpu").image
    np.testing.assert_allclose(got, ref, rtol=1e-5, atol=1e-7)


#: OIDN's RT filter on a constant image of 1 (the furnace at 2 spp), measured
#: 2026-12-24 on this CPU: side -> (min, max, mean); deterministic run to run
DENOISER_CONSTANT_MEASURED = {8: (0.8100, 1.1317, 0.9969), 32: (0.9476, 1.0549, 1.0004)}
#: OIDN picks its CPU kernels by ISA: another machine may round differently
DENOISER_BAND = 0.01


@pytest.mark.parametrize("n", [8, 32])
def test_denoiser_keeps_a_constant_image(n):
    """Found by the furnace property: pathtrace_oidn in the white furnace.
    The path tracer returns exactly 1 per pixel there (no noise to remove),
    and a denoiser given a noise-free constant image should return it; OIDN's
    RT filter (gpu_warp/denoise.py) is a CNN that does not: its range is pinned
    here as measured (:data:`DENOISER_CONSTANT_MEASURED`), so the test fails when
    the denoiser changes, for better (a constant kept) or worse, and on NaN.
    The path tracer's own furnace is exact (checked first)."""
    sc = _scene(light={"irradiance": 0.0, "ambient": 1.0},
                render={"background": 1.0, "max_depth": 2 ** 31 - 1},
                camera={"width": n, "height": n})
    raw = render(sc, "pathtrace", "warp-cpu", spp=2).image
    np.testing.assert_allclose(raw, 1.0, rtol=1e-6)
    try:
        img = render(sc, "pathtrace_oidn", "warp-cpu", spp=2).image.astype(np.float64)
    except ImportError:  # pragma: no cover - pyoidn is in the dev extra
        pytest.skip("needs pyoidn")
    lo, hi, mean = DENOISER_CONSTANT_MEASURED[n]
    got = (img.min(), img.max(), img.mean())
    assert np.allclose(got, (lo, hi, mean), rtol=0, atol=DENOISER_BAND), got


@pytest.mark.parametrize("backend", ["numpy", "warp-cpu"])
def test_surface_shading_keeps_the_furnace(backend):
    """Found by the furnace property (before it set surface_shading to 0):
    the white furnace (albedo 1, ambient 1, background 1, sun off) with
    surface_shading 1 on a 16^3 sphere seen from outside: expected 1 per
    pixel as with surface_shading 0; the blend replaces up to all of a
    surface sample's albedo * ambient by E (...) / pi = 0 (got min 0.848)."""
    sc = _scene(volume={"resolution": 16},
                light={"irradiance": 0.0, "ambient": 1.0},
                camera={"position": [0.0, 0.0, 4.0], "target": [0.0, 0.0, 0.0],
                        "up": [0.0, 1.0, 0.0], "fov": 30.0, "width": 8, "height": 8},
                render={"background": 1.0, "surface_shading": 1.0, "slices": 32})
    assert math.isclose(float(render(sc.with_render(surface_shading=0.0), "single",
                                     backend).image.min()), 1.0, rel_tol=1e-5)
    img = render(sc, "single", backend).image
    np.testing.assert_allclose(img, 1.0, atol=1e-4)


@pytest.mark.parametrize("backend", ["numpy", "warp-cpu"])
@pytest.mark.parametrize("irradiance, ambient", [(0.0, 1.0), (1.0, 0.0)])
def test_emission_absorption_reads_the_albedo_map(backend, irradiance, ambient):
    """Found by the bound property: a slab 2 units deep (density 1), medium
    albedo 1 but a transfer albedo map of 0.2 everywhere, seen head on. The
    local colour is albedo (E / 4 pi + ambient) per unit opacity, so the pixel
    is 0.2 (E / 4 pi + ambient)(1 - e^-2) (closed form); got it with albedo 1
    (0.865 under ambient 1, five times too bright) on both backends."""
    # light along the view: slices face the camera, every ray crosses all of
    # them and the sliced slab is exact
    sc = _scene(volume={"source": "slab", "size": [2.0, 2.0, 2.0]},
                light={"irradiance": irradiance, "ambient": ambient,
                       "direction": [0.0, 0.0, -1.0]},
                camera={"type": "orthographic", "position": [0.0, 0.0, 4.0], "fov": None,
                        "target": [0.0, 0.0, 0.0], "up": [0.0, 1.0, 0.0], "extent": 1.0},
                render={"slices": 8},
                transfer={"albedo": [[0.0, 0.2, 0.2, 0.2], [1.0, 0.2, 0.2, 0.2]]})
    expect = 0.2 * (irradiance / (4 * math.pi) + ambient) * (1 - math.exp(-2.0))
    img = render(sc, "emission_absorption", backend).image
    np.testing.assert_allclose(img, expect, rtol=1e-4)


def _dense_sphere_source(backend):
    """The diffusion source ``q0`` (3, nz, ny, nx) of the 4x5x4 sphere below."""
    import cpu_reference.diffusion as cd
    import gpu_warp.diffusion as gd
    from gpu_warp.medium_grid import upload_medium
    from volgi.diffusion_grid import medium_grid
    sc = scene_from_dict({"volume": {"source": "sphere", "resolution": [4, 5, 4]},
                          "medium": {"density_scale": 1000.0, "albedo": 1.0},
                          "light": {"direction": [0.0, -1.0, 0.0], "irradiance": 1.0},
                          "camera": {"width": 4, "height": 4}}, "regression.toml")
    medium = prepare_medium(sc)
    grid = medium_grid(medium, sc.render.diffusion_grid)
    step = float(min(medium.voxel_size))
    if backend == "numpy":
        return cd.sun_source(grid, medium, sc, step)
    q = gd.sun_source(grid, medium, upload_medium(medium, "cpu"), sc, step, "cpu")
    return np.moveaxis(q.numpy(), -1, 0)


@pytest.mark.parametrize("backend", ["numpy", "warp-cpu"])
def test_diffusion_source_under_an_empty_voxel(backend):
    """Found by the NumPy-Warp property (density 1000, albedo 1, a 4x5x4
    sphere lit from above): the ring of cells second from the top has an
    empty voxel above it, so its stratum (chord 0.4 along the light, sigma_t
    1000) is unshaded and keeps all the light: q0 = albedo (1 - e^-400) / 0.4
    = 2.5 (closed form). Warp gave 1.6e-6: its float32 shadow chord was
    1.0000001 steps long, so it took two steps and sampled the dense voxel
    below; the step count now forgives STEP_SLACK (volgi.camera.march_steps)."""
    q = _dense_sphere_source(backend)[0, :, 3, :]          # (z, x) at the second row from the top
    ring = np.array([[0, 1, 1, 0], [1, 0, 0, 1], [1, 0, 0, 1], [0, 1, 1, 0]], bool)
    np.testing.assert_allclose(q[ring], 2.5, rtol=1e-6)


def test_march_steps_forgives_a_rounded_whole_chord():
    """A chord of exactly k steps takes k steps whether its length was
    rounded up in float32 or not; one a STEP_SLACK longer takes k + 1."""
    import warp as wp
    from gpu_warp.rays import march_steps as wp_steps
    from volgi.camera import march_steps
    from volgi.constants import STEP_SLACK

    @wp.kernel
    def steps(length: wp.array(dtype=float), step: float, out: wp.array(dtype=int)):
        i = wp.tid()
        out[i] = wp_steps(length[i], step)

    step = 0.4
    lengths = np.float32([0.4, np.nextafter(np.float32(0.4), np.float32(1)), 1.2, 0.0,
                          0.4 * (1 + 2 * STEP_SLACK)])
    out = wp.zeros(len(lengths), dtype=int, device="cpu")
    wp.launch(steps, dim=len(lengths), inputs=[wp.array(lengths, dtype=float, device="cpu"),
                                               step], outputs=[out], device="cpu")
    expect = [1, 1, 3, 1, 2]
    assert list(out.numpy()) == expect
    assert list(march_steps(lengths.astype(np.float64), step)) == expect
