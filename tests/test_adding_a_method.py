"""``docs/ADDING_A_METHOD.md`` checked by doing what it says: a toy light-buffer
method, ``toy_glow``, written from the page alone (its reference light state
``tests/toy/cpu_reference/toy_glow.py`` and Warp kernel set
``tests/toy/gpu_warp/toy_glow.py``), registered at test time as the page's
registry entry and coefficient table, runs through the generic tests the page
lists on both backends (numpy and warp-cpu): the interface check of
``tests/test_mirror.py`` and the conformance tests of ``tests/test_warp_slicer.py``.

The toy is Kniss's direct light buffer plus a precomputed 3-D grid ``gain
P_INDIRECT / (1 + sigma_t)`` added at every eye sample (the shape of the grid
methods), so what it must give is known: the ``shadowed`` image at ``gain =
0``, and a difference to it linear in ``gain``.
"""
from pathlib import Path

import numpy as np
import pytest

from volgi import models
from volgi.errors import MethodError
from volgi.registry import HALF_ANGLE, METHODS, LightModelInfo, MethodInfo, ParamInfo
from volgi.registry import light_buffer_methods
from volgi.render import render
from volgi.scene import PhaseSpec

from tests import test_warp_slicer as conformance
from tests.toy.cpu_reference import toy_glow as cpu_toy   # registers its class
from tests.toy.gpu_warp import toy_glow as warp_toy        # and its kernel set
from tests.test_mirror import interface_problems, kernels_without_stage, stages_without_twin

NAME = "toy_glow"
TOY = LightModelInfo(NAME, params=(ParamInfo("gain", 0.0, 4.0, "share of the grid's light the eye sees"),),
                     prior={"gain": 1.0})
ENTRY = MethodInfo(NAME, "shadows + a toy grid of in-scattered light", "slicer", lit=True,
                   light_pass=True, indirect=False, reference="pathtrace", entry=HALF_ANGLE,
                   sweep=("slices", "surface_shading", "light_buffer"), light=TOY)
#: the page's table in volgi/data/model_params.toml
TABLE = f"\n[{NAME}]\n# gain: share of the grid's light the eye sees (range 0 to 4)\ngain = 0.5\n"


@pytest.fixture
def toy(monkeypatch, tmp_path):
    """The registry entry and the defaults' table, as the page says, for one test."""
    toml = tmp_path / "model_params.toml"
    toml.write_text(models.defaults_path().read_text() + TABLE)
    monkeypatch.setitem(METHODS, NAME, ENTRY)
    monkeypatch.setattr(models, "defaults_path", lambda: toml)
    monkeypatch.setattr(models, "_DEFAULTS", {})
    scene = lambda: (conformance._scene(NAME, phase=PhaseSpec("hg", g=0.5)),  # noqa: E731
                     conformance.cloud("albedo"))
    monkeypatch.setitem(conformance.CASES, NAME, scene)
    monkeypatch.setitem(conformance.OTHER_PARAMS, NAME, (("gain", 1.5),))
    conformance.reference.cache_clear()
    yield scene
    conformance.reference.cache_clear()


def test_the_registry_derives_it(toy):
    """One entry: the lists, the coefficient table, its range and the prior follow."""
    assert NAME in light_buffer_methods() and NAME in models.PARAMS
    assert models.PRIORS[NAME] == {"gain": 1.0}
    assert models.model_params(NAME) == {"gain": 0.5}
    with pytest.raises(MethodError, match="expected 0.0 <= value <= 4.0"):
        models.model_params(NAME, {"gain": 5.0})
    assert interface_problems(TOY) == []
    files = [Path(m.__file__) for m in (cpu_toy, warp_toy)]     # the file-pair rules too
    assert stages_without_twin(*files) == [] and kernels_without_stage(*files) == []


@pytest.mark.parametrize("device", conformance.DEVICES)
def test_the_generic_conformance_tests_take_it(toy, device):
    """Kernel versions 1 (every stage after every slice) and 2, and other
    coefficients through the same renderer, against the NumPy reference."""
    conformance.test_stages_match_reference(device, NAME)
    conformance.test_sweep_matches_reference(device, NAME)
    conformance.test_model_params_match_reference(device, NAME)


@pytest.mark.parametrize("backend", ["numpy", "warp-cpu"])
def test_gain_zero_is_shadowed_and_the_grid_is_linear(toy, backend):
    """``gain = 0``: the ``shadowed`` image; the grid's share is linear in
    ``gain`` (kernel version 3 too on Warp)."""
    scene, medium = toy()
    opts = [{}] if backend == "numpy" else [{"version": 2}, {"version": 3}]
    for o in opts:
        base = render(scene, "shadowed", backend, medium=medium, **o).image.astype(np.float64)
        img = {g: render(scene, NAME, backend, medium=medium, params={"gain": g}, **o)
               .image.astype(np.float64) for g in (0.0, 1.0, 2.0)}
        scale = float(np.abs(base).max())
        assert np.abs(img[0.0] - base).max() <= 1e-6 * scale
        glow = img[1.0] - base
        assert glow.min() >= 0.0 and glow.max() > 0.01 * scale          # the grid shows
        assert np.abs((img[2.0] - base) - 2.0 * glow).max() <= 1e-5 * scale
