"""Conformance of the Warp slicer (``gpu_warp``) with the CPU reference, stage by stage.

For every slicer method on a small cloud (24^3 voxels, 24x24 pixels, 16
slices, 24^2 light buffer) and on every available Warp device, the traced
stage buffers (``light_buffer``, ``optical_depth`` for ``octaves``,
``indirect_buffer``, ``eye_buffer`` after each slice; kernel version 1) and the
final images of both kernel versions match the NumPy reference. The fast
multiple-scattering models (``octaves``, ``multiple_ec``, ``two_stream``) are also
rendered with coefficients other than their defaults, which must not rebuild a
kernel. ``two_stream`` traces its direct light only: its fluxes are checked
through the eye buffer and the image.

Tolerances are derived, not picked (as FlashAttention's tests do): the same
frame is rendered by the reference in float32 and in float64, and per stage

    tol = K_FP32 * max|ref32 - ref64| + TINY * max|ref64|

with ``K_FP32 = 4`` (Warp and NumPy float32 make independent rounding errors of
the same size; 4x the float32 error of one of them bounds their difference
with margin) and ``TINY = 2^-20`` (a few float32 ulps at the buffer's scale,
for stages where the float32 and float64 runs happen to agree exactly). On top:

- hardware texture filtering (8-bit fractional weights on CUDA, 2^-9 error
  per axis): ``+ 3 * 2^-9 * 2 * max|ref64|`` (three axes, doubled for the
  light error carried into the eye);
- float16 buffers (one rounding of 2^-11 relative per store, up to one per
  slice): ``+ N_slices * 2^-11 * max|ref64|``.

Closed forms (``volgi/closed_forms.py``, ``docs/ALGORITHM.md`` section 6): the
Warp slicer converges to the single-scattering slab solution as the reference
does.
"""
import math
from functools import lru_cache

import numpy as np
import pytest

from volgi import volumes
from volgi.medium import GridMedium
from volgi.render import render
from volgi.scene import CameraSpec, LightSpec, MediumSpec, PhaseSpec, RenderSpec, Scene, VolumeSpec

from tests.devices import DEVICES
from volgi.closed_forms import slab_reflected, slab_scene

K_FP32 = 4.0
TINY = 2.0 ** -20
TEX_BOUND = 3 * 2.0 ** -9 * 2
F16_ULP = 2.0 ** -11
N = 24
SLICES = 16

BACKEND = {"cpu": "warp-cpu", "cuda:0": "warp-cuda"}


@lru_cache(maxsize=None)
def cloud(kind: str = "plain") -> GridMedium:
    """The built-in cumulus cloud (:func:`volgi.volumes.cloud`) as (z, y, x) extinction."""
    c = (np.arange(N) + 0.5) / N * 2.0 - 1.0
    z, y, x = np.meshgrid(c, c, c, indexing="ij")
    sigma = 6.0 * volumes.cloud(N, seed=1)
    albedo = emission = None
    if kind == "albedo":
        albedo = np.stack([0.5 + 0.4 * x, 0.7 + 0.2 * y, np.full_like(x, 0.8)], -1).astype(np.float32)
    if kind == "emission":
        emission = np.stack([np.clip(y, 0, 1), 0.3 * np.ones_like(y), np.clip(-y, 0, 1)],
                            -1).astype(np.float32)
    return GridMedium(sigma, (-1.0, -1.0, -1.0), (1.0, 1.0, 1.0), albedo=albedo,
                      albedo_const=(0.9, 0.8, 0.7), emission=emission,
                      extinction=(1.0, 0.8, 0.6) if kind == "chromatic" else (1.0, 1.0, 1.0))


def _scene(method, light=(0.3, -0.8, -0.5), medium=None, render_kw=None, **med):
    base = dict(albedo=(0.9, 0.8, 0.7))
    base.update(med)
    # a background that is not black, so the final composite over it is checked too
    rk = dict(method=method, slices=SLICES, light_buffer=N, background=(0.05, 0.1, 0.15))
    rk.update(render_kw or {})
    return Scene("cloud", VolumeSpec("cloud"), MediumSpec(**base),
                 LightSpec(direction=tuple(np.asarray(light) / np.linalg.norm(light))),
                 CameraSpec(position=(0.4, 0.3, 3.5), width=N, height=N, fov=40.0),
                 RenderSpec(**rk))


def _with_ambient(scene, ambient):
    from dataclasses import replace
    return replace(scene, light=replace(scene.light, ambient=ambient))


