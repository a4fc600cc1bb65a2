"""Phase functions as Warp functions: evaluation and sampling.

Mirrors :mod:`cpu_reference.phase` (same formulas, same stable forms, same
normalisation to 1 over the sphere, ``mu = cos_theta = dot(w_l, -d_v)``).

Design
------
Warp functions cannot take a Python dataclass, so a :class:`volgi.scene.PhaseSpec`
is flattened by :func:`phase_params` into a small :class:`PhaseParams` struct
passed as a kernel argument: at most two lobes ``(type_a, shape_a)``,
``(type_b, shape_b)`` and the weight of lobe a (a plain phase function is lobe a
with weight 1). Type ids are :data:`PHASE_IDS`. The lobe type is a runtime
switch, uniform over all threads of a launch (no divergence on a GPU), so one
compiled kernel serves every phase function and the tests compile once. What
*is* specialised at build time (``wp.static`` in the renderers' kernel
factories) is whether a phase function is evaluated at all: isotropic media use
the constant ``1 / (4 pi)``.

Sampling functions take and return the RNG state (``wp.randf`` advances a
state passed by value, so a ``@wp.func`` hands it back): HG and Schlick by
their inverse CDFs, Mie hazy/murky as the isotropic + power-lobe mixtures they
are, Cornette-Shanks by rejection against HG (acceptance ``(1 + mu^2)/2``,
at least 1/2), mixtures by lobe selection.

Warp ``vec3`` here is world ``(x, y, z)``.
"""
from __future__ import annotations

import math

import numpy as np

from volgi.scene import PhaseSpec

from .device import init_warp

wp = init_warp()

PHASE_IDS = {"isotropic": 0, "hg": 1, "schlick": 2, "cornette_shanks": 3,
             "mie_hazy": 4, "mie_murky": 5}

INV_4PI = wp.constant(1.0 / (4.0 * math.pi))
TWO_PI = wp.constant(2.0 * math.pi)


@wp.struct
class PhaseParams:
    """Up to two lobes: ``weight * lobe_a + (1 - weight) * lobe_b``.

    A lobe's shape parameter ``c`` (``g`` for HG and Cornette-Shanks, Schlick's
    ``k``) travels as ``(c, 1 - c, 1 + c)``, all three formed in float64 on the
    host: at ``g = 0.9999`` a float32 ``g`` already carries a 6e-4 relative
    error in ``1 - g``, which the lobe's peak height goes with squared.
    """

    type_a: int
    shape_a: wp.vec3
    type_b: int
    shape_b: wp.vec3
    weight: float
    g_a: wp.float64     # the lobes' g, for a lobe rescaled on the device (lobe_shape64)
    g_b: wp.float64


SCHLICK_K_MAX = 1.0 - 2.0 ** -13
SCHLICK_K_MAX64 = wp.constant(wp.float64(SCHLICK_K_MAX))


def schlick_k(g: float) -> float:
    """Schlick's ``k = 1.55 g - 0.55 g^3``, clamped to ``|k| <= SCHLICK_K_MAX``
    (float64, on the host; mirrors :func:`cpu_reference.phase.schlick_k`)."""
    k = 1.55 * g - 0.55 * g ** 3
    return max(-SCHLICK_K_MAX, min(SCHLICK_K_MAX, k))


def lobe_shape(spec: PhaseSpec):
    """``(c, 1 - c, 1 + c)`` of one lobe, in float64, as a Warp ``vec3``."""
    c = schlick_k(float(spec.g)) if spec.type == "schlick" else float(spec.g)
    return wp.vec3(c, 1.0 - c, 1.0 + c)


def phase_params(spec: PhaseSpec) -> PhaseParams:
    """Flatten ``spec`` into a :class:`PhaseParams` (mixtures of two plain lobes)."""
    p = PhaseParams()
    if spec.type == "mix":
        if spec.a is None or spec.b is None:
            raise ValueError("phase.mix: needs both lobes a and b")
        if spec.a.type == "mix" or spec.b.type == "mix":
            raise NotImplementedError("phase.mix: the Warp backend takes two plain lobes")
        a, b, w = spec.a, spec.b, float(spec.weight)
    else:
        a, b, w = spec, spec, 1.0
    for lobe in (a, b):
        if lobe.type not in PHASE_IDS:
            raise ValueError(f"phase.type: expected one of {', '.join(PHASE_IDS)}, "
                             f"got {lobe.type!r}")
        if not -1.0 < float(lobe.g) < 1.0:
            raise ValueError(f"phase.g: expected -1 < g < 1, got {lobe.g}")
    p.type_a, p.shape_a = PHASE_IDS[a.type], lobe_shape(a)
    p.type_b, p.shape_b = PHASE_IDS[b.type], lobe_shape(b)
    p.weight = w
    p.g_a, p.g_b = float(a.g), float(b.g)
    return p


