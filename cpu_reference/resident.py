"""A medium resident on the CPU reference's array backend (the twin of
:mod:`gpu_warp.resident`).

NumPy's device is host memory, so the resident medium is a view of the
caller's: a :class:`volgi.medium.GridMedium` of its own holding the same
arrays, with the state attached. A frame renders from that view, never from
the caller's object, and every derived part (the backend arrays of
:func:`cpu_reference.medium_grid.upload_medium`, the majorant grid, the
photon grid's cell masses) is built once into the state, as on Warp. On Torch
the uploads are tensors, made once per precision and feature plan.
"""
from __future__ import annotations

import dataclasses

from volgi.medium import GridMedium
from volgi.resident import ResidentState

from .majorant import majorant_grid


class CpuResident(ResidentState):
    """The state of one medium on ``backend`` (``numpy``, ``torch`` or
    ``torch-cuda``); :attr:`medium` is the resident view frames read."""

    def __init__(self, medium: GridMedium, backend: str):
        view = dataclasses.replace(medium)
        for kept in ("sigma_t_max", "sigma_t_mean"):     # computed at the build's check
            if kept in medium.__dict__:
                view.__dict__[kept] = medium.__dict__[kept]
        super().__init__(view, backend)
        object.__setattr__(view, "_resident", self)

    def majorant(self, block: int):
        """The NumPy majorant grid (:func:`cpu_reference.majorant.majorant_grid`)."""
        return self.part(("majorant", int(block)),
                         lambda: majorant_grid(self.medium.sigma_t, int(block)))


def resident_of(medium: GridMedium):
    """The :class:`CpuResident` a resident view belongs to, or None for a
    caller's medium rendered by a stage function directly."""
    return medium.__dict__.get("_resident")
