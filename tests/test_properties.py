"""Properties every render keeps, over random small scenes (hypothesis; issue 11).

Scenes come from :mod:`tests.property_scenes` (validated scene dicts, 4-12
voxels a side, 6-12 pixels, 1-24 slices, with the loader's extremes). Each
test states the expectation it holds a render to:

1. finite and non-negative (every method, every family);
2. bounded by what the light can deliver: a pixel is a convex combination
   of per-sample sources and the background (under/over compositing:
   ``sum_i T_i alpha_i + T_N = 1``), so per channel it is at most
   ``max(S_c, bg_c)``, where ``S_c`` bounds one sample's source by the
   method's model: ``albedo (E p_max + ambient) + emission`` for single
   scattering (shadows only lower ``L_direct <= 1``), plus ``albedo E / 4 pi``
   for the indirect term of ``multiple`` (its buffer only loses light),
   ``albedo (E / 4 pi + ambient) + emission`` for ``emission_absorption``, and
   at most ``E (albedo + SPECULAR) / pi + albedo ambient`` for the surface
   term it is blended with. ``p_max`` is the phase function's maximum in closed form;
3. linear in irradiance: ``I(kE) - I(0) = k (I(E) - I(0))`` (the model is
   ``albedo E (...) + E-free terms``), exact in float64 up to the final
   float32 rounding, on Warp within the float32 error measured on NumPy;
4. NumPy and Warp agree within ``K_FP32 max|ref32 - ref64| + TINY max|ref64|``
   (the float32-vs-float64 gap of the NumPy reference, as in
   :mod:`tests.test_warp_slicer`);
5. ``single >= shadowed`` and ``multiple >= shadowed`` per pixel (same
   slices and samples; shadows and the indirect term only scale
   ``L_direct <= 1`` or add light; rounding is monotone);
6. a thicker occluder never brightens a receiver it shadows;
7. the sliced result converges to ``raymarch_single`` at first order;
8. the white furnace (albedo 1, ambient 1, background 1, sun off) gives 1.

Runs derandomised, without a database, so CI sees the same examples every
time; ``VOLGI_PROPERTY_EXPLORE=10`` draws ten times as many fresh ones.
"""
from __future__ import annotations

import copy
import dataclasses
import math
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from cpu_reference.diffusion import MAX_OUTER as DIFFUSION_MAX_OUTER   # the twins share it
from volgi.medium import GridMedium
from volgi.registry import METHODS
from volgi.render import render
from volgi.scene import CameraSpec, LightSpec, MediumSpec, PhaseSpec, RenderSpec, Scene, \
    VolumeSpec
from volgi.scene_io import scene_from_dict
from volgi.transfer_functions import prepare_medium

from .property_scenes import SUN_TERM, floats, load, march_samples, refused, scene_dicts, \
    source_bound, unit, warp_scene_dicts

EPS32 = 2.0 ** -24          # float32 unit roundoff
K_FP32 = 4.0                # Warp's float32 error vs NumPy's: same size, 4x margin
TINY = 2.0 ** -20           # a few float32 ulps at the image's scale

#: a RuntimeWarning (overflow, invalid value) is silent numeric trouble: an error here
pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")

# a stochastic slicer (photon_grid) has its own tests: its backends agree in
# distribution, not to the float32 rounding these properties bound
CPU_SLICERS = tuple(n for n, m in METHODS.items()
                    if m.is_slicer and not m.stochastic and "cpu" in m.entry)
WARP_SLICERS = tuple(n for n, m in METHODS.items()
                     if m.is_slicer and not m.stochastic and "warp" in m.entry)


#: (method, backend) left out of the furnace property, and why. OIDN's RT filter
#: does not keep a constant image (1.0 everywhere comes back in [0.81, 1.13] at
#: 8x8): its measured range is asserted by
#: tests/test_property_regressions.py::test_denoiser_keeps_a_constant_image,
#: which fails when the denoiser changes either way; a never-run xfail here
#: would only hide the case from the count
FURNACE_LEFT_OUT = {("pathtrace_oidn", "warp-cpu")}
#: method -> why a property is known to fail for it, per property (the mean
#: cosine of peaked lobes, octaves with the sun off on Warp and the albedo map of
#: emission_absorption were, and are fixed: tests/test_property_regressions.py)
LINEAR64_KNOWN: dict = {}
FINITE_KNOWN: dict = {}
LINEAR_WARP_KNOWN: dict = {}


