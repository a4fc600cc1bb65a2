"""Running a student's function inside the real renderer.

Where a lesson's step is a stage of the reference slicer (the opacity, the
compositing operators, the light pass's attenuation, the blur, ...), the
checker and the notebook render with the student's function *in place of* the
reference's, so the picture is the student's own render.
:func:`student_stages` swaps the named stages for the duration of a ``with``
block and puts the reference's back afterwards, even on an error.

:data:`STAGES` is the one place that knows where each stage lives in
``cpu_reference``: if a stage is renamed there, this table (and only it)
changes, and :func:`student_stages` says which entry is stale (missing, or
never called by the render) instead of silently rendering with the reference.
"""
from __future__ import annotations

from contextlib import contextmanager

import numpy as np

import cpu_reference.diffusion as _diffusion
import cpu_reference.frame as _frame_setup
import cpu_reference.light_buffer as _light_buffer
import cpu_reference.shadow_volume as _shadow_volume
import cpu_reference.slicer as _slicer
import cpu_reference.transfer as _transfer
import volgi.frame as _frame

#: stage name -> the (module, attribute) pairs the renderer calls it through
#: (a function imported by name into two modules is called through both)
STAGES = {
    "opacity": ((_transfer, "opacity"), (_light_buffer, "opacity")),
    "composite_under": ((_slicer, "composite_under"),),
    "composite_over": ((_slicer, "composite_over"),),
    "calc_vectors": ((_frame, "calc_vectors"),),
    "slice_planes": ((_frame, "slice_planes"),),
    "attenuate": ((_light_buffer, "draw_slice_light_view_direct"),),
    "phase_eval_directions": ((_frame_setup, "phase_eval_directions"),),
    "tap_pattern": ((_light_buffer, "tap_pattern"),),
    "blur_light_buffer": ((_light_buffer, "blur_light_buffer"),),
    "indirect_extinction": ((_light_buffer, "indirect_extinction"),),
    "surface_shading": ((_slicer, "surface_shading"),),
    "sweep_light_buffer": ((_shadow_volume, "sweep_light_buffer"),),
    "render_half_angle": ((_slicer, "render_half_angle"),),
    "stratum_source": ((_diffusion, "stratum_source"),),
}


@contextmanager
def student_stages(**stages):
    """Render with the given stages replaced: ``with student_stages(opacity=f): ...``.

    Raises
    ------
    KeyError
        A stage name not in :data:`STAGES`.
    RuntimeError
        The reference no longer has the attribute :data:`STAGES` names.
    """
    saved, calls = [], {name: 0 for name in stages}
    try:
        for name, fn in stages.items():
            counted = _counted(fn, name, calls)
            for module, attr in STAGES[name]:
                if not hasattr(module, attr):
                    raise RuntimeError(f"lessons.plumbing.STAGES[{name!r}]: {module.__name__} "
                                       f"has no {attr} any more; point the entry at the "
                                       "renamed stage")
                saved.append((module, attr, getattr(module, attr)))
                setattr(module, attr, counted)
        yield
    finally:
        for module, attr, old in reversed(saved):
            setattr(module, attr, old)
    # only after a render that went through: a stage that was never called means
    # the renderer reaches it some other way now, and the picture is not the student's
    unused = [n for n, k in calls.items() if k == 0]
    if unused:
        raise RuntimeError(f"lessons.plumbing: the renderer never called {', '.join(unused)} "
                           "through STAGES; point the entries at where it is called now")


def _counted(fn, name: str, calls: dict):
    def stage(*args, **kwargs):
        calls[name] += 1
        with np.errstate(all="ignore"):    # a NaN is judged in the image, not warned about
            return fn(*args, **kwargs)
    stage.__name__ = getattr(fn, "__name__", name)
    return stage


def reference_stage(name: str):
    """The reference's own function for a stage (what :func:`student_stages` replaces)."""
    module, attr = STAGES[name][0]
    return getattr(module, attr)
