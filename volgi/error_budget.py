"""Render to an error budget: predict each method's error and time on a scene
before rendering, and pick the cheapest plan that is accurate enough.

A *plan* is a method, its settings (slices or samples per pixel) and a backend.
For every plan :func:`predict` gives

- the relative L2 error against the converged path tracer, from a log-linear
  model per method on the cheap scene statistics of :mod:`volgi.scene_stats`
  (``log err = coef . features``), with an interval from the model's residual
  spread on its training scenes;
- the frame time on a device class (``cpu`` or ``cuda``), from a linear model per
  method and backend in work counts (pixels x slices, light texels x slices, paths x
  expected collisions), non-negative coefficients fitted to measured renders.

The coefficients ship in ``volgi/data/error_model.toml``, written by ``python -m
bench.planner`` from measured bench rows (the calibration training scenes;
the held-out scenes are never fitted on). This module only reads them: it is
part of the leaf core and imports no backend.

:func:`choose` ranks the plans: those whose *upper* error bound (:data:`Z_UPPER`)
meets the budget first, cheapest first; then the rest by predicted
error, so that an impossible budget still names the closest plan.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, replace
from typing import Optional

import numpy as np

from .data_files import data_text
from .errors import MethodError
from .registry import BACKENDS, METHODS
from .scene_stats import SceneStats

#: the settings each kind of method is planned over
SLICES = (32, 64, 128, 256)
#: factor-2 steps, so that a plan one step more careful than the oracle costs
#: about 2x, not 4x; the path tracer up to 8192 (a 0.02 budget on the head and
#: the front-lit sphere needs 4096 at a stated 0.7, 8192 at 0.99)
SPP = {"ground_truth": (4, 8, 16, 32, 64, 128, 256, 512, 1024, 2048, 4096, 8192),
       "denoised": (1, 2, 4, 8, 16, 32, 64, 128, 256)}
#: the upper error bound a plan must meet: predicted log error + Z_UPPER sigma
#: (sigma from leave-one-scene-out residuals), about a one-sided 70% bound.
#: Chosen on the training scenes (``python -m bench.planner``'s rows; the sweep in
#: its report): 0.5 and 0.84 met the most budgets there (67 of 81 feasible
#: pairs, against 65 at 1.28, which declines too many) and 0.5 cost less
Z_UPPER = 0.5
#: the interval printed beside a prediction (central 80%; 88% of the held-out
#: measured errors fall inside it)
Z_INTERVAL = 1.2816
DEVICE_CLASSES = ("cpu", "cuda")
MODEL_FILE = "error_model.toml"

#: error-model features per predictor family (``slicer`` or ``pathtrace``)
ERROR_FEATURES = {
    "slicer": ("one", "log_slices", "log_tau_light", "log_tau_view", "log_absorb", "g",
               "log_tau_scatter", "coverage", "cos_view_light", "log_ms_fraction"),
    "pathtrace": ("one", "log_spp", "log_tau_light", "log_tau_view", "log_absorb", "g",
                  "log_tau_scatter", "coverage", "log_path_noise", "log_ms_fraction"),
}
#: what each feature is, for the "why" column
FEATURE_WORDS = {
    "log_slices": "slice count", "log_spp": "samples per pixel",
    "log_tau_light": "optical thickness towards the light",
    "log_tau_view": "optical thickness along the view",
    "log_absorb": "absorption (1 - albedo)", "g": "mean cosine g",
    "log_tau_scatter": "scattering thickness albedo (1 - g) tau",
    "coverage": "image coverage", "cos_view_light": "light direction against the view",
    "log_ms_fraction": "multiply scattered share (pilot)",
    "log_path_noise": "path-tracing noise (pilot)",
}
#: time-model work columns per predictor family (millions of units)
TIME_COLUMNS = {
    "slicer": ("one", "pixel_slices", "light_slices", "blur_slices"),
    "pathtrace": ("one", "paths", "path_events", "pixels"),
}


@dataclass(frozen=True)
class Plan:
    """A method, its settings and the backend that runs it."""

    method: str
    backend: str
    settings: tuple          # ((key, value), ...) scene [render] keys

    @property
    def label(self) -> str:
        s = " ".join(f"{k}={v}" for k, v in self.settings)
        return f"{self.method} {s} on {self.backend}".replace("  ", " ")

    def scene_changes(self) -> dict:
        return dict(self.settings)


@dataclass(frozen=True)
class Prediction:
    plan: Plan
    error: float             # predicted relative L2 against the path tracer
    error_lo: float
    error_hi: float
    error_upper: float       # the bound the budget is checked against
    ms: float                # predicted frame time
    why: str                 # the statistic that moves this prediction most
    meets: bool = False


def family(method: str) -> str:
    return "pathtrace" if METHODS[method].full_transport else "slicer"


def planned_methods() -> tuple[str, ...]:
    """Every method the planner may choose: all of the registry's methods that
    take a slice count or samples per pixel."""
    return tuple(n for n, m in METHODS.items()
                 if "slices" in m.sweep or "spp" in m.sweep)


def settings_grid(method: str) -> list[tuple]:
    info = METHODS[method]
    if "spp" in info.sweep:
        return [(("spp", s),) for s in SPP[info.kind]]
    return [(("slices", s),) for s in SLICES]


def error_features(stats: SceneStats, method: str, settings: tuple) -> np.ndarray:
    """The error model's feature vector of a (scene, method, settings)."""
    s = dict(settings)
    val = {
        "one": 1.0,
        "log_slices": math.log(s.get("slices", 1)),
        "log_spp": math.log(s.get("spp", 1)),
        "log_tau_light": math.log(stats.tau_light[1] + 0.01),
        "log_tau_view": math.log(stats.tau_view[1] + 0.01),
        "log_absorb": math.log(max(1.0 - stats.albedo, 0.0) + 1e-3),
        "g": stats.g,
        "log_tau_scatter": math.log(stats.tau_scatter + 0.01),
        "coverage": stats.coverage,
        "cos_view_light": stats.cos_view_light,
        "log_ms_fraction": math.log(stats.ms_fraction + 0.01),
        "log_path_noise": math.log(stats.path_noise + 0.01),
    }
    return np.array([val[f] for f in ERROR_FEATURES[family(method)]])