def _case(*args, known=None):
    """A parameter set, marked xfail(run=False) where ``known`` says why it
    fails: the strict regression test the reason names fails first when fixed."""
    reason = (known or {}).get(args if len(args) > 1 else args[0])
    marks = [pytest.mark.xfail(run=False, reason=reason)] if reason else []
    return pytest.param(*args, marks=marks, id="-".join(args))



#: ``VOLGI_PROPERTY_EXPLORE=k``: k times the examples, freshly random (a bug
#: hunt, not CI); unset, every run draws the same examples
EXPLORE = int(os.environ.get("VOLGI_PROPERTY_EXPLORE", "0") or 0)


def prop_settings(n: int, **kw):
    return settings(max_examples=n * max(EXPLORE, 1), deadline=None, derandomize=not EXPLORE,
                    database=None, print_blob=bool(EXPLORE),
                    suppress_health_check=[HealthCheck.too_slow,
                                           HealthCheck.filter_too_much], **kw)


DENORMAL = 2.0 ** -149      # float32 absolute rounding below the normal range


def rounding(n_samples: int) -> float:
    """Relative float32 error of a composite of ``n_samples`` samples: a few
    roundings (opacity, product, sum, transmittance) per sample, 8 with margin,
    plus 16 for the per-frame terms (phase, light-buffer read, background)."""
    return 8.0 * (n_samples + 16) * EPS32


def render_or_refuse(scene, method, backend, medium, **kw):
    """The image, or None where the render is refused up front in one line."""
    try:
        img = render(scene, method, backend, medium=medium, **kw).image
    except Exception as exc:  # noqa: BLE001 - anything but a refusal fails the property
        if refused(exc):
            return None
        raise
    return img.astype(np.float64)


@prop_settings(100)
@given(d=st.one_of(scene_dicts(), scene_dicts(sun=False), warp_scene_dicts()))
def test_the_scenes_are_ones_the_loader_accepts(d):
    """Every drawn scene loads: a change to the schema that starts refusing
    them (light_buffer >= 4 once refused half) would otherwise leave the
    properties checking ever fewer examples while passing."""
    scene_from_dict(copy.deepcopy(d), "property.toml")


# --- 1, 2: finite, non-negative, bounded ---------------------------------------

@pytest.mark.parametrize("method", [_case(m, known=FINITE_KNOWN) for m in CPU_SLICERS])
@prop_settings(15)
@given(d=scene_dicts())
def test_slicers_finite_non_negative_and_bounded(method, d):
    """Every CPU slicer: finite, >= 0, and, where the method's model is one
    of :data:`SUN_TERM`'s, per channel <= max(S_c, bg_c) x (1 + the float32
    rounding of the composite)."""
    scene = load(d)
    img = render_or_refuse(scene, method, "numpy", prepare_medium(scene))
    assume(img is not None)
    assert np.all(np.isfinite(img)) and img.min() >= 0.0
    if method in SUN_TERM:
        bound = np.maximum(source_bound(scene, method), np.asarray(scene.render.background))
        excess = img - bound * (1.0 + rounding(scene.render.slices)) - 16 * DENORMAL
        assert excess.max() <= 0.0, (float(excess.max()), bound)


@prop_settings(20)
@given(scene_dicts(px=(4, 8)), st.integers(1, 4))
def test_ground_truths_finite_non_negative_and_bounded(d, spp):
    """raymarch_single and pathtrace on warp-cpu: finite and >= 0 (or refused
    in one line); raymarch_single within the single-scattering bound, its
    composite holding box diagonal / step samples."""
    scene = load(d)
    scene = scene.with_render(max_depth=min(scene.render.max_depth, 16))
    medium = prepare_medium(scene)
    res = None
    try:
        res = render(scene, "raymarch_single", "warp-cpu", medium=medium, max_level=2)
    except Exception as exc:  # noqa: BLE001
        assert refused(exc), exc
    if res is not None:
        img = res.image.astype(np.float64)
        assert np.all(np.isfinite(img)) and img.min() >= 0.0
        n = march_samples(scene, medium, step=res.info["step"])
        bound = np.maximum(source_bound(scene, "raymarch_single"),
                           np.asarray(scene.render.background))
        assert (img - bound * (1.0 + rounding(n)) - 16 * DENORMAL).max() <= 0.0
    pt = render_or_refuse(scene, "pathtrace", "warp-cpu", medium, spp=spp)
    if pt is not None:
        assert np.all(np.isfinite(pt)) and pt.min() >= 0.0


