"""Scoring: every run against its primary reference and against ``pathtrace``.

A :class:`Scorer` holds the ground-truth images of a run (filled by the
runner's reference stage) and writes a row's ``ref_*`` metrics (against
:data:`bench.presets.PRIMARY_REFERENCE` of its method) and ``pt_*`` metrics
(against ``pathtrace``) with :func:`bench.metrics.all_metrics`.
"""
from __future__ import annotations

from typing import Optional

from . import metrics as bm
from .presets import PRIMARY_REFERENCE
from .timing import Clock


class Scorer:
    """Ground truths of a run and the metrics of each row against them.

    Attributes
    ----------
    refs : dict
        ``(scene, method) -> (image, std_error or None, row or None)``.
    """

    def __init__(self, clock: Clock):
        self.clock = clock
        self.refs: dict[tuple[str, str], tuple] = {}

    def primary(self, method: str) -> str:
        """The ground truth ``method`` is scored against first."""
        return PRIMARY_REFERENCE.get(method, "pathtrace")

    def has(self, scene: str, method: str) -> bool:
        return (scene, method) in self.refs

    def get(self, scene: str, method: str) -> Optional[tuple]:
        return self.refs.get((scene, method))

    def exposure(self, scene: str) -> float:
        """Display exposure of ``scene``: from its ``pathtrace`` reference, else
        its ``raymarch_single`` one (1 before either exists)."""
        ref = self.refs.get((scene, "pathtrace")) or self.refs.get((scene, "raymarch_single"))
        return bm.exposure_for(ref[0]) if ref else 1.0

    def score(self, scene: str, method: str, image, row: dict) -> None:
        """Metrics against the primary reference (``ref_*``) and pathtrace (``pt_*``)."""
        with self.clock.measure("metrics"):
            primary = self.primary(method)
            row["ref_name"] = primary
            exposure = self.exposure(scene)
            for prefix, ref_method in (("ref_", primary), ("pt_", "pathtrace")):
                ref = self.refs.get((scene, ref_method))
                if ref is None or ref[0].shape != image.shape:
                    continue
                if prefix == "pt_" and primary == "pathtrace" and "ref_rel_l2" in row:
                    # the same pair again: copy, do not recompute (CIEDE2000 is the dear part)
                    row.update({"pt_" + k[4:]: v for k, v in list(row.items())
                                if k.startswith("ref_") and k != "ref_name"})
                    continue
                # looked up at call time: a test counts the calls
                row.update(bm.all_metrics(ref[0], image, exposure=exposure, std_error=ref[1],
                                          prefix=prefix))

    def can_score(self, row: dict) -> bool:
        """Whether a reference ``row``'s method is scored against is here."""
        scene = row["scene"]
        return self.has(scene, "pathtrace") or self.has(scene, self.primary(row["method"]))
