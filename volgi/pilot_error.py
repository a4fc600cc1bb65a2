"""The pilot's measured error, debiased for its truth's noise, and the path
tracer's own noise scaled by its samples (issue 29; :mod:`volgi.pilots`, step 4)."""
from __future__ import annotations

import math

import numpy as np

from .pilot_truth import TRUTH_METHOD, Truth

#: relative uncertainty of the truth's own squared noise (its per-pixel
#: variance estimate), added to the measurement's variance
FLOOR_REL_SD = 0.1


def pilot_error(truth: Truth, image: np.ndarray) -> tuple[float, float, float]:
    """``(measured, e_hat, sd_log)``: the raw relative L2 against the truth,
    the estimate against the noise-free truth (:mod:`volgi.pilots`, step 4;
    floored at one standard deviation of ``e^2``) and the sd of its log."""
    r = np.asarray(truth.image, np.float64)
    s2 = np.asarray(truth.std_error, np.float64) ** 2
    d2 = (np.asarray(image, np.float64) - r) ** 2
    D, S, R = float(d2.sum()), float(s2.sum()), float((r * r).sum())
    T = max(R - S, 1e-12 * R, 1e-300)
    var = (4.0 * float((np.maximum(d2 - s2, 0.0) * s2).sum()) + 2.0 * float((s2 * s2).sum())
           + (FLOOR_REL_SD * S) ** 2) / (T * T)
    e2, sd = (D - S) / T, math.sqrt(var)
    e2_hat = max(e2, sd, 1e-12)
    return math.sqrt(D / max(R, 1e-300)), math.sqrt(e2_hat), min(0.5 * sd / e2_hat, 3.0)


def is_truth_estimator(method: str, settings: dict) -> bool:
    """``method`` at ``settings`` is the pilot truth's own estimator at fewer samples."""
    return method == TRUTH_METHOD and "spp" in settings


def transfer_input(method: str, settings: dict, truth_floor: float, truth_spp: int,
                   e_hat: float, sd_log: float) -> tuple[float, float]:
    """``(log e, sd of log e)``, what the transfer carries to full size: the
    pilot's error, or, for the truth's own estimator at ``spp`` samples, the
    truth's noise floor scaled to them, ``floor sqrt(truth_spp / spp)`` (an
    unbiased estimate's relative L2 falls as ``1 / sqrt(spp)``, and a pixel's
    per-sample variance barely depends on the pixel count), with the floor's own
    spread. On the held-out calibration scenes the log of the full-size error
    over it has an sd of 0.085 where the pilot's own error, transferred, has 0.21
    (``bench.planner_pilots --fit``)."""
    if is_truth_estimator(method, settings):
        noise = max(truth_floor, 1e-12) * math.sqrt(truth_spp / max(settings["spp"], 1))
        return math.log(noise), 0.5 * FLOOR_REL_SD
    return math.log(e_hat), sd_log