@wp.func
def lobe_shape64(type_id: int, g: wp.float64):
    """:func:`lobe_shape` on the device: ``(c, 1 - c, 1 + c)`` of a lobe of type
    ``type_id`` with parameter ``g``, formed in float64 as the host forms it
    (for lobes rescaled in a kernel: the octaves' ``g c^k``)."""
    c = g
    if type_id == 2:      # Schlick's k
        c = wp.float64(1.55) * g - wp.float64(0.55) * (g * g * g)
        c = wp.clamp(c, -SCHLICK_K_MAX64, SCHLICK_K_MAX64)
    return wp.vec3(float(c), float(wp.float64(1.0) - c), float(wp.float64(1.0) + c))


# --- evaluation ---------------------------------------------------------------

@wp.func
def cosine_terms(w_l: wp.vec3, d: wp.vec3):
    """``(mu, 1 - mu, 1 + mu)`` for ``mu = dot(w_l, -d)``, the last two as
    ``|w_l + d|^2 / 2`` and ``|w_l - d|^2 / 2`` (no cancellation; see
    :func:`cpu_reference.phase.cosine_terms`)."""
    s = w_l + d
    t = w_l - d
    one_minus_mu = 0.5 * wp.dot(s, s)
    one_plus_mu = 0.5 * wp.dot(t, t)
    mu = wp.clamp(0.5 * (one_plus_mu - one_minus_mu), -1.0, 1.0)
    return mu, one_minus_mu, one_plus_mu


@wp.func
def hg_denominator(c: wp.vec3, one_minus_mu: float, one_plus_mu: float):
    """``1 + g^2 - 2 g mu`` without cancellation for ``|g| -> 1``; ``c`` is
    ``(g, 1 - g, 1 + g)``."""
    if c[0] >= 0.0:
        return c[1] * c[1] + 2.0 * c[0] * one_minus_mu
    return c[2] * c[2] - 2.0 * c[0] * one_plus_mu


@wp.func
def hg_eval(c: wp.vec3, one_minus_mu: float, one_plus_mu: float):
    d = hg_denominator(c, one_minus_mu, one_plus_mu)
    return c[1] * c[2] * INV_4PI / (d * wp.sqrt(d))


@wp.func
def schlick_eval(k: wp.vec3, one_minus_mu: float, one_plus_mu: float):
    """``k`` is ``(k, 1 - k, 1 + k)`` (:func:`schlick_k`)."""
    den = float(0.0)
    if k[0] >= 0.0:
        den = k[1] + k[0] * one_minus_mu
    else:
        den = k[2] - k[0] * one_plus_mu
    return k[1] * k[2] * INV_4PI / (den * den)


@wp.func
def cornette_shanks_eval(c: wp.vec3, mu: float, one_minus_mu: float, one_plus_mu: float):
    return 1.5 * (1.0 + mu * mu) / (2.0 + c[0] * c[0]) * hg_eval(c, one_minus_mu, one_plus_mu)


@wp.func
def mie_hazy_eval(one_plus_mu: float):
    x = 0.5 * one_plus_mu
    x2 = x * x
    x4 = x2 * x2
    return (0.5 + 4.5 * x4 * x4) * INV_4PI


@wp.func
def mie_murky_eval(one_plus_mu: float):
    x = 0.5 * one_plus_mu
    for _i in range(5):   # x^32
        x = x * x
    return (0.5 + 16.5 * x) * INV_4PI


