"""Path-traced batches merged into one estimate, as if rendered at once.

A batch of ``n`` samples per pixel comes back as its mean ``m`` and standard
error ``s`` (:func:`gpu_warp.pathtrace.render_pathtrace`); its sum is ``n m``
and its sum of squares ``(n - 1) n s^2 + n m^2`` (the sample variance is
``n s^2``). Summing those over batches and dividing again gives the mean and
standard error of all the samples together: the progressive live render and
the truth both grow this way while the view is still. How far a sum still is
from its limit is :attr:`Accumulator.noise`, the relative L2 of its standard
error (the bench's noise floor of a reference).
"""
from __future__ import annotations

from typing import Optional

import numpy as np

from measure.metrics import noise_rel_l2


class Accumulator:
    """Running sums of batches of one image (float64)."""

    def __init__(self):
        self.n = 0
        self._sum: Optional[np.ndarray] = None
        self._sq: Optional[np.ndarray] = None

    def add(self, mean: np.ndarray, std_error: Optional[np.ndarray], n: int) -> None:
        m = np.asarray(mean, np.float64)
        var = 0.0 if std_error is None else np.square(np.asarray(std_error, np.float64)) * n
        s, sq = n * m, (n - 1) * var + n * m * m
        if self._sum is None:
            self._sum, self._sq = s, sq
        else:
            self._sum += s
            self._sq += sq
        self.n += int(n)

    @property
    def image(self) -> np.ndarray:
        """The mean of every sample so far, float32."""
        return (self._sum / self.n).astype(np.float32)

    @property
    def std_error(self) -> Optional[np.ndarray]:
        if self.n < 2:
            return None
        mean = self._sum / self.n
        var = np.maximum(self._sq - self.n * mean * mean, 0.0) / (self.n - 1)
        return np.sqrt(var / self.n).astype(np.float32)

    @property
    def noise(self) -> float:
        """The relative L2 its own standard error carries (the bench's noise
        floor, :func:`measure.metrics.noise_rel_l2`); inf before two samples."""
        se = self.std_error
        return float("inf") if se is None else float(noise_rel_l2(self._sum / self.n, se))