# name -> (scene, medium); light (0.3, -0.8, -0.5) is behind the viewer at +z
# (front to back), (0.2, -0.3, 1) faces it (back to front)
CASES = {
    "emission_absorption": lambda: (_scene("emission_absorption"), cloud("emission")),
    "single": lambda: (_with_ambient(_scene("single", light=(0.2, -0.3, 1.0),
                                            phase=PhaseSpec("hg", g=0.6)), (0.1, 0.1, 0.2)),
                       cloud("albedo")),
    "shadowed": lambda: (_scene("shadowed"), cloud()),
    "shadowed_chromatic_surface": lambda: (
        _scene("shadowed", light=(0.2, -0.3, 1.0), extinction=(1.0, 0.8, 0.6),
               phase=PhaseSpec("mie_hazy"), render_kw=dict(surface_shading=0.5)),
        cloud("chromatic")),
    "multiple_propagate_absorption": lambda: (
        _scene("multiple", render_kw=dict(blur="propagate", jitter="blue_noise", taps=8)),
        cloud()),
    "multiple_lookup_transport": lambda: (
        _scene("multiple", light=(0.2, -0.3, 1.0), indirect="transport",
               transport_colour=(0.2, 0.4, 0.6),
               render_kw=dict(blur="lookup", jitter="rotated", taps=8)), cloud()),
    "shadow_volume": lambda: (_scene("shadow_volume"), cloud()),
    # octaves: per-pixel octave phases (HG; Schlick re-formed per octave), chromatic
    # optical depth, surfaces lit by exp(-tau), both compositing orders
    "octaves_hg_albedo_ambient": lambda: (
        _with_ambient(_scene("octaves", phase=PhaseSpec("hg", g=0.6)), (0.1, 0.1, 0.2)),
        cloud("albedo")),
    "octaves_schlick_chromatic_surface": lambda: (
        _scene("octaves", light=(0.2, -0.3, 1.0), extinction=(1.0, 0.8, 0.6),
               phase=PhaseSpec("schlick", g=0.7), render_kw=dict(surface_shading=0.5)),
        cloud("chromatic")),
    # multiple_ec: per-texel blur radius, rotated and blue-noise taps, chromatic loss,
    # a mixture's mean cosine by quadrature
    "multiple_ec_rotated_chromatic": lambda: (
        _scene("multiple_ec", light=(0.2, -0.3, 1.0), extinction=(1.0, 0.8, 0.6),
               phase=PhaseSpec("hg", g=0.5), render_kw=dict(jitter="rotated", taps=8)),
        cloud("chromatic")),
    "multiple_ec_blue_noise_albedo": lambda: (
        _scene("multiple_ec", phase=PhaseSpec("mix", weight=0.7, a=PhaseSpec("hg", g=0.7),
                                              b=PhaseSpec("mie_hazy")),
               render_kw=dict(jitter="blue_noise", taps=4)), cloud("albedo")),
    # two_stream: delta-scaled forward peak of an HG lobe, chromatic extinction,
    # surfaces, back to front; an albedo grid under a Schlick lobe with ambient
    "two_stream_hg_chromatic_surface": lambda: (
        _scene("two_stream", light=(0.2, -0.3, 1.0), extinction=(1.0, 0.8, 0.6),
               phase=PhaseSpec("hg", g=0.6), render_kw=dict(surface_shading=0.5)),
        cloud("chromatic")),
    "two_stream_schlick_albedo_ambient": lambda: (
        _with_ambient(_scene("two_stream", phase=PhaseSpec("schlick", g=0.7)), (0.1, 0.1, 0.2)),
        cloud("albedo")),
}
STAGES = ("light_buffer", "optical_depth", "indirect_buffer", "eye_buffer")


@lru_cache(maxsize=None)
def reference(name, sampler="array", precision="float32", params=None):
    scene, medium = CASES[name]()
    scene = scene.with_render(sampler=sampler, precision=precision)
    kw = {} if params is None else {"params": dict(params)}
    r32 = render(scene, backend="numpy", medium=medium, trace=set(STAGES), **kw)
    r64 = render(scene, backend="numpy", medium=medium, trace=set(STAGES), precision="float64",
                 **kw)
    return scene, medium, r32, r64


def _flat(stage, items):
    """Per-slice list of arrays (eye buffer: colour and opacity concatenated)."""
    if stage == "eye_buffer":
        return [np.concatenate([c.reshape(-1), a.reshape(-1)]) for c, a in items]
    return [np.asarray(x).reshape(-1) for x in items]