def expected_events(stats: SceneStats) -> float:
    """Collisions a path makes, roughly: the view's optical thickness plus a
    diffusion-like square of the scattering thickness (bounded as Russian
    roulette and the depth limit bound it)."""
    return min(stats.tau_view[1] + stats.tau_scatter ** 2, 1e3)


def time_columns(stats: SceneStats, method: str, settings: tuple, width: int, height: int,
                 light_buffer: int, taps: int) -> np.ndarray:
    """The time model's work counts (millions) of a plan on a scene of this size."""
    s = dict(settings)
    px = width * height
    info = METHODS[method]
    if family(method) == "pathtrace":
        paths = px * s["spp"] * max(stats.coverage, 1e-3)
        denoise = px if info.kind == "denoised" else 0.0
        return np.array([1.0, paths, paths * expected_events(stats), denoise]) / 1e6
    n = s["slices"]
    light = light_buffer ** 2 * n if info.light_pass else 0.0
    blur = light_buffer ** 2 * n * taps if info.indirect else 0.0
    return np.array([1.0, px * n, light, blur]) / 1e6


@dataclass(frozen=True)
class ErrorModel:
    coef: np.ndarray
    sigma: float             # residual standard deviation of log error
    mean: np.ndarray         # feature means over the training rows (for "why")
    lo: np.ndarray           # the training rows' feature range: predictions hold
    hi: np.ndarray           # features inside it rather than extrapolate
    rows: int


@dataclass(frozen=True)
class Model:
    """The shipped coefficients: error models per method, time models per
    (device class, backend, method), and how they were made."""

    error: dict              # method -> ErrorModel
    time: dict               # (device, backend, method) -> coefficient array (seconds)
    time_rel_error: dict     # (device, backend, method) -> median relative time error
    fitted: str


def _parse(doc: dict) -> Model:
    err = {m: ErrorModel(np.array(t["coef"], float), float(t["sigma"]),
                         np.array(t["mean"], float), np.array(t["lo"], float),
                         np.array(t["hi"], float), int(t["rows"]))
           for m, t in doc.get("error", {}).items() if m in METHODS}
    tim, rel = {}, {}
    for dev, backends in doc.get("time", {}).items():
        for backend, methods in backends.items():
            for m, t in methods.items():
                if m in METHODS:
                    tim[(dev, backend, m)] = np.array(t["coef"], float)
                    rel[(dev, backend, m)] = float(t.get("median_rel_error", float("nan")))
    return Model(err, tim, rel, str(doc.get("fitted", "")))