@wp.func
def lobe_eval(type_id: int, c: wp.vec3, mu: float, one_minus_mu: float, one_plus_mu: float):
    if type_id == 1:
        return hg_eval(c, one_minus_mu, one_plus_mu)
    if type_id == 2:
        return schlick_eval(c, one_minus_mu, one_plus_mu)
    if type_id == 3:
        return cornette_shanks_eval(c, mu, one_minus_mu, one_plus_mu)
    if type_id == 4:
        return mie_hazy_eval(one_plus_mu)
    if type_id == 5:
        return mie_murky_eval(one_plus_mu)
    return INV_4PI


@wp.func
def phase_eval_terms(p: PhaseParams, mu: float, one_minus_mu: float, one_plus_mu: float):
    """p in 1/sr from ``mu`` and its exactly formed ``1 - mu``, ``1 + mu``."""
    pa = lobe_eval(p.type_a, p.shape_a, mu, one_minus_mu, one_plus_mu)
    if p.weight >= 1.0:
        return pa
    return p.weight * pa + (1.0 - p.weight) * lobe_eval(p.type_b, p.shape_b, mu, one_minus_mu,
                                                        one_plus_mu)


@wp.func
def phase_eval(p: PhaseParams, mu: float):
    """p(mu) in 1/sr for ``mu = dot(w_l, -d_v)`` given as a number (where the
    angle comes from two directions, :func:`phase_eval_directions` keeps it exact)."""
    return phase_eval_terms(p, mu, 1.0 - mu, 1.0 + mu)


@wp.func
def phase_eval_directions(p: PhaseParams, w_l: wp.vec3, d: wp.vec3):
    """p for light travelling along unit ``w_l`` scattered towards ``-d``."""
    mu, omm, opm = cosine_terms(w_l, d)
    return phase_eval_terms(p, mu, omm, opm)


# --- sampling -----------------------------------------------------------------

@wp.func
def hg_sample_mu(c: wp.vec3, u: float):
    """Inverse CDF, ``1 - mu = 2 (1 - g)^2 (1 - u)(1 + g u) / s^2``, ``s = 1 - g + 2 g u``."""
    s = c[1] + 2.0 * c[0] * u
    one_minus_mu = 2.0 * c[1] * c[1] * (1.0 - u) * (1.0 + c[0] * u) / (s * s)
    return wp.clamp(1.0 - one_minus_mu, -1.0, 1.0)


@wp.func
def schlick_sample_mu(k: wp.vec3, u: float):
    """Inverse CDF, ``1 - mu = 2 (1 - k)(1 - u) / (2 k u + 1 - k)``."""
    one_minus_mu = 2.0 * k[1] * (1.0 - u) / (2.0 * k[0] * u + k[1])
    return wp.clamp(1.0 - one_minus_mu, -1.0, 1.0)


@wp.func
def lobe_sample_mu(type_id: int, c: wp.vec3, state: wp.uint32):
    """Draw ``mu`` from one lobe; returns ``(mu, state)``."""
    u = wp.randf(state)
    mu = 2.0 * u - 1.0
    if type_id == 1:
        mu = hg_sample_mu(c, u)
    elif type_id == 2:
        mu = schlick_sample_mu(c, u)
    elif type_id == 3:
        # Cornette-Shanks = 3 (1 + mu^2) / (2 (2 + g^2)) * HG <= 3 / (2 + g^2) * HG
        mu = hg_sample_mu(c, u)
        while wp.randf(state) >= 0.5 * (1.0 + mu * mu):
            mu = hg_sample_mu(c, wp.randf(state))
    elif type_id == 4 or type_id == 5:
        # 0.5 isotropic + 0.5 lobe; lobe density of x = (1 + mu)/2 is (n + 1) x^n
        if wp.randf(state) < 0.5:
            inv = 1.0 / 9.0
            if type_id == 5:
                inv = 1.0 / 33.0
            mu = 2.0 * wp.pow(u, inv) - 1.0
    return mu, state


@wp.func
def phase_sample_mu(p: PhaseParams, state: wp.uint32):
    """Draw ``mu`` from the (mixed) phase function; returns ``(mu, state)``."""
    t = p.type_a
    c = p.shape_a
    if p.weight < 1.0:
        if wp.randf(state) >= p.weight:
            t = p.type_b
            c = p.shape_b
    mu, state = lobe_sample_mu(t, c, state)
    return mu, state