def tolerance(a32, a64, extra=0.0):
    """Derived bound ``K_FP32 * max|ref32 - ref64| + (TINY + extra) * max|ref64|``."""
    a32, a64 = np.asarray(a32, np.float64), np.asarray(a64, np.float64)
    scale = float(np.abs(a64).max()) if a64.size else 0.0
    return K_FP32 * float(np.abs(a32 - a64).max()) + (TINY + extra) * scale


def check_stages(ref32, ref64, got, extra=0.0):
    assert got is not None
    for stage in STAGES:
        if stage not in (ref32 or {}):
            assert stage not in got, f"{stage} traced by Warp but not by the reference"
            continue
        r32, r64, w = (_flat(stage, ref32[stage]), _flat(stage, ref64[stage]),
                       _flat(stage, got[stage]))
        assert len(w) == len(r32), stage
        tol = tolerance(np.stack(r32), np.stack(r64), extra)
        for k, (x32, y) in enumerate(zip(r32, w)):
            err = float(np.abs(y.astype(np.float64) - x32).max())
            assert err <= tol, f"{stage} after slice {k}: |warp - ref32| = {err:.3g} > tol {tol:.3g}"


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("name", list(CASES))
def test_stages_match_reference(device, name):
    """Kernel version 1: every stage buffer after every slice, and the image."""
    scene, medium, r32, r64 = reference(name)
    w = render(scene, backend=BACKEND[device], medium=medium, trace=set(STAGES))
    assert w.info["kernel_version"] == 1
    check_stages(r32.trace, r64.trace, w.trace)
    tol = tolerance(r32.image, r64.image)
    assert np.abs(w.image - r32.image).max() <= tol
    assert w.features == r32.features


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("name", list(CASES))
def test_sweep_matches_reference(device, name):
    """Kernel version 2 (sweeps): the image, and the light volume against the
    reference's light buffer after every slice."""
    from gpu_warp.methods import get_renderer
    from gpu_warp.slicer import HalfAngleRenderer
    scene, medium, r32, r64 = reference(name)
    w = render(scene, backend=BACKEND[device], medium=medium)
    assert w.info["kernel_version"] == 2
    tol = tolerance(r32.image, r64.image)
    err = float(np.abs(w.image - r32.image).max())
    assert err <= tol, f"image: {err:.3g} > {tol:.3g}"
    key = "optical_depth" if "optical_depth" in r32.trace else "light_buffer"
    if key in r32.trace and name != "shadow_volume":
        from volgi.render import resident_renderer
        rd = get_renderer(HalfAngleRenderer, scene, medium, scene.render.method, device,
                          w.features, 2, state=resident_renderer(scene, medium,
                                                                 BACKEND[device]).state)
        vol = rd.light_volume()                      # slot k + 1: after light pass k
        r32l, r64l = np.stack(r32.trace[key]), np.stack(r64.trace[key])
        assert np.abs(vol[1:] - r32l).max() <= tolerance(r32l, r64l)
        if "indirect_buffer" in r32.trace:
            ivol = rd.indirect_volume()
            r32i, r64i = np.stack(r32.trace["indirect_buffer"]), np.stack(r64.trace["indirect_buffer"])
            assert np.abs(ivol[1:] - r32i).max() <= tolerance(r32i, r64i)


@pytest.mark.parametrize("device", DEVICES)
def test_texture_sampler(device):
    """Hardware trilinear (``sampler = "texture"``): stages within the texture bound."""
    scene, medium, r32, r64 = reference("shadowed")
    w = render(scene.with_render(sampler="texture"), backend=BACKEND[device], medium=medium,
               trace=set(STAGES))
    assert "sampler_note" in w.info
    check_stages(r32.trace, r64.trace, w.trace, extra=TEX_BOUND)
    w2 = render(scene.with_render(sampler="texture"), backend=BACKEND[device], medium=medium)
    assert np.abs(w2.image - r32.image).max() <= tolerance(r32.image, r64.image, TEX_BOUND)


@pytest.mark.parametrize("device", DEVICES)
def test_float16_buffers(device):
    """float16 light and eye buffers: stages within ``N * 2^-11`` relative."""
    scene, medium, r32, r64 = reference("shadowed")
    s16 = scene.with_render(precision="float16")
    w = render(s16, backend=BACKEND[device], medium=medium, trace=set(STAGES))
    check_stages(r32.trace, r64.trace, w.trace, extra=SLICES * F16_ULP)
    w2 = render(s16, backend=BACKEND[device], medium=medium)
    assert np.abs(w2.image - r32.image).max() <= tolerance(r32.image, r64.image, SLICES * F16_ULP)