def load_model(path=None) -> Model:
    """The shipped model (``volgi/data/error_model.toml``) or the file ``path``."""
    where = f"volgi/data/{MODEL_FILE}" if path is None else str(path)
    try:
        return _parse(tomllib.loads(data_text(MODEL_FILE, path)))
    except FileNotFoundError:
        raise MethodError(f"{where}: no such error model; make one with "
                          "`python -m bench.planner`") from None
    except (tomllib.TOMLDecodeError, KeyError, TypeError, ValueError) as exc:
        raise MethodError(f"{where}: expected error and time tables of coefficients "
                          f"({exc})") from None


def device_backends(model: Model, device: str, backend: Optional[str] = None) -> list[str]:
    """The backends of a device class that have a measured time model."""
    if device not in DEVICE_CLASSES:
        raise MethodError(f"--device: expected one of {', '.join(DEVICE_CLASSES)}, got {device!r}")
    found = sorted({b for (d, b, _) in model.time if d == device})
    if backend is not None:
        if backend not in BACKENDS:
            raise MethodError(f"--backend: expected one of {', '.join(BACKENDS)}, got {backend!r}")
        if backend not in found:
            raise MethodError(f"--backend: no frame times were measured for {backend} on "
                              f"{device} (measured: {', '.join(found) or 'none'})")
        return [backend]
    return found


def _why(em: ErrorModel, x: np.ndarray, method: str) -> str:
    """The feature whose term moves this prediction furthest from the method's
    average, with the direction it moves it."""
    names = ERROR_FEATURES[family(method)]
    terms = em.coef * (x - em.mean)
    k = int(np.argmax(np.abs(terms[1:]))) + 1
    word = "raises" if terms[k] > 0 else "lowers"
    return f"{FEATURE_WORDS[names[k]]} {word} it x{math.exp(abs(terms[k])):.2g}"


def predict_plan(model: Model, stats: SceneStats, plan: Plan, size: tuple,
                 device: str, z_upper: float = Z_UPPER) -> Optional[Prediction]:
    """The prediction of one plan; None where no model covers it."""
    em = model.error.get(plan.method)
    tc = model.time.get((device, plan.backend, plan.method))
    if em is None or tc is None:
        return None
    x = np.clip(error_features(stats, plan.method, plan.settings), em.lo, em.hi)
    mu = float(em.coef @ x)
    width, height, light_buffer, taps = size
    cols = time_columns(stats, plan.method, plan.settings, width, height, light_buffer, taps)
    ms = 1e3 * float(tc @ cols)
    return Prediction(plan, math.exp(mu), math.exp(mu - Z_INTERVAL * em.sigma),
                      math.exp(mu + Z_INTERVAL * em.sigma), math.exp(mu + z_upper * em.sigma),
                      ms, _why(em, x, plan.method))


def plans(model: Model, device: str, backend: Optional[str] = None,
          methods: Optional[tuple] = None) -> list[Plan]:
    """Every (method, settings, backend) the model can predict on ``device``."""
    out = []
    for b in device_backends(model, device, backend):
        for m in methods or planned_methods():
            if b in METHODS[m].backends and (device, b, m) in model.time:
                out += [Plan(m, b, s) for s in settings_grid(m)]
    return out


def choose(model: Model, stats: SceneStats, size: tuple, max_error: float, device: str = "cpu",
           backend: Optional[str] = None, max_ms: Optional[float] = None,
           z_upper: float = Z_UPPER) -> list[Prediction]:
    """Every plan's prediction, ranked: those meeting the budget (upper error
    bound <= ``max_error`` and, when given, time <= ``max_ms``) cheapest first,
    then the others by predicted error."""
    if not (max_error > 0 and math.isfinite(max_error)):
        raise MethodError(f"--max-error: expected a positive relative L2 error, got {max_error!r}")
    if max_ms is not None and not (max_ms > 0 and math.isfinite(max_ms)):
        raise MethodError(f"--max-ms: expected a positive time in milliseconds, got {max_ms!r}")
    preds = [p for p in (predict_plan(model, stats, pl, size, device, z_upper)
                         for pl in plans(model, device, backend)) if p is not None]
    if not preds:
        raise MethodError(f"--device: the error model has no plans for {device}"
                          + (f" on {backend}" if backend else ""))
    marked = [replace(p, meets=p.error_upper <= max_error and (max_ms is None or p.ms <= max_ms))
              for p in preds]
    good = sorted((p for p in marked if p.meets), key=lambda p: p.ms)
    rest = sorted((p for p in marked if not p.meets), key=lambda p: (p.error_upper, p.ms))
    return good + rest