# --- 3: linear in irradiance ---------------------------------------------------

SCALES = st.one_of(st.sampled_from([1e-20, 1e20]), floats(1e-3, 1e3))


def _with_irradiance(scene, E):
    return dataclasses.replace(scene, light=dataclasses.replace(scene.light,
                                                                irradiance=tuple(E)))


def _three(scene, k, method, backend, medium, **kw):
    """Images at E = 0, E and kE."""
    E = np.asarray(scene.light.irradiance)
    return [render_or_refuse(_with_irradiance(scene, e), method, backend, medium, **kw)
            for e in (0.0 * E, E, k * E)]


def _residual(i0, i1, ik, k):
    return ik - i0 - k * (i1 - i0)


@pytest.mark.parametrize("method", [_case(m, known=LINEAR64_KNOWN) for m in CPU_SLICERS])
@prop_settings(10)
@given(d=scene_dicts(), k=SCALES)
def test_linear_in_irradiance_float64(method, d, k):
    """CPU slicers in float64: ``I(kE) - I(0) - k (I(E) - I(0))`` is within the
    float32 rounding of the three returned images (they are cast at the end)."""
    scene = load(d)
    E = np.asarray(scene.light.irradiance)
    assume(E.max() > 0 and k * E.max() <= 1e30)
    i0, i1, ik = _three(scene, k, method, "numpy", prepare_medium(scene), precision="float64")
    assume(i0 is not None and i1 is not None and ik is not None)
    # one float32 rounding per image (relative EPS32, absolute 2^-149 below
    # the normal range), doubled for margin
    tol = 2 * (EPS32 * (np.abs(ik) + (1 + k) * np.abs(i0) + k * np.abs(i1))
               + (2 + 2 * k) * DENORMAL)
    assert np.all(np.abs(_residual(i0, i1, ik, k)) <= tol)


def _warp_scene(d):
    scene = load(d)
    return scene, prepare_medium(scene)


def _gap(a32, a64):
    return float(np.max(np.abs(a32 - a64))) if a32.size else 0.0


@pytest.mark.parametrize("method", [_case(m, known=LINEAR_WARP_KNOWN) for m in WARP_SLICERS])
@prop_settings(6)
@given(d=warp_scene_dicts(chromatic=False), k=SCALES)
def test_linear_in_irradiance_warp(method, d, k):
    """Warp slicers (float32): the residual of linearity within ``K_FP32`` x
    the float32 error NumPy makes on the same three images, plus ``TINY`` of
    their scale."""
    scene, medium = _warp_scene(d)
    assume(k * max(scene.light.irradiance) <= 1e30)
    w = _three(scene, k, method, "warp-cpu", medium)
    r32 = _three(scene, k, method, "numpy", medium)
    r64 = _three(scene, k, method, "numpy", medium, precision="float64")
    coef = (1.0 + k, k, 1.0)                # weights of I(0), I(E), I(kE) in the residual
    tol = sum(c * (K_FP32 * _gap(a, b) + TINY * np.abs(b).max())
              for c, a, b in zip(coef, r32, r64))
    err = float(np.abs(_residual(*w, k)).max())
    assert err <= tol, (err, tol)


@prop_settings(8)
@given(d=warp_scene_dicts(chromatic=False), k=SCALES)
def test_raymarch_linear_in_irradiance(d, k):
    """raymarch_single at a fixed step (two halvings: no adaptive stop that
    depends on the image): the residual within the float32 rounding of its
    composite (box diagonal / step samples)."""
    scene, medium = _warp_scene(d)
    assume(k * max(scene.light.irradiance) <= 1e30)
    w = _three(scene, k, "raymarch_single", "warp-cpu", medium, min_level=2, max_level=2)
    scale = np.abs(w[2]) + (1 + k) * np.abs(w[0]) + k * np.abs(w[1])
    n = march_samples(scene, medium, level=2)
    assert np.all(np.abs(_residual(*w, k)) <= rounding(n) * scale + (2 + 2 * k) * DENORMAL)


