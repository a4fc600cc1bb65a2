"""The measurement layer: what the CLI, the lessons and the bench all measure with.

- :mod:`measure.metrics` (and its Torch twin :mod:`measure.metrics_torch`):
  the image metrics, from scikit-image and colour-science;
- :mod:`measure.reference_cache`: ground-truth images rendered once and cached;
- :mod:`measure.timing`: clocks (wall, CUDA events) and the benchmark loop;
- :mod:`measure.environment`: the run-environment record (machine, card,
  versions, commit) every result carries.

It sits above both backends and below the bench and the lessons. Importing it
wires the backends: each backend package registers its family with
:mod:`volgi.registry` when imported, and both imports cost nothing until
something renders.
"""
import cpu_reference  # noqa: F401  (registers the cpu family)
import gpu_warp  # noqa: F401  (registers the warp family)
