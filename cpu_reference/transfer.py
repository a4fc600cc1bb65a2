"""Opacity: ``alpha = 1 - exp(-sigma_t ds)`` and opacity correction
(``docs/ALGORITHM.md`` section 2).

The transfer functions themselves (scalar -> extinction, albedo, emission) are
applied once per scene on the host by :func:`volgi.transfer_functions.prepare_medium`,
which both backends share. The opacity helpers (:func:`opacity`, :func:`slice_opacity`,
:func:`correct_opacity`, :func:`correct_premultiplied`) are written against the array API
(:func:`array_api_compat.array_namespace`), so the same code runs on NumPy
arrays and Torch tensors.
"""
from __future__ import annotations

import numpy as np
from array_api_compat import array_namespace


# ---------------------------------------------------------------------------
# opacity (array API)


def opacity(sigma_t, ds):
    """Opacity of a segment of length ``ds`` through extinction ``sigma_t``.

    ``alpha = 1 - exp(-sigma_t * ds)``, evaluated as ``-expm1(-tau)``: exact for
    small ``tau`` (no cancellation), 0 at ``sigma_t = 0`` and 1 for huge
    ``sigma_t`` (never NaN; ``inf * 0`` is taken as 0).

    Parameters
    ----------
    sigma_t : array
        Extinction per world unit (NumPy array or Torch tensor, any float dtype).
    ds : float or array
        Path length in world units (broadcasts against ``sigma_t``).

    Returns
    -------
    array
        Same namespace and dtype as ``sigma_t``, values in [0, 1].
    """
    xp = array_namespace(sigma_t)
    with np.errstate(invalid="ignore"):  # NumPy only: inf * 0 is handled below
        tau = sigma_t * ds
    tau = xp.where(xp.isnan(tau) & ~xp.isnan(sigma_t), xp.zeros_like(tau), tau)
    return -xp.expm1(-tau)


def slice_opacity(sigma, ds, extinction):
    """Opacity of one slice, ``alpha = 1 - exp(-sigma_t ds) = -expm1(-tau)``:
    ``(P, 1)``, or ``(P, 3)`` with chromatic extinction (``(3,)`` scales of
    ``sigma_t``; None when achromatic)."""
    sigma = sigma[:, None] if extinction is None else sigma[:, None] * extinction
    ds = ds[:, None] if hasattr(ds, "shape") else ds
    return opacity(sigma, ds)


def correct_opacity(alpha, ds, ds0):
    """Opacity ``alpha`` defined for sampling distance ``ds0``, corrected to ``ds``.

    ``alpha' = 1 - (1 - alpha)^(ds / ds0)``, evaluated as
    ``-expm1((ds / ds0) * log1p(-alpha))`` so that small opacities keep their
    relative precision. ``alpha = 1`` stays 1 (for ``ds > 0``); ``ds = 0`` gives
    0. ``alpha`` is clipped to [0, 1] first.

    Parameters
    ----------
    alpha : array
        Opacity per ``ds0`` (NumPy or Torch).
    ds, ds0 : float or array
        New and reference sampling distances, world units (``ds0 > 0``).

    Returns
    -------
    array
        Corrected opacity, namespace and dtype of ``alpha``.

    Notes
    -----
    With ``alpha = 1 - exp(-sigma_t ds0)`` this returns ``1 - exp(-sigma_t ds)``:
    opacity correction is exact for a homogeneous segment.
    """
    xp = array_namespace(alpha)
    a = xp.clip(alpha, 0.0, 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):  # NumPy only: handled below
        log_t = xp.log1p(-a)           # log transmittance over ds0 (-inf at alpha = 1)
        log_t_new = (ds / ds0) * log_t
    log_t_new = xp.where(xp.isnan(log_t_new) & ~xp.isnan(a), xp.zeros_like(log_t_new),
                         log_t_new)    # 0 * -inf: ds = 0 means no opacity
    return -xp.expm1(log_t_new)


def correct_premultiplied(c, alpha, alpha_new):
    """Scale premultiplied colour ``c`` from opacity ``alpha`` to ``alpha_new``.

    ``c' = c * alpha_new / alpha``, with ``alpha = 0`` giving ``c' = 0`` (a
    premultiplied colour of a transparent sample is 0). ``alpha`` and
    ``alpha_new`` broadcast against ``c``; when ``c`` has one more trailing axis
    (colour channels) they are expanded to it.

    Parameters
    ----------
    c : array
        Premultiplied colour, e.g. ``(..., 3)``.
    alpha, alpha_new : array
        Old and corrected opacity, e.g. ``(...)``.

    Returns
    -------
    array
        Rescaled premultiplied colour, namespace and dtype of ``c``.
    """
    xp = array_namespace(c, alpha, alpha_new)
    if getattr(alpha, "ndim", 0) == c.ndim - 1 and c.ndim > 0:
        alpha = alpha[..., None]
    if getattr(alpha_new, "ndim", 0) == c.ndim - 1 and c.ndim > 0:
        alpha_new = alpha_new[..., None]
    positive = alpha > 0
    safe = xp.where(positive, alpha, xp.ones_like(alpha))
    scale = xp.where(positive, alpha_new / safe, xp.zeros_like(safe))
    return c * scale