@wp.func
def direction_about(w: wp.vec3, mu: float, phi: float):
    """Unit vector at cosine ``mu`` and azimuth ``phi`` about unit ``w`` (x, y, z).

    The tangent frame is the branch-free orthonormal basis of Duff et al. (2017).
    """
    sign = 1.0
    if w[2] < 0.0:
        sign = -1.0
    a = -1.0 / (sign + w[2])
    b = w[0] * w[1] * a
    t1 = wp.vec3(1.0 + sign * w[0] * w[0] * a, sign * b, -sign * w[0])
    t2 = wp.vec3(b, sign + w[1] * w[1] * a, -w[1])
    sin_t = wp.sqrt(wp.max(0.0, 1.0 - mu * mu))
    return wp.normalize(mu * w + (sin_t * wp.cos(phi)) * t1 + (sin_t * wp.sin(phi)) * t2)


@wp.func
def phase_sample_direction(p: PhaseParams, w_in: wp.vec3, state: wp.uint32):
    """Scattered travel direction about the travel direction ``w_in``:
    ``dot(w_in, w_out) = mu ~ p``. Returns ``(w_out, state)``."""
    mu, state = phase_sample_mu(p, state)
    phi = TWO_PI * wp.randf(state)
    return direction_about(w_in, mu, phi), state


# --- launch wrappers (tests, notebooks) -----------------------------------------

@wp.kernel
def phase_eval_kernel(p: PhaseParams, mu: wp.array(dtype=float), out: wp.array(dtype=float)):
    tid = wp.tid()
    out[tid] = phase_eval(p, mu[tid])


@wp.kernel
def phase_sample_kernel(p: PhaseParams, seed: int, w_in: wp.vec3,
                        out: wp.array(dtype=float)):
    tid = wp.tid()
    state = wp.rand_init(seed, tid)
    w_out, state = phase_sample_direction(p, w_in, state)
    out[tid] = wp.dot(w_in, w_out)


@wp.kernel
def phase_eval_directions_kernel(p: PhaseParams, w_l: wp.vec3, d: wp.array(dtype=wp.vec3),
                                 out: wp.array(dtype=float)):
    tid = wp.tid()
    out[tid] = phase_eval_directions(p, w_l, d[tid])


def eval_phase_directions_warp(spec: PhaseSpec, w_l, d: np.ndarray,
                               device: str = "cpu") -> np.ndarray:
    """Evaluate ``spec`` for light along ``w_l`` seen along float32 ``d``
    ``(n, 3)`` with :func:`phase_eval_directions` on ``device``."""
    d_wp = wp.array(np.ascontiguousarray(d, dtype=np.float32).reshape(-1, 3), dtype=wp.vec3,
                    device=device)
    out = wp.empty(d_wp.shape[0], dtype=float, device=device)
    w = np.asarray(w_l, np.float32)
    wp.launch(phase_eval_directions_kernel, dim=d_wp.shape[0],
              inputs=[phase_params(spec), wp.vec3(*w.tolist()), d_wp, out], device=device)
    return out.numpy()


def eval_phase_warp(spec: PhaseSpec, mu: np.ndarray, device: str = "cpu") -> np.ndarray:
    """Evaluate ``spec`` at float32 ``mu`` with :func:`phase_eval` on ``device``."""
    mu_wp = wp.array(np.ascontiguousarray(mu, dtype=np.float32).ravel(), dtype=float,
                     device=device)
    out = wp.empty_like(mu_wp)
    wp.launch(phase_eval_kernel, dim=mu_wp.shape[0], inputs=[phase_params(spec), mu_wp, out],
              device=device)
    return out.numpy().reshape(np.shape(mu))


def sample_phase_warp(spec: PhaseSpec, n: int, seed: int = 0, device: str = "cpu",
                      w_in=(0.0, 0.0, 1.0)) -> np.ndarray:
    """``n`` draws of ``dot(w_in, w_out)`` from :func:`phase_sample_direction`."""
    w = np.asarray(w_in, dtype=np.float64)
    w = w / np.linalg.norm(w)
    out = wp.empty(n, dtype=float, device=device)
    wp.launch(phase_sample_kernel, dim=n,
              inputs=[phase_params(spec), int(seed), wp.vec3(*w.tolist()), out], device=device)
    return out.numpy()
