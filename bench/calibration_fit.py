"""Fitting a fast model's coefficients to the path tracer (the core of ``volgi calibrate``).

The loss is the mean over the training scenes of the relative L2 error
``e_s = ||x_s(theta) - r_s|| / ||r_s||`` of the model's image against the
``pathtrace`` reference (:data:`LOSSES`)::

    rel_l2:          loss = mean_s e_s          (the default)
    rel_l2_squared:  loss = mean_s e_s^2

Each scene counts the same whatever its brightness. The squared form lets the
few scenes a model gets several times too bright (forward-peaked media seen
from the lit side, where both models show their indirect light isotropically)
outweigh all others: on the generated training set it dims every model to pay
for them, and the held-out scenes get worse. The mean of ``e_s`` is the figure
the tables report, and it gives every scene's gradient the same weight. The
reference's noise adds ``f_s^2`` (its squared noise floor,
:func:`measure.metrics.noise_rel_l2`) to ``e_s^2`` in expectation: a constant
for the squared form, a small pull towards the better-resolved scenes for the
other.

The model is rendered by the CPU reference on the Torch backend with the
coefficients as tensors (:func:`cpu_reference.slicer.render_half_angle_array`),
so autograd gives the loss's gradient. Every continuous coefficient is
reparametrised into its range ``(lo, hi)`` of :data:`volgi.models.PARAMS`,
``theta = lo + (hi - lo) sigmoid(u)``, and the optimiser (L-BFGS with a
strong-Wolfe line search, or Adam) works on the unconstrained ``u``. Integer
coefficients (the octave count) are held fixed.
"""
from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from cpu_reference.backend import get_backend
from cpu_reference.slicer import render_half_angle_array
from volgi.features import plan_features
from volgi.medium import GridMedium
from volgi.models import PARAMS, PRIORS, model_params
from volgi.render import render
from volgi.scene import Scene
from volgi.transfer_functions import prepare_medium

from measure.metrics import noise_rel_l2, rel_l2
from measure.reference_cache import DEFAULT_CACHE_DIR, reference_image

#: where every fit starts, per model: its registry entry's prior
#: (:class:`volgi.registry.LightModelInfo`), so that the command gives the
#: same fit whatever the shipped defaults are
PRIOR = PRIORS

OPTIMIZERS = ("lbfgs", "adam")
#: per-scene term of the training loss, from the squared relative L2 ``e^2``
LOSSES = {"rel_l2": lambda sq: sq.sqrt(), "rel_l2_squared": lambda sq: sq}


@dataclass
class Target:
    """One scene with its reference: ``reference`` and ``std_error`` ``(H, W, 3)``."""

    group: str
    scene: Scene
    medium: GridMedium
    reference: np.ndarray
    std_error: Optional[np.ndarray]
    info: dict = field(default_factory=dict)

    @property
    def floor(self) -> Optional[float]:
        """The reference's own relative L2 error, ``sqrt(sum se^2) / sqrt(sum ref^2)``."""
        return noise_rel_l2(self.reference, self.std_error)


def load_targets(groups: list[tuple[str, list[Scene]]], spp: int, max_depth: int,
                 backend: str = "warp", cache_dir=DEFAULT_CACHE_DIR,
                 log: Callable[[str], None] = print) -> list[Target]:
    """The ``pathtrace`` reference of every scene, from the cache or rendered
    (:func:`measure.reference_cache.reference_image`; seed from the scene)."""
    out = []
    for group, scenes in groups:
        for sc in scenes:
            medium = prepare_medium(sc)
            t0 = time.perf_counter()
            ref = reference_image(sc, "pathtrace", backend, spp=spp, max_depth=max_depth,
                                  cache_dir=cache_dir, medium=medium)
            if not np.any(ref.image > 0):
                raise ValueError(f"scenes: {sc.name}: the path-traced reference is black; "
                                 "nothing to calibrate against")
            t = Target(group, sc, medium, np.asarray(ref.image, np.float32), ref.std_error,
                       dict(ref.info))
            log(f"  reference {group}/{sc.name}: {ref.info.get('cache')} "
                f"({time.perf_counter() - t0:.1f} s), noise floor {t.floor:.4f}")
            out.append(t)
    return out


def _logit(p: float) -> float:
    p = min(max(p, 1e-4), 1.0 - 1e-4)   # a start on the bound stays inside the range
    return math.log(p / (1.0 - p))


