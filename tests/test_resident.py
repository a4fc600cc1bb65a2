"""The resident scene (:class:`volgi.render.Renderer`): built once, then frames
that never read the host volume, equal to the one-shot :func:`render`."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import measure  # noqa: F401  (wires both backend families)
from volgi.errors import MethodError, SceneError
from volgi.registry import METHODS
from volgi.render import Renderer, render
from volgi.scene_io import scene_from_dict
from volgi.transfer_functions import prepare_medium

OPTIONS = {"pathtrace": {"spp": 4}, "pathtrace_oidn": {"spp": 4},
           "photon_grid": {"photons": 2000, "grid": 6}}
def _has_oidn() -> bool:
    try:
        import pyoidn  # noqa: F401
    except ImportError:
        return False
    return True


def _cuda() -> bool:
    from gpu_warp.device import cuda_available
    return cuda_available()


NO_CUDA = pytest.mark.skipif(not _cuda(), reason="no CUDA device: the warp-cuda case runs on a GPU")
BACKENDS = ["numpy", "warp-cpu", pytest.param("warp-cuda", marks=NO_CUDA)]
CASES = [pytest.param(m, b, marks=[NO_CUDA] if b == "warp-cuda" else [])
         for m, info in METHODS.items() for b in ("numpy", "warp-cpu", "warp-cuda")
         if b in info.backends and (m != "pathtrace_oidn" or _has_oidn())]


def _scene(**render):
    return scene_from_dict({"volume": {"source": "sphere", "resolution": [10, 9, 8]},
                            "transfer": {"albedo": [[0.0, 0.6, 0.7, 0.8], [1.0, 0.9, 0.8, 0.7]]},
                            "medium": {"density_scale": 6.0, "phase": {"type": "hg", "g": 0.4}},
                            "camera": {"width": 8, "height": 7},
                            "render": {"slices": 12, "light_buffer": 12, "surface_shading": 0.5,
                                       **render}},
                           "resident.toml")


class Poisoned:
    """A host array that raises on any read of its values; its shape stays
    readable (a frame may ask how large the medium is, not what is in it)."""

    def __init__(self, a: np.ndarray):
        self.shape, self.ndim, self.size, self.dtype = a.shape, a.ndim, a.size, a.dtype

    def __array__(self, *args, **kwargs):
        raise AssertionError("a frame read the host volume")

    def __getattr__(self, name):
        raise AssertionError(f"a frame read the host volume (.{name})")

    def __getitem__(self, key):
        raise AssertionError("a frame read the host volume ([...])")


def _poison(medium) -> None:
    for name in ("sigma_t", "albedo", "emission"):
        a = getattr(medium, name)
        if a is not None:
            object.__setattr__(medium, name, Poisoned(a))


@pytest.mark.parametrize("method,backend", CASES)
def test_a_frame_reads_no_host_volume_and_equals_the_one_shot_render(method, backend):
    """After the build the caller's medium arrays raise on any read; every
    method still renders, and its frame equals a one-shot render of an
    untouched medium to float32 rounding (the same seed: the same samples)."""
    sc = _scene()
    opts = OPTIONS.get(method, {})
    expected = render(sc, method, backend, medium=prepare_medium(sc), **opts).image
    medium = prepare_medium(sc)
    rd = Renderer(sc, backend, medium=medium)
    _poison(medium)
    img = rd.render(method, **opts).image
    again = rd.render(method, **opts).image
    peak = float(np.abs(expected).max())
    assert peak > 0
    np.testing.assert_allclose(img, expected, rtol=0, atol=2e-6 * peak)
    np.testing.assert_allclose(again, expected, rtol=0, atol=2e-6 * peak)


@pytest.mark.parametrize("backend", BACKENDS)
def test_an_unchanged_medium_builds_nothing_and_a_changed_one_changes_the_image(backend):
    """Frames count their builds: the second frame of a medium builds no part
    (a slicer, whose renderer is kept, and the photon grid, which reads the
    medium, its majorant and its cell masses every frame); an explicit update
    with a denser medium builds anew and darkens the sphere's transmittance
    (less background shows through)."""
    sc = _scene(background=[1.0, 1.0, 1.0])
    rd = Renderer(sc, backend)
    a = rd.render("shadowed").image
    rd.render("photon_grid", **OPTIONS["photon_grid"])
    built = dict(rd.state.builds)
    b = rd.render("shadowed")
    p = rd.render("photon_grid", **OPTIONS["photon_grid"])
    assert dict(rd.state.builds) == built and b.info["resident_build_seconds"] == 0.0
    assert p.info["resident_build_seconds"] == 0.0
    np.testing.assert_array_equal(a, b.image)
    denser = dataclasses.replace(rd.medium, sigma_t=rd.medium.sigma_t * 4.0)
    old = rd.state
    rd.update(denser)
    assert rd.state is not old
    c = rd.render("shadowed").image
    assert float(c.mean()) < float(a.mean()) - 1e-3


def test_render_reuses_the_state_kept_on_the_medium_by_identity():
    """The one-shot call with the same medium object reuses its renderer (no
    build); an equal medium prepared again is another object and builds anew."""
    sc = _scene()
    med = prepare_medium(sc)
    render(sc, "pathtrace", "warp-cpu", medium=med, spp=2)
    state = med.__dict__["_volgi_renderers"]["warp-cpu"].state
    n = sum(state.builds.values())
    r = render(sc, "pathtrace", "warp-cpu", medium=med, spp=2)
    assert sum(state.builds.values()) == n and r.info["resident_build_seconds"] == 0.0
    other = prepare_medium(sc)
    render(sc, "pathtrace", "warp-cpu", medium=other, spp=2)
    assert other.__dict__["_volgi_renderers"]["warp-cpu"].state is not state


@pytest.mark.parametrize("device", ["cpu", pytest.param("cuda:0", marks=NO_CUDA)])
def test_the_device_majorant_equals_its_numpy_twin_exactly(device):
    """The Warp reduction and the NumPy twin agree bit for bit (a maximum
    rounds nothing), on a volume whose sides are not multiples of the block,
    with hot single voxels at block corners."""
    from cpu_reference.majorant import majorant_grid as numpy_twin
    from gpu_warp.majorant import majorant_grid as on_device
    rng = np.random.default_rng(3)
    sig = rng.random((13, 9, 17)).astype(np.float32)
    sig[7, 0, 8] = 50.0                      # a block corner: its dilation reaches 3 blocks
    sig[12, 8, 16] = 80.0
    for block in (1, 4, 8, 17):
        np.testing.assert_array_equal(on_device(sig, block, device), numpy_twin(sig, block))


def test_the_device_gradient_equals_numpys():
    """:func:`gpu_warp.resident.gradient_volume_device` against
    :func:`volgi.transfer_functions.gradient_volume` (float64 both; the stored
    float32 normals agree to rounding), including a density near float32's
    largest, where a float32 |grad|^2 would overflow."""
    import warp as wp
    from gpu_warp.resident import gradient_volume_device
    from volgi.transfer_functions import gradient_volume
    rng = np.random.default_rng(5)
    for scale in (1.0, 1e30):
        sig = (rng.random((6, 7, 5)) * scale).astype(np.float32)
        vox = (0.25, 0.5, 0.3)
        ref, g_ref = gradient_volume(sig, vox)
        got, g_dev = gradient_volume_device(wp.array(sig, dtype=float, device="cpu"), vox)
        assert g_dev == g_ref == 0.25
        np.testing.assert_allclose(got.numpy(), ref, rtol=0, atol=2e-7)


def test_the_device_cell_masses_equal_the_numpy_integral():
    """:func:`gpu_warp.photon_masses.mass_grid_device` against
    :func:`volgi.photon_grid.mass_grid` (the same separable weights, float64
    both), for cells coarser and finer than the voxels."""
    import warp as wp
    from gpu_warp.photon_masses import mass_grid_device
    from volgi.photon_grid import mass_grid
    med = prepare_medium(_scene())
    sig = wp.array(med.sigma_t, dtype=float, device="cpu")
    for shape in ((3, 4, 5), (16, 11, 12)):
        ref = mass_grid(med, shape)
        np.testing.assert_allclose(mass_grid_device(med, sig, shape).numpy(), ref,
                                   rtol=1e-6, atol=1e-7 * ref.max())


def test_a_medium_larger_than_the_device_is_refused_at_build_in_one_line():
    """The estimate is checked before anything is allocated on the device."""
    from volgi.render import check_device_memory
    sc = _scene()
    med = prepare_medium(sc)
    with pytest.raises(SceneError) as e:
        check_device_memory(sc, med, 1000, "warp-cuda")
    msg = str(e.value)
    assert "\n" not in msg and "resident.toml on warp-cuda" in msg and "limit is 1e+03" in msg
    check_device_memory(sc, med, 10 ** 9, "warp-cuda")
    with pytest.raises(MethodError):
        Renderer(sc, "warp-cpu").render("no_such_method")


def test_the_renderer_refuses_before_it_allocates(monkeypatch):
    """With a device of 1000 bytes the build stops at the estimate: the
    backend's resident hook (the first allocation) is never called."""
    import dataclasses as dc

    from volgi import registry
    runner = registry.family_runner("warp")

    def never(medium, backend):
        raise AssertionError("allocated before the memory check")

    monkeypatch.setitem(registry._FAMILY_RUNNERS, "warp",
                        dc.replace(runner, memory_bytes=lambda backend: 1000, resident=never))
    with pytest.raises(SceneError, match="limit is 1e\\+03 bytes"):
        Renderer(_scene(), "warp-cpu")


@pytest.mark.parametrize("method", ["shadowed", "pathtrace", "photon_grid"])
def test_an_image_left_on_the_device_is_its_own_frames(method):
    """A frame's image read after the next frame (another camera) is still its
    own: equal to a one-shot render of its scene (a renderer that reused its
    image buffer without a copy would hand back the later frame)."""
    from volgi.scene import CameraSpec
    sc = _scene()
    moved = dataclasses.replace(sc, camera=CameraSpec(position=(3.0, 1.0, 2.0),
                                                      width=8, height=7))
    opts = OPTIONS.get(method, {})
    rd = Renderer(sc, "warp-cpu")
    first = rd.render(method, **opts)
    later = rd.render(method, scene=moved, **opts)
    expected = render(sc, method, "warp-cpu", medium=prepare_medium(sc), **opts).image
    assert not first.on_host and np.abs(later.image - expected).max() > 1e-3 * expected.max()
    np.testing.assert_allclose(first.image, expected, rtol=0, atol=2e-6 * expected.max())
