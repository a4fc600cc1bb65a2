"""The two backends mirror each other file for file and stage for stage.

For every public function of ``cpu_reference/X.py``, ``gpu_warp/X.py`` defines
one of the same name: a host function, a ``@wp.func``, a kernel
``<name>_kernel``, or one of those built inside a ``make_*`` factory (the
stages specialised per feature set). And every Warp kernel ``<name>_kernel``
of a mirrored file is the twin of a reference function ``<name>``. The files
are read with :mod:`ast`; nothing is imported.

Every light model of the registry (:class:`volgi.registry.LightModelInfo`)
is a class with the stages of :data:`volgi.registry.LIGHT_MODEL_STAGES` on both
sides: the reference's light state and its Warp kernel set, of the same name
in files of the same name (these two are imported).

``python -m tests.test_mirror`` prints the stages of each file pair.
"""
from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CPU, WARP = ROOT / "cpu_reference", ROOT / "gpu_warp"

#: "file.py" or "file.py:name" -> why it has no twin in the other backend
NOT_MIRRORED = {
    "backend.py": "NumPy/Torch array namespaces; Warp's device choice is gpu_warp/device.py",
    "transfer.py:correct_opacity": "opacity correction of transfer-function samples, "
                                   "array-API only: no kernel resamples at another ds",
    "transfer.py:correct_premultiplied": "the colour half of correct_opacity, array-API only",
    "phase.py:isotropic_eval": "Warp's isotropic lobe is the constant INV_4PI in lobe_eval",
    "phase.py:phase_mean_cosine": "a NumPy quadrature for the tests, not a rendering stage",
    "slicer.py:draw_slices_kernel": "kernel version 2 walks every slice of a pixel in one "
                                    "thread; the reference loops in render_half_angle",
    "slicer.py:render_half_angle_array": "the image as a backend array that keeps its Torch "
                                         "autograd graph (calibration); Warp differentiates "
                                         "its stage functions under wp.Tape instead "
                                         "(tests/test_light_models.py)",
    "light_models.py:next_slice_kernel": "the light pass of OctaveLight.next_slice and "
                                         "ScatteredLight.next_slice, stages of the light-model "
                                         "interface (test_light_models_have_one_interface)",
    "light_models.py:next_slices_kernel": "kernel version 2: OctaveLight.next_slice for every "
                                          "slice of a texel's light ray in one thread (optical "
                                          "depth needs no neighbours)",
    "slicer.py:light_model": "Warp's is gpu_warp/kernel_spec.py:light_model (the kernel spec "
                             "is built from the light model's kernel set)",
    "diffusion.py:shadow_optical_depth": "Warp's twin is the ray march's own wp.func "
                                         "(gpu_warp/raymarch.py), which sun_source_kernel calls",
    "diffusion.py:diffusion_operator": "Warp's is gpu_warp/diffusion_cg.py:"
                                       "diffusion_operator_kernel (matrix-free: the diagonal "
                                       "and face conductances its CG applies)",
    "diffusion.py:stratum_source": "the student's stage of lesson 11, a function of its own "
                                   "so a student's can replace it; Warp computes the same "
                                   "product inline in sun_source_kernel",
    "diffusion.py:boundary_outflow": "an energy diagnostic the tests read off the reference",
    "resident.py:resident_of": "NumPy's resident medium is a view of the caller's with the "
                               "state attached; Warp passes its state to every stage "
                               "(gpu_warp/resident.py:resident_for)",
    "resident.py:gradient_kernel": "a pass of gradient_volume_device, the device twin of the "
                                   "core's NumPy volgi.transfer_functions.gradient_volume, "
                                   "which the reference calls",
    "resident.py:gradient_max_kernel": "the other pass of gradient_volume_device",
    "diffusion.py:store_channel_kernel": "one channel's float64 CG solution into the vec3 "
                                         "fluence, clamped at 0 (the reference's np.maximum)",
}