class Coefficients:
    """A model's continuous coefficients as one unconstrained tensor ``u``:
    ``theta_j = lo_j + (hi_j - lo_j) sigmoid(u_j)``; integer ones fixed."""

    def __init__(self, model: str, start: dict, dtype):
        import torch
        self.model = model
        self.infos = [p for p in PARAMS[model] if not p.integer]
        self.fixed = {p.name: int(start[p.name]) for p in PARAMS[model] if p.integer}
        u0 = [_logit((float(start[p.name]) - p.lo) / (p.hi - p.lo)) for p in self.infos]
        self.u = torch.tensor(u0, dtype=dtype, requires_grad=True)

    def tensors(self) -> dict:
        """``{name: 0-d tensor}`` keeping the graph to ``u`` (plus the fixed integers)."""
        s = self.u.sigmoid()
        out = {p.name: p.lo + (p.hi - p.lo) * s[j] for j, p in enumerate(self.infos)}
        return {**out, **self.fixed}

    def values(self) -> dict:
        """``{name: float}``: the coefficients now."""
        s = self.u.detach().sigmoid().tolist()
        out = {p.name: p.lo + (p.hi - p.lo) * s[j] for j, p in enumerate(self.infos)}
        return {**out, **self.fixed}


def scene_loss(B, target: Target, model: str, params: dict):
    """``||x - r||^2 / ||r||^2`` of ``model``'s Torch image against the reference."""
    features = plan_features(target.scene, model, target.medium)
    img, _ = render_half_angle_array(B, target.scene, target.medium, model, features,
                                     params=params)                          # (P, 3)
    ref = B.asarray(target.reference.reshape(-1, 3))
    return ((img - ref) ** 2).sum() / (ref ** 2).sum()


@dataclass
class FitResult:
    """The coefficients of the lowest loss seen and the trace of every evaluation."""

    model: str
    params: dict
    start: dict
    history: list
    iterations: int
    optimizer: str
    seconds: float
    loss: str = "rel_l2"

    @property
    def loss_before(self) -> float:
        return self.history[0]["loss"]

    @property
    def loss_after(self) -> float:
        return min(h["loss"] for h in self.history)


def training_loss(B, coef: Coefficients, targets: list[Target], loss: str = "rel_l2") -> float:
    """The mean of :data:`LOSSES` ``[loss]`` over ``targets``; accumulates its
    gradient in ``coef.u.grad`` one scene at a time (one scene's graph in
    memory at once)."""
    term = LOSSES[loss]
    total = 0.0
    for t in targets:
        loss_t = term(scene_loss(B, t, coef.model, coef.tensors())) / len(targets)
        loss_t.backward()
        total += float(loss_t.detach())
    return total


def fit(model: str, targets: list[Target], start: Optional[dict] = None, iterations: int = 30,
        optimizer: str = "lbfgs", lr: float = 0.1, precision: str = "float32",
        loss: str = "rel_l2", log: Callable[[str], None] = print) -> FitResult:
    """Fit ``model``'s continuous coefficients to ``targets`` from ``start``
    (default :data:`PRIOR`) by ``iterations`` optimiser steps.

    Returns
    -------
    FitResult
        ``params`` are those of the lowest training loss evaluated (a line
        search's trial points included), as floats.
    """
    import torch
    # array_api_compat's asarray(copy=True) of a buffer (the ping-pong copies)
    # warns that the copy now keeps requires_grad: that is what the fit needs
    warnings.filterwarnings("ignore", message="torch.asarray: unspecified requires_grad")
    if optimizer not in OPTIMIZERS:
        raise ValueError(f"optimizer: expected one of {', '.join(OPTIMIZERS)}, got {optimizer!r}")
    if loss not in LOSSES:
        raise ValueError(f"loss: expected one of {', '.join(LOSSES)}, got {loss!r}")
    start = dict(PRIOR[model] if start is None else start)
    B = get_backend("torch", precision)
    coef = Coefficients(model, start, B.dtype)
    history: list[dict] = []
    t0 = time.perf_counter()

    def closure():
        opt.zero_grad()
        value = training_loss(B, coef, targets, loss)
        history.append({"loss": value, "params": coef.values()})
        shown = ", ".join(f"{k} {v:.4g}" for k, v in coef.values().items())
        log(f"  {model} eval {len(history):3d}: loss {value:.5f}  ({shown})")
        return torch.tensor(value, dtype=coef.u.dtype)

    if optimizer == "lbfgs":
        opt = torch.optim.LBFGS([coef.u], lr=1.0, max_iter=iterations, history_size=10,
                                line_search_fn="strong_wolfe", tolerance_grad=1e-7,
                                tolerance_change=1e-9)
        opt.step(closure)
    else:
        opt = torch.optim.Adam([coef.u], lr=lr)
        for _ in range(iterations):
            opt.step(closure)
    best = min(history, key=lambda h: h["loss"])
    return FitResult(model, dict(best["params"]), start, history, iterations, optimizer,
                     time.perf_counter() - t0, loss)


def evaluate(model: str, targets: list[Target], params: Optional[dict]) -> list[float]:
    """Relative L2 of ``model`` (NumPy backend, float32, as the bench renders
    it) with coefficients ``params`` (None: the shipped defaults, or none for
    a method without coefficients) against each target's reference."""
    if model in PARAMS:
        model_params(model, params)   # range-checked here, before any render
    kw = {} if params is None else {"params": params}
    out = []
    for t in targets:
        img = render(t.scene, model, "numpy", medium=t.medium, **kw).image
        out.append(rel_l2(t.reference, img))
    return out