# --- 4, 5: NumPy and Warp agree; single >= shadowed ----------------------------

#: method -> (relative tolerance, why): an iterative solve the float32 gap does not cover
SOLVER_TOLERANCE = {"diffusion": (1e-3, "its lagged-D loop stops at a relative change of "
                                  "phi of 1e-3 (cpu_reference.diffusion.OUTER_TOL), so the "
                                  "twins (float64 on numpy at either precision, float32 "
                                  "stages on Warp) may stop an outer step apart: measured "
                                  "8e-4 of the peak; tests/test_diffusion.py checks each stage",
                         0.99)}
#: ... and the |g| beyond which that loop does not settle (the fluence still changes
#: 15-25% a step at g = 0.999; tests/test_diffusion.py bounds it there instead)
SOLVER_MAX_G = {m: v[2] for m, v in SOLVER_TOLERANCE.items()}


@pytest.mark.parametrize("method", WARP_SLICERS)
@prop_settings(10)
@given(d=warp_scene_dicts())
def test_numpy_and_warp_agree(method, d):
    """A Warp slicer against the NumPy reference within the derived float32
    tolerance (both refuse alike)."""
    scene, medium = _warp_scene(d)
    assume(abs(getattr(scene.medium.phase, "g", 0.0)) <= SOLVER_MAX_G.get(method, 1.0))
    r32 = render_or_refuse(scene, method, "numpy", medium)
    w = render_or_refuse(scene, method, "warp-cpu", medium)
    assert (r32 is None) == (w is None)
    assume(w is not None)
    r64 = render_or_refuse(scene, method, "numpy", medium, precision="float64")
    tol = K_FP32 * _gap(r32, r64) + TINY * float(np.abs(r64).max())
    tol += SOLVER_TOLERANCE.get(method, (0.0,))[0] * float(np.abs(r64).max())
    tol += unsettled_change(scene, method, medium) * float(np.abs(r64).max())
    err = _gap(w, r32)
    assert err <= tol, (err, tol)


def unsettled_change(scene, method, medium) -> float:
    """Where an iterative solve stopped at its step limit instead of its
    tolerance, the last relative change of its fixed point on either twin (the
    solution is known no better than that: in a medium of optical depth 1e-6
    diffusion's lagged-D loop was still moving 3.5% a step after 40 steps, the
    twins 3e-3 of the peak apart); 0 for a solve that settled. Read from the
    frames' info (the solves are kept in the medium's resident state)."""
    if method not in SOLVER_TOLERANCE:
        return 0.0
    change = 0.0
    for backend in ("numpy", "warp-cpu"):
        info = render(scene, method, backend, medium=medium).info.get("diffusion") or {}
        outer, last = info.get("outer") or [0], info.get("change") or [0.0]
        if max(outer) >= DIFFUSION_MAX_OUTER:
            change = max(change, max(float(c) for c in last if np.isfinite(c)))
    return change


@prop_settings(40)
@given(scene_dicts())
def test_single_and_multiple_at_least_shadowed(d):
    """Per pixel and channel, ``single >= shadowed`` and ``multiple >= shadowed``
    within 4 float32 ulps of the brighter (a bilinear light-buffer read of
    values <= 1 may round a hair above 1)."""
    scene = load(d)
    medium = prepare_medium(scene)
    img = {m: render_or_refuse(scene, m, "numpy", medium)
           for m in ("single", "shadowed", "multiple")}
    assume(img["shadowed"] is not None)
    for m in ("single", "multiple"):
        if img[m] is not None:
            slack = 4 * EPS32 * np.maximum(img[m], img["shadowed"])
            assert np.all(img[m] >= img["shadowed"] - slack), m


# --- 6: a thicker occluder never brightens -------------------------------------

N_OCC = 10                        # voxel rows at y = -0.9 + 0.2 j
RECEIVER, OCCLUDER, EXTRA = slice(0, 4), slice(6, N_OCC), 5   # y <= -0.3, y >= 0.3, y = 0.1
MONOTONE = ("shadowed", "multiple", "shadow_volume")


