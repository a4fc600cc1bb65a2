"""Running a student's function inside the real renderer.

Where a lesson's step is a stage of the reference slicer (the opacity, the
compositing operators, the light pass's attenuation, the blur, ...), the
checker and the notebook render with the student's function *in place of* the
reference's, so the picture is the student's own render.
:func:`student_stages` swaps the named stages for the duration of a ``with``
block and puts the reference's back afterwards, even on an error.

:data:`STAGES` is the one place that knows where each stage lives in
``cpu_reference``: if a stage is renamed there, this table (and only it)
changes, and :func:`student_stages` says which entry is stale instead of
silently rendering with the reference.
"""
from __future__ import annotations

from contextlib import contextmanager

import cpu_reference.shadow_volume as _shadow_volume
import cpu_reference.slicer as _slicer

#: stage name -> (module, attribute) the renderer calls it through
STAGES = {
    "opacity": (_slicer, "opacity"),
    "composite_under": (_slicer, "composite_under"),
    "composite_over": (_slicer, "composite_over"),
    "calc_vectors": (_slicer, "calc_vectors"),
    "slice_planes": (_slicer, "slice_planes"),
    "attenuate": (_slicer, "draw_slice_light_view_direct"),
    "phase_eval": (_slicer, "phase_eval"),
    "tap_pattern": (_slicer, "tap_pattern"),
    "blur_light_buffer": (_slicer, "blur_light_buffer"),
    "indirect_extinction": (_slicer, "indirect_extinction"),
    "surface_shading": (_slicer, "surface_shading"),
    "sweep_shadow_volume": (_shadow_volume, "sweep_shadow_volume"),
    "render_half_angle": (_slicer, "render_half_angle"),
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
    saved = []
    try:
        for name, fn in stages.items():
            module, attr = STAGES[name]
            if not hasattr(module, attr):
                raise RuntimeError(f"lessons.plumbing.STAGES[{name!r}]: {module.__name__} has "
                                   f"no {attr} any more; point the entry at the renamed stage")
            saved.append((module, attr, getattr(module, attr)))
            setattr(module, attr, fn)
        yield
    finally:
        for module, attr, old in reversed(saved):
            setattr(module, attr, old)


def reference_stage(name: str):
    """The reference's own function for a stage (what :func:`student_stages` replaces)."""
    module, attr = STAGES[name]
    return getattr(module, attr)
