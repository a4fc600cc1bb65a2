"""Phase functions: evaluation (array API) and sampling (NumPy).

Every phase function here is normalised to integrate to 1 over the sphere
(unit 1/sr, as pbrt and Mitsuba; ``docs/ALGORITHM.md`` section 5). The argument
is ``mu = cos_theta = dot(w_l, -d_v)``: the cosine between the direction the
light travels before and after scattering, so ``g > 0`` scatters forward.

Evaluation is written against the array API (``array_api_compat``): the same
call runs on NumPy arrays and Torch tensors, float32 and float64, and returns
the dtype it was given. :data:`PHASE_FUNCTIONS` is the one registry the CLI,
the bench and the tests read.

Sampling (:func:`phase_sample`) is NumPy only; it draws ``mu`` exactly from
each density (inverse CDF, lobe selection or rejection) and is what the Warp
samplers in :mod:`gpu_warp.phase` are tested against.

Stable forms
------------
Henyey-Greenstein's denominator ``d = 1 + g^2 - 2 g mu`` cancels when
``|g| -> 1`` and ``mu -> +-1`` (at g = 0.9999, mu = 1 the naive float32 form is
0 and the phase function inf). It is evaluated as
``d = (1 - g)^2 + 2 g (1 - mu)`` (``1 - mu`` and ``1 - g`` are exact in floating
point for ``mu, g`` in [0.5, 1] by Sterbenz' lemma); for ``g < 0`` the mirror
form ``(1 + g)^2 - 2 g (1 + mu)`` is used. The numerator ``1 - g^2`` is
``(1 - g)(1 + g)``.

Schlick's ``k = 1.55 g - 0.55 g^3`` (Blasi et al. 1993) exceeds 1 for
``0.938 < |g| < 1``, where the formula stops being a density (negative,
singular inside [-1, 1]); ``k`` is clamped to ``|k| <= SCHLICK_K_MAX``.
"""
from __future__ import annotations

import math
from typing import Callable

import numpy as np
from array_api_compat import array_namespace

from volgi.scene import PhaseSpec

INV_4PI = 1.0 / (4.0 * math.pi)
SCHLICK_K_MAX = 1.0 - 2.0 ** -13   # exact in float32, so both backends clamp alike


def _g(spec: PhaseSpec) -> float:
    # a 0-d Torch tensor (the octave model's g c^k in a calibration) passes
    # through, so the phase value keeps its autograd graph
    g = spec.g
    value = float(g.detach()) if hasattr(g, "detach") else float(g)
    if not -1.0 < value < 1.0:
        raise ValueError(f"phase.g: expected -1 < g < 1 for {spec.type}, got {value}")
    return g if hasattr(g, "detach") else value


def cosine_terms(w_l, d):
    """``mu = dot(w_l, -d)`` with ``1 - mu`` and ``1 + mu`` formed without
    cancellation.

    Rounding ``mu`` first and subtracting it from 1 loses every digit of a
    near-forward (or near-backward) angle: at ``1 - mu = 1e-9`` a float32 ``mu``
    is exactly 1 and a forward-peaked lobe is evaluated at the wrong angle.
    For unit vectors ``1 - mu = |w_l + d|^2 / 2`` and ``1 + mu = |w_l - d|^2 / 2``
    are sums of squares, accurate to the last digit.

    Parameters
    ----------
    w_l : array, (..., 3)
        Unit direction the light travels.
    d : array, (..., 3)
        Unit view-ray directions (from the eye into the scene).

    Returns
    -------
    mu, one_minus_mu, one_plus_mu : arrays, (...)
    """
    xp = array_namespace(w_l, d)
    s, t = w_l + d, w_l - d
    one_minus_mu = 0.5 * xp.sum(s * s, axis=-1)
    one_plus_mu = 0.5 * xp.sum(t * t, axis=-1)
    mu = xp.clip(0.5 * (one_plus_mu - one_minus_mu), -1.0, 1.0)
    return mu, one_minus_mu, one_plus_mu


def _one_minus(mu, one_minus_mu):
    return 1.0 - mu if one_minus_mu is None else one_minus_mu


def _one_plus(mu, one_plus_mu):
    return 1.0 + mu if one_plus_mu is None else one_plus_mu


