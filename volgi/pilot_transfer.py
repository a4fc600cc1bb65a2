"""The transfer of a plan's error from pilot size to full size (issue 29).

A pilot renders a plan at a reduced size against a path-traced truth of the
same size (:mod:`volgi.pilots`). Its error is not the full-size error: a
slicer's bias barely moves with the pixel count, a denoiser sees fewer
neighbours, the path tracer's noise per pixel stays. Per method, on the
training scenes,

    log e_full = a + b log e_pilot + c log(side_full / side_pilot) + eps,
    eps ~ N(0, sigma^2),

with ``sigma`` per pilot side from leave-one-scene-out residuals (``python -m
bench.planner_pilots --fit``; coefficients in ``volgi/data/pilot_transfer.toml``).
At ratio 1 the pilot *is* the full render and the transfer is the identity
with no spread. :func:`p_meets` turns the predicted log error and its spread
(the transfer's and the pilot measurement's own) into ``P(error <= budget)``.
This module reads the file only: it is part of the leaf core.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass

from .data_files import data_text
from .errors import MethodError

TRANSFER_FILE = "pilot_transfer.toml"
#: a method the file does not cover: the pilot error as it is, with a wide spread
UNFITTED = (0.0, 1.0, 0.0)
UNFITTED_SIGMA = 1.0


@dataclass(frozen=True)
class Transfer:
    """One method's transfer: ``coef`` (a, b, c) and the held-out ``sigma``."""

    coef: tuple
    sigma: float
    rows: int = 0
    sigma_by_side: tuple = ()      # ((pilot side, sigma), ...): a larger pilot spreads less

    def spread(self, side: int) -> float:
        """The sigma of the fitted pilot side nearest ``side`` (else :attr:`sigma`)."""
        if not self.sigma_by_side:
            return self.sigma
        return min(self.sigma_by_side, key=lambda kv: abs(math.log(kv[0] / max(side, 1))))[1]

    def predict(self, log_e_pilot: float, sd_log_pilot: float, ratio: float,
                side: int = 0) -> tuple[float, float]:
        """``(mu, s)``: the full-size log error and its standard deviation, for a
        pilot of longest side ``side`` at ``ratio`` (full side over pilot side)."""
        if ratio <= 1.0 + 1e-9:
            return log_e_pilot, sd_log_pilot
        a, b, c = self.coef
        mu = a + b * log_e_pilot + c * math.log(ratio)
        return mu, math.hypot(self.spread(side), b * sd_log_pilot)


@dataclass(frozen=True)
class TransferModel:
    methods: dict             # method -> Transfer
    fitted: str = ""

    def of(self, method: str) -> Transfer:
        return self.methods.get(method, Transfer(UNFITTED, UNFITTED_SIGMA))


def load_transfer(path=None) -> TransferModel:
    """The shipped transfer (``volgi/data/pilot_transfer.toml``) or the file ``path``;
    without a file every method gets the unfitted transfer (:data:`UNFITTED`)."""
    where = f"volgi/data/{TRANSFER_FILE}" if path is None else str(path)
    try:
        text = data_text(TRANSFER_FILE, path)
    except FileNotFoundError:
        if path is not None:
            raise MethodError(f"{where}: no such pilot transfer file") from None
        return TransferModel({}, "none: unfitted")
    try:
        doc = tomllib.loads(text)
        methods = {m: Transfer(tuple(float(x) for x in t["coef"]), float(t["sigma"]),
                               int(t.get("rows", 0)),
                               tuple(sorted((int(k), float(v))
                                            for k, v in t.get("sigma_by_side", {}).items())))
                   for m, t in doc.get("transfer", {}).items()}
        if any(len(t.coef) != 3 for t in methods.values()):
            raise ValueError("coef: expected 3 numbers")
    except (tomllib.TOMLDecodeError, KeyError, TypeError, ValueError) as exc:
        raise MethodError(f"{where}: expected [transfer.METHOD] tables of coef and sigma "
                          f"({exc})") from None
    return TransferModel(methods, str(doc.get("fitted", "")))


def normal_cdf(x: float) -> float:
    return 0.5 * math.erfc(-x / math.sqrt(2.0))


def p_meets(mu: float, s: float, budget: float) -> float:
    """``P(error <= budget)`` for a log-normal error of log mean ``mu`` and spread ``s``."""
    if s <= 0.0:
        return 1.0 if mu <= math.log(budget) else 0.0
    return normal_cdf((math.log(budget) - mu) / s)
