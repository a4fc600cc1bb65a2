"""Scoring: every run against its primary reference and against ``pathtrace``.

A :class:`Scorer` holds the ground-truth images of a run (filled by the
runner's reference stage) and writes a row's ``ref_*`` metrics (against
:data:`bench.presets.PRIMARY_REFERENCE` of its method) and ``pt_*`` metrics
(against ``pathtrace``) with :class:`measure.metrics.Reference` (the values of
:func:`measure.metrics.all_metrics`, each reference prepared once) or its Torch
twin :class:`measure.metrics_torch.TorchReference`, and where the
``pathtrace`` reference's own noise limits them: ``noise_floor`` (its relative
L2 ``sqrt(sum(std_error^2)) / sqrt(sum(ref^2))``), ``*_at_noise_floor`` (the
error is within :data:`measure.metrics.NOISE_FLOOR_FACTOR` of the floor) and
``pt_rel_l2_debiased`` (the floor taken out in quadrature).
"""
from __future__ import annotations

import threading
from typing import Optional

import numpy as np
import torch

from measure import metrics as bm
from measure.environment import cuda_present
from measure.metrics_torch import TorchReference
from .presets import PRIMARY_REFERENCE
from measure.timing import Clock

#: Where a row's metrics are computed: ``numpy`` (:class:`measure.metrics.Reference`,
#: the spec's libraries), ``torch-cuda`` / ``torch-cpu``
#: (:class:`measure.metrics_torch.TorchReference`, float64), ``auto``: ``torch-cuda``
#: where a CUDA device is, else ``numpy`` (Torch on the CPU is the slower of the two).
METRICS_ENGINES = ("auto", "numpy", "torch-cuda", "torch-cpu")
#: side of the image pair :meth:`Scorer.start_engine` scores to load the Torch
#: engine's kernels
START_SIDE = 16


def _quietly(fn, *args) -> None:
    """``fn(*args)`` on a thread, its error dropped: the first real use of the
    engine meets it again and reports it in the bench's own way (no thread
    traceback on stderr)."""
    try:
        fn(*args)
    except Exception:  # noqa: BLE001 - see the docstring
        pass


def _start_torch_engine(device: str) -> None:
    """Score a small image pair once on ``device``: the CUDA context's Torch
    side, its kernels and libraries load here (6.7 s on an H100, against
    4.5-5.5 ms a row after, ``bench/results/h100/resident_2026-12-24d/``)."""
    rng = np.random.default_rng(0)
    a = rng.random((START_SIDE, START_SIDE, 3)).astype(np.float32)
    ref = TorchReference.prepare(a, 1.0, 0.01 * a, device=device)
    ref.metrics((a * 1.01).astype(np.float32), prefix="ref_", shared={})


def resolve_engine(engine: str) -> str:
    """The engine ``auto`` stands for here (other names are returned checked)."""
    if engine not in METRICS_ENGINES:
        raise ValueError(f"metrics engine: expected one of {METRICS_ENGINES}, got {engine!r}")
    if engine != "auto":
        return engine
    # a CPU-only Torch build has no CUDA even where Warp finds a GPU
    return "torch-cuda" if cuda_present() and torch.cuda.is_available() else "numpy"