def hg_denominator(xp, g: float, mu, one_minus_mu=None, one_plus_mu=None):
    """``1 + g^2 - 2 g mu`` without cancellation (see the module notes); pass
    ``one_minus_mu``/``one_plus_mu`` from :func:`cosine_terms` where the angle
    comes from two directions."""
    if g >= 0.0:
        return (1.0 - g) ** 2 + (2.0 * g) * _one_minus(mu, one_minus_mu)
    return (1.0 + g) ** 2 - (2.0 * g) * _one_plus(mu, one_plus_mu)


def schlick_k(g: float) -> float:
    """Schlick's ``k = 1.55 g - 0.55 g^3``, clamped to ``|k| <= SCHLICK_K_MAX``."""
    k = 1.55 * g - 0.55 * g ** 3
    return max(-SCHLICK_K_MAX, min(SCHLICK_K_MAX, k))


# --- evaluation: p(mu) in 1/sr ------------------------------------------------
# Every evaluator takes ``mu`` and, optionally, ``one_minus_mu`` and
# ``one_plus_mu`` formed exactly (:func:`cosine_terms`); without them they are
# ``1 - mu`` and ``1 + mu``.

def isotropic_eval(mu, **_):
    """``1 / (4 pi)``."""
    xp = array_namespace(mu)
    return xp.zeros_like(mu) + INV_4PI


def hg_eval(mu, g: float = 0.0, one_minus_mu=None, one_plus_mu=None):
    """Henyey-Greenstein ``(1 - g^2) / (4 pi d^(3/2))``, stable for ``|g| -> 1``."""
    xp = array_namespace(mu)
    d = hg_denominator(xp, g, mu, one_minus_mu, one_plus_mu)
    return ((1.0 - g) * (1.0 + g) * INV_4PI) / (d * xp.sqrt(d))


def schlick_eval(mu, g: float = 0.0, one_minus_mu=None, one_plus_mu=None):
    """Schlick ``(1 - k^2) / (4 pi (1 - k mu)^2)``, ``k = 1.55 g - 0.55 g^3``."""
    k = schlick_k(g)
    if k >= 0.0:
        den = (1.0 - k) + k * _one_minus(mu, one_minus_mu)   # 1 - k mu without cancellation
    else:
        den = (1.0 + k) - k * _one_plus(mu, one_plus_mu)
    return ((1.0 - k) * (1.0 + k) * INV_4PI) / (den * den)


def cornette_shanks_eval(mu, g: float = 0.0, one_minus_mu=None, one_plus_mu=None):
    """Cornette-Shanks ``3 (1 - g^2)(1 + mu^2) / (8 pi (2 + g^2) d^(3/2))``."""
    c = 1.5 * (1.0 + mu * mu) / (2.0 + g * g)
    return c * hg_eval(mu, g, one_minus_mu, one_plus_mu)


def mie_hazy_eval(mu, one_minus_mu=None, one_plus_mu=None, **_):
    """Nishita's hazy Mie approximation ``(0.5 + 4.5 ((1 + mu)/2)^8) / (4 pi)``."""
    x = 0.5 * _one_plus(mu, one_plus_mu)
    x2 = x * x
    x4 = x2 * x2
    return (0.5 + 4.5 * (x4 * x4)) * INV_4PI


def mie_murky_eval(mu, one_minus_mu=None, one_plus_mu=None, **_):
    """Nishita's murky Mie approximation ``(0.5 + 16.5 ((1 + mu)/2)^32) / (4 pi)``."""
    x = 0.5 * _one_plus(mu, one_plus_mu)
    for _ in range(5):                         # x^32 by five squarings
        x = x * x
    return (0.5 + 16.5 * x) * INV_4PI


#: name -> (eval function of ``mu`` and keyword parameters, parameter names).
#: ``mix`` is handled by :func:`phase_eval` from its two lobes.
PHASE_FUNCTIONS: dict[str, tuple[Callable, tuple[str, ...]]] = {
    "isotropic": (isotropic_eval, ()),
    "hg": (hg_eval, ("g",)),
    "schlick": (schlick_eval, ("g",)),
    "cornette_shanks": (cornette_shanks_eval, ("g",)),
    "mie_hazy": (mie_hazy_eval, ()),
    "mie_murky": (mie_murky_eval, ()),
    "mix": (None, ("weight", "a", "b")),
}