def _occluder_scene(light, g, albedo, phi):
    """An orthographic view along a horizontal direction ``phi`` of the rows
    y in [-0.95, -0.35]: its rays (and their trilinear samples) meet only the
    receiver rows, never the occluder."""
    pos = (3.0 * math.sin(phi), -0.65, 3.0 * math.cos(phi))
    return Scene("occluder", VolumeSpec("occluder"),
                 MediumSpec(albedo=(albedo,) * 3, phase=PhaseSpec("hg", g=g)),
                 LightSpec(direction=tuple(unit(light)), irradiance=(1.0, 1.0, 1.0)),
                 CameraSpec(type="orthographic", position=pos, target=(0.0, -0.65, 0.0),
                            extent=0.6, width=8, height=8),
                 RenderSpec(slices=16, light_buffer=16, taps=4))


@prop_settings(20)
@given(st.integers(0, 2 ** 16), floats(0.1, 10.0), floats(0.0, 10.0),
       st.one_of(st.just(1e6), floats(1.0, 1e3)), floats(0.0, 10.0),
       st.lists(floats(-1, 1), min_size=3, max_size=3).filter(lambda v: np.linalg.norm(v) > .1),
       floats(-0.9, 0.9), floats(0.1, 1.0), floats(0.0, 2 * math.pi))
def test_thicker_occluder_never_brighter(seed, rs, os_, k, extra, light, g, albedo, phi):
    """Occluder densities x k >= 1 plus an extra layer between occluder and
    receiver: no pixel of a shadowing method gets brighter (transmittance is
    a product of factors that only shrink; the Kniss indirect buffer is that
    light blurred, a convex combination); ``single``, which has no shadows,
    is unchanged bit for bit, which checks the geometry."""
    rng = np.random.default_rng(seed)
    sig = np.zeros((N_OCC,) * 3, np.float32)
    sig[:, RECEIVER, :] = rs * rng.random((N_OCC, 4, N_OCC))
    sig[:, OCCLUDER, :] = os_ * rng.random((N_OCC, N_OCC - 6, N_OCC))
    thick = sig.copy()
    thick[:, OCCLUDER, :] *= np.float32(k)
    thick[:, EXTRA, :] = extra * rng.random((N_OCC, N_OCC))
    scene = _occluder_scene(light, g, albedo, phi)
    media = [GridMedium(s, (-1.0,) * 3, (1.0,) * 3, albedo_const=(albedo,) * 3)
             for s in (sig, thick)]
    thin_img, thick_img = ([render(scene, "single", medium=m).image for m in media])
    np.testing.assert_array_equal(thin_img, thick_img)
    for method in MONOTONE:
        a, b = (render(scene, method, medium=m).image.astype(np.float64) for m in media)
        assert np.all(b <= a + 4 * EPS32 * a), method
    a, b = (render(scene, "raymarch_single", "warp-cpu", medium=m, min_level=2,
                   max_level=2).image.astype(np.float64) for m in media)
    assert np.all(b <= a + 4 * EPS32 * a)


# --- 7: the slicers converge to raymarch_single at first order ------------------

SLICES = (16, 32, 64, 128)


def _blob(seed, scale, n=10):
    rng = np.random.default_rng(seed)
    c = (np.arange(n) + 0.5) / n * 2.0 - 1.0
    z, y, x = np.meshgrid(c, c, c, indexing="ij")
    b = np.clip(1.0 - (x * x + y * y + z * z) / 0.8, 0.0, 1.0)
    return (scale * b * (0.7 + 0.3 * rng.random(b.shape))).astype(np.float32)


@prop_settings(5)
@given(st.integers(0, 2 ** 16), floats(1.0, 6.0),
       st.lists(floats(-1, 1), min_size=3, max_size=3).filter(lambda v: np.linalg.norm(v) > .1),
       st.lists(floats(-1, 1), min_size=3, max_size=3).filter(lambda v: np.linalg.norm(v) > .1),
       floats(-0.6, 0.6))
