"""Temporal stability: how much a row's image changes from one frame to the next.

An animation renders every frame anew. A Monte Carlo method draws new samples
each frame (a new seed), and the difference between two such frames is the
flicker a user sees even when nothing in the scene moves. The bench measures
it for every row it times, at no extra render: the warm-up call (which it makes
anyway, to leave compilation out of the timings) renders the same scene at a
second seed, the timed calls at the first (:func:`frame_seeds`), and the
column is the relative L2 (:func:`measure.metrics.rel_l2`, scikit-image's
``normalized_root_mse``) of the timed image against the warm-up's.

- Monte Carlo rows (``pathtrace``, ``pathtrace_oidn``): seeds ``s + 1`` and
  ``s + 2``, where ``s`` is the reference's seed, so that a row's noise is
  independent of the reference's as well. For the raw path tracer the value is
  about ``sqrt(2)`` times its own relative noise.
- Slicer rows: ``render.seed`` is no input of theirs, and their blur jitter
  (``render.jitter``: fixed, rotated per slice, blue noise per texel) is a fixed
  function of the slice index with no frame input to advance, so the two frames
  come out identical: the column is 0, measured, not assumed.
- Peers take no seed: the warm-up and the timed call have the same inputs.
- References are not rendered twice (a second converged render would double
  the slowest rows of a run): their column is empty with the reason, and for
  ``pathtrace`` the value two independent renders would have, ``sqrt(2)``
  times its noise floor.
"""
from __future__ import annotations

import math
from typing import Optional

import numpy as np

from volgi.registry import METHODS

from measure.metrics import rel_l2

#: Seeds are int32 in the kernels (``render.seed`` in [0, 2^31 - 1]).
SEED_MODULUS = 2 ** 31


def frame_seeds(seed: int) -> tuple[int, int]:
    """The seeds of a row's two frames: ``(timed, warm-up)``, ``s + 1`` and
    ``s + 2`` for reference seed ``s`` (wrapped into the int32 range)."""
    return (int(seed) + 1) % SEED_MODULUS, (int(seed) + 2) % SEED_MODULUS


def stability_fields(image_warmup, image, seeds: Optional[tuple] = None,
                     note: str = "") -> dict:
    """The row fields of the temporal-stability column.

    Parameters
    ----------
    image_warmup, image : ndarray, shape (H, W, 3)
        The two frames (linear radiance).
    seeds : tuple of int, optional
        ``(timed, warm-up)`` seeds; None when the two calls had the same inputs.
    note : str
        What the two frames differ in, or why they cannot differ.

    Returns
    -------
    dict
        ``stability_rel_l2`` (relative L2 of ``image`` against
        ``image_warmup``), ``stability_seeds`` and ``stability_note``.
    """
    a = np.asarray(image_warmup, dtype=np.float64)
    b = np.asarray(image, dtype=np.float64)
    value = 0.0 if np.array_equal(a, b) else rel_l2(a, b)  # bit-identical frames: exactly 0
    return {"stability_rel_l2": value, "stability_seeds": list(seeds) if seeds else None,
            "stability_note": note}


def method_note(method: str, render) -> str:
    """What a method's two frames differ in (``render`` is the scene's RenderSpec)."""
    info = METHODS.get(method)
    if info is None or not info.is_slicer:
        return "seed"
    if "jitter" in info.sweep and render.taps > 1:
        return (f"seed (not read by the slicers); jitter {render.jitter} is fixed per slice "
                "index, with no frame input to advance")
    return "seed (not read by the slicers; no jitter)"


def reference_stability(method: str, noise: Optional[float]) -> dict:
    """The column of a reference row: not measured, with the reason and, for a
    Monte Carlo reference of relative noise ``noise``, the value two
    independent renders would have (``sqrt(2) * noise``)."""
    expected = math.sqrt(2.0) * noise if isinstance(noise, float) else None
    why = "not rendered twice: a second render would double this reference's time"
    if expected is not None:
        why += f"; two independent renders would differ by sqrt(2) x its noise = {expected:.3g}"
    return {"stability_rel_l2": None, "stability_seeds": None, "stability_note": why,
            "stability_expected": expected}
