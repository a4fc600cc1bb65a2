"""Transfer functions and opacity: from a volume's scalar to the medium.

:func:`prepare_medium` applies a scene's ``[transfer]`` and ``[medium]`` to its
volume once and returns a :class:`volgi.medium.GridMedium` (NumPy, float32) that
every backend renders from (``docs/ALGORITHM.md`` section 2):

- density: piecewise linear in the scalar (:func:`numpy.interp`, clamped at the
  end points), the identity when no map is given, or a per-label table lookup;
- ``sigma_t = density_scale * density`` per world unit, ``(z, y, x)`` float32;
- albedo: an ``(z, y, x, 3)`` grid only when it varies in space (an albedo map,
  or labels with differing albedos), else None and ``albedo_const``;
- emission: an ``(z, y, x, 3)`` grid of emitted radiance *per unit extinction*,
  or None when nothing emits.

Emission convention: a sample of opacity ``alpha`` emits premultiplied colour
``alpha * emission``, so an optically thick region glows with exactly its
emission radiance and an empty one (sigma_t = 0, alpha = 0) emits nothing. The
density is therefore already "in" the emission through alpha and the grid holds
the colour itself, not colour x density; a constant ``[medium] emission`` gives a
constant grid.

The opacity helpers (:func:`opacity`, :func:`correct_opacity`,
:func:`correct_premultiplied`) are written against the array API
(:func:`array_api_compat.array_namespace`), so the same code runs on NumPy
arrays and Torch tensors.
"""
from __future__ import annotations

from typing import Optional

import numpy as np
from array_api_compat import array_namespace

from volgi.medium import GridMedium, Volume
from volgi.scene import Scene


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


# ---------------------------------------------------------------------------
# transfer functions (NumPy)


def _interp_rgb(s: np.ndarray, points) -> np.ndarray:
    """Per-channel piecewise-linear map of scalar ``s`` -> ``(..., 3)`` float32."""
    pts = np.asarray(points, dtype=np.float64)  # (n, 4): s, r, g, b
    out = np.empty(s.shape + (3,), dtype=np.float32)  # (z, y, x, 3)
    for ch in range(3):
        out[..., ch] = np.interp(s, pts[:, 0], pts[:, 1 + ch])
    return out


def _label_luts(scene: Scene, labels: np.ndarray):
    """Per-label density ``(L,)``, albedo ``(L, 3)``, emission ``(L, 3)`` tables
    covering ``0 .. labels.max()``. Labels missing from the table are empty
    (density 0); with no table at all every non-zero label has density 1."""
    n = int(labels.max()) + 1 if labels.size else 1
    med = scene.medium
    density = np.zeros(n, dtype=np.float64)            # (L,)
    albedo = np.tile(np.asarray(med.albedo, dtype=np.float64), (n, 1))  # (L, 3)
    emission = np.zeros((n, 3), dtype=np.float64)      # (L, 3)
    if med.emission is not None:
        emission[:] = med.emission
    table = scene.transfer.labels
    if table is None:
        density[1:] = 1.0
    else:
        for label, (d, a, e) in table.items():
            if label < n:
                density[label], albedo[label], emission[label] = d, a, e
    return density, albedo, emission


def prepare_medium(scene: Scene, volume: Optional[Volume] = None) -> GridMedium:
    """Apply the scene's transfer functions to its volume.

    Parameters
    ----------
    scene : Scene
    volume : Volume, optional
        Loaded by :func:`volgi.volumes.load_volume` when not given.

    Returns
    -------
    GridMedium
        ``sigma_t`` ``(z, y, x)`` float32 per world unit; ``albedo`` and
        ``emission`` ``(z, y, x, 3)`` float32 grids or None (see the module
        docstring for when each is made).
    """
    if volume is None:
        from volgi.volumes import load_volume
        volume = load_volume(scene)
    med, tf = scene.medium, scene.transfer
    s = volume.scalar  # (z, y, x) float32
    albedo_grid: Optional[np.ndarray] = None
    emission_grid: Optional[np.ndarray] = None
    albedo_const = tuple(float(a) for a in med.albedo)

    if volume.is_labels:
        labels = np.rint(s).astype(np.int64)  # (z, y, x)
        d_lut, a_lut, e_lut = _label_luts(scene, labels)
        density = d_lut[labels]  # (z, y, x) float64
        present = np.unique(labels)
        present = present[d_lut[present] > 0]  # only labels that are visible matter
        if present.size and np.ptp(a_lut[present], axis=0).max() > 0:
            albedo_grid = a_lut.astype(np.float32)[labels]  # (z, y, x, 3)
        elif present.size:
            albedo_const = tuple(float(a) for a in a_lut[present[0]])
        if present.size and e_lut[present].max() > 0:
            if np.ptp(e_lut[present], axis=0).max() > 0:
                emission_grid = e_lut.astype(np.float32)[labels]  # (z, y, x, 3)
            else:
                emission_grid = np.empty(s.shape + (3,), dtype=np.float32)  # (z, y, x, 3)
                emission_grid[:] = e_lut[present[0]]
    else:
        if tf.density is not None:
            pts = np.asarray(tf.density, dtype=np.float64)  # (n, 2): s, d
            density = np.interp(s, pts[:, 0], pts[:, 1])    # (z, y, x)
        else:
            density = s
        if tf.albedo is not None:
            albedo_grid = _interp_rgb(s, tf.albedo)          # (z, y, x, 3)
        if tf.emission is not None:
            emission_grid = _interp_rgb(s, tf.emission)      # (z, y, x, 3)
            if not emission_grid.any():
                emission_grid = None
        elif med.emission is not None and any(e > 0 for e in med.emission):
            emission_grid = np.empty(s.shape + (3,), dtype=np.float32)  # (z, y, x, 3)
            emission_grid[:] = med.emission

    sigma_t = np.ascontiguousarray(med.density_scale * np.asarray(density, dtype=np.float64),
                                   dtype=np.float32)  # (z, y, x) per world unit
    return GridMedium(sigma_t=sigma_t, box_min=tuple(volume.box_min),
                      box_max=tuple(volume.box_max), albedo=albedo_grid,
                      albedo_const=albedo_const, emission=emission_grid,  # type: ignore
                      extinction=tuple(float(e) for e in med.extinction))  # type: ignore