def public_functions(path: Path) -> list[str]:
    """Top-level functions not starting with ``_``, in file order."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    return [n.name for n in tree.body
            if isinstance(n, ast.FunctionDef) and not n.name.startswith("_")]


def all_functions(path: Path) -> set[str]:
    """Every function defined in the file, nested ones (factories' kernels) included."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    return {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}


def mirrored_files() -> list[str]:
    return sorted(p.name for p in CPU.glob("*.py")
                  if p.name != "__init__.py" and p.name not in NOT_MIRRORED)


def test_every_reference_file_has_a_warp_file():
    missing = [f for f in mirrored_files() if not (WARP / f).exists()]
    assert not missing, f"cpu_reference files with no gpu_warp twin: {missing}"


def _rel(p: Path) -> Path:
    return p.relative_to(ROOT) if p.is_relative_to(ROOT) else p


def stages_without_twin(cpu: Path, warp: Path) -> list[str]:
    """Public functions of ``cpu`` with no function or kernel of the same name in ``warp``."""
    f, have = cpu.name, all_functions(warp)
    return [f"{_rel(cpu)}:{name}: no {name} or {name}_kernel in {_rel(warp)}"
            for name in public_functions(cpu)
            if f"{f}:{name}" not in NOT_MIRRORED and name not in have
            and f"{name}_kernel" not in have]


def kernels_without_stage(cpu: Path, warp: Path) -> list[str]:
    """Kernels ``<name>_kernel`` of ``warp`` with no function ``<name>`` in ``cpu``."""
    f, stages = cpu.name, set(public_functions(cpu))
    return [f"{_rel(warp)}:{name}: no {name[:-7]} in {_rel(cpu)}"
            for name in sorted(all_functions(warp))
            if name.endswith("_kernel") and not name.startswith("make_")
            and name[:-len("_kernel")] not in stages and f"{f}:{name}" not in NOT_MIRRORED]


def test_every_reference_stage_has_a_warp_twin():
    bad = [b for f in mirrored_files() for b in stages_without_twin(CPU / f, WARP / f)]
    assert not bad, "\n".join(bad)


def test_every_warp_kernel_has_a_reference_stage():
    bad = [b for f in mirrored_files() for b in kernels_without_stage(CPU / f, WARP / f)]
    assert not bad, "\n".join(bad)


def test_the_exceptions_are_still_needed():
    stale = []
    for key in NOT_MIRRORED:
        f, _, name = key.partition(":")
        if not name:
            if (WARP / f).exists() and set(public_functions(CPU / f)) <= all_functions(WARP / f):
                stale.append(key)
        elif name.endswith("_kernel"):
            if (name not in all_functions(WARP / f)
                    or name[:-len("_kernel")] in public_functions(CPU / f)):
                stale.append(key)
        elif name not in public_functions(CPU / f) or name in all_functions(WARP / f):
            stale.append(key)
    assert not stale, f"listed as not mirrored but mirrored (or gone): {stale}"


def _resolve(family: str, info):
    """The module and class ``family`` registered for ``info`` (its backend's
    light-model modules loaded first, so that their classes have registered)."""
    import importlib
    import sys
    from volgi.registry import light_class
    if info.module:     # where each backend loads it from
        importlib.import_module(f"{'cpu_reference' if family == 'cpu' else 'gpu_warp'}.{info.module}")
    cls = light_class(family, info)
    return sys.modules[cls.__module__], cls


def light_models() -> dict:
    """Every light model of the registry, by name (a model serves several methods)."""
    from volgi.registry import METHODS
    return {m.light.name: m.light for m in METHODS.values() if m.light is not None}


def interface_problems(info) -> list[str]:
    """What ``info``'s two classes lack of the light-model interface."""
    from volgi.registry import LIGHT_MODEL_STAGES
    (cmod, ccls), (wmod, wcls) = _resolve("cpu", info), _resolve("warp", info)
    cpu, warp = f"{cmod.__name__}:{ccls.__name__}", f"{wmod.__name__}:{wcls.__name__}"
    bad = []
    if ccls.__name__ != wcls.__name__ or Path(cmod.__file__).name != Path(wmod.__file__).name:
        bad.append(f"{info.name}: {cpu} and {warp} are not twins (same class name "
                   f"in files of the same name)")
    for stage in LIGHT_MODEL_STAGES:
        if not callable(getattr(ccls, stage, None)):
            bad.append(f"{info.name}: {cpu} has no stage {stage}")
        w = getattr(wcls, stage, None)
        # a model solved whole before the first slice has no per-slice light pass
        if not (callable(w) or (stage == "next_slice" and w is None and wcls.solved_whole)):
            bad.append(f"{info.name}: {warp} has no stage {stage}")
    return bad


def test_light_models_have_one_interface():
    bad = [b for info in light_models().values() for b in interface_problems(info)]
    assert not bad, "\n".join(bad)


def test_the_interface_check_sees_a_missing_stage(monkeypatch):
    """A class that is not a light model is reported (the check can fail)."""
    from cpu_reference.shadow_volume import ShadowVolume
    from gpu_warp.light_buffer import LightState
    from volgi import registry
    broken = registry.LightModelInfo("broken")
    monkeypatch.setitem(registry._LIGHT_CLASSES, ("cpu", "broken"), ShadowVolume)
    monkeypatch.setitem(registry._LIGHT_CLASSES, ("warp", "broken"), LightState)
    problems = interface_problems(broken)
    assert any("not twins" in p for p in problems)
    assert any("no stage initial_light" in p for p in problems)
    assert len(light_models()) >= 4


def test_the_walk_sees_stages():
    """Guard against a walker that finds nothing and so passes everything."""
    assert "draw_slice" in public_functions(CPU / "slicer.py")
    assert "draw_slice_light_view_kernel" in all_functions(WARP / "light_buffer.py")


if __name__ == "__main__":
    for f in mirrored_files():
        print(f"{f}: {', '.join(public_functions(CPU / f))}")