class Scorer:
    """Ground truths of a run and the metrics of each row against them.

    Every reference is prepared once per scene (:meth:`prepared`: its L*a*b*
    display image and SSIM terms), and a row's own parts are computed once for
    both of its references.

    Attributes
    ----------
    refs : dict
        ``(scene, method) -> (image, std_error or None, row or None)``.
    engine : str
        One of :data:`METRICS_ENGINES` but ``auto``.
    """

    def __init__(self, clock: Clock, engine: str = "numpy"):
        self.clock = clock
        self.refs: dict[tuple[str, str], tuple] = {}
        self.engine = resolve_engine(engine)
        self._prepared: dict[tuple, tuple] = {}
        self._lock = threading.Lock()
        self._start: Optional[threading.Thread] = None
        self._derived: dict[tuple, tuple] = {}

    @property
    def torch_device(self) -> str:
        return "cuda" if self.on_gpu else "cpu"

    def start_engine(self) -> None:
        """Load the Torch engine on a thread (:func:`_start_torch_engine`), so
        that its start runs beside the first scene's medium and references
        instead of before its first row; nothing on the ``numpy`` engine."""
        if self.engine == "numpy" or self._start is not None:
            return
        self._start = threading.Thread(target=_quietly, args=(_start_torch_engine, self.torch_device),
                                       name="bench-metrics-start", daemon=True)
        self._start.start()

    @property
    def starting(self) -> bool:
        """Whether the engine's start is still running beside the caller."""
        return self._start is not None and self._start.is_alive()

    def wait_engine(self) -> None:
        """Wait for :meth:`start_engine`'s thread (before a timed render or a
        metric); an error there shows again on the first real use."""
        if self._start is not None:
            self._start.join()

    @property
    def on_gpu(self) -> bool:
        """Whether rows are scored on the GPU (then never beside a timed GPU render)."""
        return self.engine == "torch-cuda"

    def prepared(self, scene: str, method: str, exposure: float):
        """The reference ``(scene, method)`` prepared for the metrics at ``exposure``
        (once; again only if the reference image or the exposure changes)."""
        image, std, _ = self.refs[(scene, method)]
        self.wait_engine()
        key = (scene, method, exposure)
        with self._lock:
            hit = self._prepared.get(key)
            if hit is None or hit[0] is not image:
                if self.engine == "numpy":
                    ref = bm.Reference.prepare(image, exposure, std)
                else:
                    ref = TorchReference.prepare(image, exposure, std, device=self.torch_device)
                hit = self._prepared[key] = (image, ref)
        return hit[1]

    def primary(self, method: str) -> str:
        """The ground truth ``method`` is scored against first."""
        return PRIMARY_REFERENCE.get(method, "pathtrace")

    def has(self, scene: str, method: str) -> bool:
        return (scene, method) in self.refs

    def get(self, scene: str, method: str) -> Optional[tuple]:
        return self.refs.get((scene, method))

    def _of_reference(self, name: str, scene: str, method: str, fn):
        """``fn(image, std)`` of the reference ``(scene, method)``, once per
        reference image (a row asks for its scene's exposure and noise floor
        several times; a new image is computed again)."""
        ref, key = self.refs[(scene, method)], (name, scene, method)
        with self._lock:
            hit = self._derived.get(key)
            if hit is None or hit[0] is not ref[0]:
                hit = self._derived[key] = (ref[0], fn(ref[0], ref[1]))
        return hit[1]

    def exposure(self, scene: str) -> float:
        """Display exposure of ``scene``: from its ``pathtrace`` reference, else
        its ``raymarch_single`` one (1 before either exists)."""
        for method in ("pathtrace", "raymarch_single"):
            if (scene, method) in self.refs:
                return self._of_reference("exposure", scene, method,
                                          lambda a, _s: bm.exposure_for(a))
        return 1.0

    def noise_floor(self, scene: str) -> Optional[float]:
        """Relative L2 of the ``pathtrace`` reference's standard error (None before
        it exists or where it has none)."""
        if (scene, "pathtrace") not in self.refs:
            return None
        return self._of_reference("noise", scene, "pathtrace", bm.noise_rel_l2)

    def score(self, scene: str, method: str, image, row: dict) -> None:
        """Metrics against the primary reference (``ref_*``) and pathtrace (``pt_*``)."""
        with self.clock.measure("metrics"):
            primary = self.primary(method)
            row["ref_name"] = primary
            exposure = self.exposure(scene)
            shared: dict = {}  # the row image's own parts, for both references
            for prefix, ref_method in (("ref_", primary), ("pt_", "pathtrace")):
                ref = self.refs.get((scene, ref_method))
                if ref is None or ref[0].shape != image.shape:
                    continue
                if prefix == "pt_" and primary == "pathtrace" and "ref_rel_l2" in row:
                    # the same pair again: copy, do not recompute (CIEDE2000 is the dear part)
                    row.update({"pt_" + k[4:]: v for k, v in list(row.items())
                                if k.startswith("ref_") and k != "ref_name"})
                    continue
                row.update(self.prepared(scene, ref_method, exposure)
                           .metrics(image, prefix=prefix, shared=shared))
            floor_flags(row, self.noise_floor(scene))

    def can_score(self, row: dict) -> bool:
        """Whether a reference ``row``'s method is scored against is here."""
        scene = row["scene"]
        return self.has(scene, "pathtrace") or self.has(scene, self.primary(row["method"]))


def floor_flags(row: dict, floor: Optional[float]) -> None:
    """Put the scene's noise floor and what it means for the row's errors in ``row``."""
    row["noise_floor"] = floor
    for prefix in ("ref_", "pt_"):
        if prefix + "rel_l2" in row:
            row[prefix + "at_noise_floor"] = bm.at_noise_floor(row[prefix + "rel_l2"],
                                                               row.get(prefix + "noise_rel_l2"))
    if "pt_rel_l2" in row:
        row["pt_rel_l2_debiased"] = bm.noise_debiased(row["pt_rel_l2"], floor)