def test_slicers_converge_to_raymarch_single_first_order(seed, scale, light, eye, g):
    """shadowed and shadow_volume against raymarch_single (converged to a
    relative change of 1e-4, O(step^2)) on a smooth blob, 16-128 slices, a
    64^2 light buffer: the relative L2 error halves per doubling (the light
    reaching slice i leaves out that slice's own attenuation: O(ds)). Band:
    fitted order in [0.75, 1.3], every ratio in [1.5, 2.7], error < 5 % at 128."""
    pos = unit(eye) * 3.5
    up = (0.0, 1.0, 0.0) if abs(unit(eye)[1]) < 0.9 else (1.0, 0.0, 0.0)
    scene = Scene("blob", VolumeSpec("blob"),
                  MediumSpec(albedo=(0.8,) * 3, phase=PhaseSpec("hg", g=g)),
                  LightSpec(direction=tuple(unit(light)), irradiance=(1.0, 1.0, 1.0)),
                  CameraSpec(position=tuple(pos), up=up, width=12, height=12, fov=45.0),
                  RenderSpec(light_buffer=64))
    medium = GridMedium(_blob(seed, scale), (-1.0,) * 3, (1.0,) * 3, albedo_const=(0.8,) * 3)
    ref = render(scene, "raymarch_single", "warp-cpu", medium=medium, tol=1e-4,
                 max_level=8).image.astype(np.float64)
    assume(np.linalg.norm(ref) > 0)
    for method in ("shadowed", "shadow_volume"):
        errs = np.array([np.linalg.norm(render(scene.with_render(slices=n), method,
                                               medium=medium).image - ref)
                         for n in SLICES]) / np.linalg.norm(ref)
        order = -np.polyfit(np.log(SLICES), np.log(errs), 1)[0]
        ratios = errs[:-1] / errs[1:]
        assert 0.75 <= order <= 1.3 and np.all((ratios > 1.5) & (ratios < 2.7)), \
            (method, order, errs)
        assert errs[-1] < 0.05, (method, errs)


# --- 8: the white furnace --------------------------------------------------------

FURNACE_CASES = [_case(m, b) for m, info in METHODS.items()
                 for b in (("numpy",) if "cpu" in info.entry else ())
                 + (("warp-cpu",) if "warp" in info.entry else ())
                 if (m, b) not in FURNACE_LEFT_OUT]


def _furnace(d: dict, method: str) -> dict:
    """The scene made a white furnace: albedo 1, ambient 1, background 1, no
    sun, no emission (surface shading stays: its Lambertian term reflects
    albedo * ambient); path tracers: density <= 4 so paths leave, no depth cap."""
    d["medium"].update(albedo=1.0)
    d["medium"].pop("emission", None)
    for key in ("albedo", "emission"):
        d.get("transfer", {}).pop(key, None)
    d["light"].update(irradiance=0.0, ambient=1.0)
    d["render"].update(background=1.0)
    if METHODS[method].full_transport:
        d["medium"]["density_scale"] = min(d["medium"]["density_scale"], 4.0)
        d["render"].update(max_depth=2 ** 31 - 1, spp=2)
    return d


@pytest.mark.parametrize("method, backend", FURNACE_CASES)
@prop_settings(10)
@given(data=st.data())
def test_white_furnace_gives_one(method, backend, data):
    """Albedo 1 under ambient 1 in front of background 1, sun off: every
    pixel is 1 (what is not transmitted is scattered, and the scattered
    light is the ambient's), within the float32 rounding of the composite.
    The path tracer returns exactly 1 per path (throughput stays 1: albedo 1,
    phase sampled exactly, no roulette at throughput 1); with chromatic
    extinction each path carries one channel with weight 3, so there the
    mean over the channels is 1 per pixel, each channel only on average."""
    family = scene_dicts(sun=False) if backend == "numpy" else warp_scene_dicts()
    scene = load(_furnace(data.draw(family), method))
    medium = prepare_medium(scene)
    kw = {"min_level": 2, "max_level": 2} if method == "raymarch_single" else {}
    img = render_or_refuse(scene, method, backend, medium, **kw)
    assume(img is not None)
    n = scene.render.slices if METHODS[method].is_slicer else \
        march_samples(scene, medium, level=2) if method == "raymarch_single" else 16
    if METHODS[method].full_transport and scene.medium.chromatic_extinction:
        img = img.mean(axis=-1)
    err = float(np.abs(img - 1.0).max())
    assert err <= rounding(n), (err, rounding(n))