def phase_eval(spec: PhaseSpec, mu, one_minus_mu=None, one_plus_mu=None):
    """Evaluate the phase function ``spec`` at ``mu = cos_theta`` (1/sr).

    Parameters
    ----------
    spec : PhaseSpec
        Type and parameters (``mix``: ``weight * a + (1 - weight) * b``).
    mu : array (NumPy, Torch, any array-API namespace)
        ``dot(w_l, -d_v)`` in [-1, 1]; float32 or float64.
    one_minus_mu, one_plus_mu : array, optional
        ``1 - mu`` and ``1 + mu`` formed without cancellation
        (:func:`cosine_terms`); by default computed from ``mu``.

    Returns
    -------
    array
        Same namespace, dtype and shape as ``mu``.
    """
    if spec.type == "mix":
        if spec.a is None or spec.b is None:
            raise ValueError("phase.mix: needs both lobes a and b")
        w = float(spec.weight)
        return (w * phase_eval(spec.a, mu, one_minus_mu, one_plus_mu)
                + (1.0 - w) * phase_eval(spec.b, mu, one_minus_mu, one_plus_mu))
    if spec.type not in PHASE_FUNCTIONS:
        raise ValueError(f"phase.type: expected one of {', '.join(PHASE_FUNCTIONS)}, "
                         f"got {spec.type!r}")
    fn, params = PHASE_FUNCTIONS[spec.type]
    kwargs = {"g": _g(spec)} if "g" in params else {}
    return fn(mu, one_minus_mu=one_minus_mu, one_plus_mu=one_plus_mu, **kwargs)


def phase_eval_directions(spec: PhaseSpec, w_l, d):
    """``p`` for light travelling along ``w_l`` scattered towards ``-d``
    (``d``: ``(..., 3)`` view directions), with the angle formed exactly by
    :func:`cosine_terms` so forward-peaked lobes stay right near ``mu = +-1``."""
    return phase_eval(spec, *cosine_terms(w_l, d))


def phase_mean_cosine(spec: PhaseSpec) -> float:
    """``<mu> = 2 pi int mu p(mu) dmu``: closed forms for isotropic (0), HG
    (``g``), Cornette-Shanks (``3 g (4 + g^2) / (5 (2 + g^2))``) and mixtures of
    those, else the trapezoid rule on a grid dense near ``mu = +-1`` (down to
    ``1e-14`` from the ends), so lobes as narrow as ``(1 - g)^2`` are resolved."""
    closed = spec.mean_cosine_closed_form
    if closed is not None:
        return closed
    if spec.type == "mix":
        w = float(spec.weight)
        return w * phase_mean_cosine(spec.a) + (1.0 - w) * phase_mean_cosine(spec.b)
    ends = np.geomspace(1e-14, 1.0, 4000)
    mu = np.unique(np.concatenate([-1.0 + ends, np.linspace(-1.0, 1.0, 20001), 1.0 - ends]))
    omm, opm = 1.0 - mu, 1.0 + mu
    omm[-1], opm[0] = 0.0, 0.0
    f = mu * phase_eval(spec, mu, omm, opm)
    m = float(2.0 * math.pi * np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(mu)))
    return max(-1.0, min(1.0, m))


# --- sampling (NumPy): mu drawn exactly from p ----------------------------------

def hg_sample_mu(g: float, u):
    """Inverse CDF of Henyey-Greenstein: ``mu`` for uniform ``u`` in [0, 1).

    The textbook form ``mu = (1 + g^2 - ((1 - g^2) / s)^2) / (2 g)``,
    ``s = 1 - g + 2 g u``, divides by ``g`` and cancels for ``|g| -> 1``; this
    evaluates the equivalent ``1 - mu = 2 (1 - g)^2 (1 - u)(1 + g u) / s^2``.
    ``u = 0`` gives ``mu = -1``, ``u = 1`` gives ``mu = 1``.

    Notes
    -----
    ``1 - mu = ((1 - g^2)^2 / s^2 - (1 - g)^2) / (2 g)
    = (1 - g)^2 ((1 + g)^2 - s^2) / (2 g s^2)`` and
    ``(1 + g)^2 - s^2 = (1 + g - s)(1 + g + s) = 2 g (1 - u)(2 + 2 g u)``, so
    ``1 - mu = 2 (1 - g)^2 (1 - u)(1 + g u) / s^2``: no division by g, no
    cancellation. ``g = 0`` gives ``mu = 2 u - 1``.
    """
    u = np.asarray(u, dtype=np.float64)
    s = 1.0 - g + 2.0 * g * u
    one_minus_mu = 2.0 * (1.0 - g) ** 2 * (1.0 - u) * (1.0 + g * u) / (s * s)
    return np.clip(1.0 - one_minus_mu, -1.0, 1.0)