@pytest.mark.parametrize("device", DEVICES)
def test_modelled_features(device):
    """The renderer reports what it modelled: nothing it does not need."""
    scene, medium, _, _ = reference("shadowed")
    info = render(scene, backend=BACKEND[device], medium=medium).info["modelled"]
    assert info["light_pass"] and info["light_channels"] == 1
    assert not info["phase_evaluated"] and not info["indirect_buffer"]
    scene, medium, _, _ = reference("emission_absorption")
    info = render(scene, backend=BACKEND[device], medium=medium).info["modelled"]
    assert not info["light_pass"] and info["emission"] == "grid"


@pytest.mark.parametrize("device", DEVICES)
def test_slab_closed_form(device):
    """Single scattering reflected by a homogeneous slab (closed form, spec
    section 6): Warp's error against it is the reference's, within the
    float32 tolerance, and shrinks as slices double."""
    errs = []
    for slices in (32, 64):
        scene, medium, mu0, mu, _ = slab_scene(tau=1.0, slices=slices, light_buffer=32)
        exact = slab_reflected(0.8, 1.0, 1.0 / (4.0 * math.pi), mu0, mu, 1.0)
        ref = render(scene, "shadowed", "numpy", medium=medium).image
        ref64 = render(scene, "shadowed", "numpy", medium=medium, precision="float64").image
        got = render(scene, "shadowed", BACKEND[device], medium=medium).image
        assert np.abs(got - ref).max() <= tolerance(ref, ref64)
        errs.append(abs(float(got[2:-2, 2:-2].mean()) - exact) / exact)
    assert errs[1] < errs[0] and errs[1] < 0.05, errs


#: coefficients other than the shipped defaults (same octave count: no new kernel)
OTHER_PARAMS = {"octaves": (("a", 0.3), ("b", 0.7), ("c", 0.8), ("q", 0.5)),
                "multiple_ec": (("gain", 0.6), ("c_s", 2.0), ("c_r", 2.5)),
                "two_stream": (("gain", 1.0), ("c_d", 2.0), ("c_b", 0.5), ("c_a", 0.6))}


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("name", ["octaves_hg_albedo_ambient", "multiple_ec_rotated_chromatic",
                                  "two_stream_hg_chromatic_surface"])
def test_model_params_match_reference(device, name):
    """Other coefficients: both kernel versions still match the reference
    (stages of version 1 too), through the renderer already built for the
    defaults: a new coefficient set is data, not a new kernel."""
    from gpu_warp.methods import get_renderer
    from gpu_warp.slicer import HalfAngleRenderer
    scene, medium, d32, _ = reference(name)
    method = scene.render.method
    params = OTHER_PARAMS[method]
    _, _, r32, r64 = reference(name, params=params)
    assert np.abs(r32.image - d32.image).max() > 100 * tolerance(r32.image, r64.image)
    from volgi.render import resident_renderer
    w2 = render(scene, backend=BACKEND[device], medium=medium)             # defaults first
    state = resident_renderer(scene, medium, BACKEND[device]).state
    rd = get_renderer(HalfAngleRenderer, scene, medium, method, device, w2.features, 2,
                      state=state)
    kernels = dict(rd.kernels)
    w2 = render(scene, backend=BACKEND[device], medium=medium, params=dict(params))
    assert get_renderer(HalfAngleRenderer, scene, medium, method, device, w2.features, 2,
                        state=state) is rd
    assert rd.kernels == kernels
    tol = tolerance(r32.image, r64.image)
    assert np.abs(w2.image - r32.image).max() <= tol
    w1 = render(scene, backend=BACKEND[device], medium=medium, trace=set(STAGES),
                params=dict(params))
    check_stages(r32.trace, r64.trace, w1.trace)
    assert np.abs(w1.image - r32.image).max() <= tol


@pytest.mark.parametrize("device", DEVICES)
def test_octave_count_is_built_in(device):
    """The octave count is a build-time constant: another count is another
    renderer (and kernel), and it matches the reference too."""
    scene, medium, r32, r64 = reference("octaves_hg_albedo_ambient", params=(("octaves", 2),))
    w = render(scene, backend=BACKEND[device], medium=medium, params={"octaves": 2})
    assert w.info["modelled"]["octaves"] == 2
    assert np.abs(w.image - r32.image).max() <= tolerance(r32.image, r64.image)