def schlick_sample_mu(g: float, u):
    """Inverse CDF of Schlick, ``mu = (2 u + k - 1) / (2 k u - k + 1)``, evaluated
    as ``1 - mu = 2 (1 - k)(1 - u) / (2 k u + 1 - k)`` (no cancellation)."""
    k = schlick_k(g)
    u = np.asarray(u, dtype=np.float64)
    return np.clip(1.0 - 2.0 * (1.0 - k) * (1.0 - u) / (2.0 * k * u + 1.0 - k), -1.0, 1.0)


def _mie_sample_mu(power: int, rng: np.random.Generator, n: int):
    # p = 0.5 * isotropic + 0.5 * lobe, lobe density of x = (1 + mu)/2 is
    # (power + 1) x^power, inverse CDF x = u^(1 / (power + 1)).
    u = rng.random(n)
    lobe = rng.random(n) < 0.5
    x = np.where(lobe, u ** (1.0 / (power + 1)), u)
    return 2.0 * x - 1.0


def phase_sample(spec: PhaseSpec, rng: np.random.Generator, n: int) -> np.ndarray:
    """Draw ``n`` values of ``mu`` distributed with density ``2 pi p(mu)``.

    HG and Schlick by their inverse CDFs, Mie hazy/murky as the isotropic +
    power-lobe mixtures they are (each lobe by its inverse CDF),
    Cornette-Shanks by rejection against HG (``CS <= 3/(2 + g^2) * HG``,
    acceptance ``(1 + mu^2)/2`` >= 1/2), mixtures by lobe selection.

    Returns
    -------
    ndarray
        ``(n,)`` float64 in [-1, 1].
    """
    t = spec.type
    if t == "isotropic":
        return 2.0 * rng.random(n) - 1.0
    if t == "hg":
        return hg_sample_mu(_g(spec), rng.random(n))
    if t == "schlick":
        return schlick_sample_mu(_g(spec), rng.random(n))
    if t == "mie_hazy":
        return _mie_sample_mu(8, rng, n)
    if t == "mie_murky":
        return _mie_sample_mu(32, rng, n)
    if t == "cornette_shanks":
        g = _g(spec)
        out = np.empty(n)
        filled = 0
        while filled < n:
            m = max(2 * (n - filled), 64)
            mu = hg_sample_mu(g, rng.random(m))
            mu = mu[rng.random(m) < 0.5 * (1.0 + mu * mu)]
            take = min(mu.size, n - filled)
            out[filled:filled + take] = mu[:take]
            filled += take
        return out
    if t == "mix":
        pick_a = rng.random(n) < float(spec.weight)
        out = np.empty(n)
        out[pick_a] = phase_sample(spec.a, rng, int(pick_a.sum()))
        out[~pick_a] = phase_sample(spec.b, rng, int((~pick_a).sum()))
        return out
    raise ValueError(f"phase.type: expected one of {', '.join(PHASE_FUNCTIONS)}, got {t!r}")


def phase_sample_direction(spec: PhaseSpec, w_in: np.ndarray, rng: np.random.Generator,
                           n: int) -> np.ndarray:
    """Scattered directions ``(n, 3)`` (x, y, z) about the unit travel direction
    ``w_in``: ``dot(w_in, w_out) = mu`` drawn by :func:`phase_sample`, azimuth
    uniform."""
    mu = phase_sample(spec, rng, n)
    phi = 2.0 * math.pi * rng.random(n)
    w = np.asarray(w_in, dtype=np.float64) / np.linalg.norm(w_in)
    a = np.array([1.0, 0.0, 0.0]) if abs(w[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t1 = np.cross(w, a)
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(w, t1)
    sin_t = np.sqrt(np.maximum(0.0, 1.0 - mu * mu))
    return (mu[:, None] * w + (sin_t * np.cos(phi))[:, None] * t1
            + (sin_t * np.sin(phi))[:, None] * t2)
