"""Transfer functions: from a volume's scalar to the medium both backends render.

:func:`prepare_medium` applies a scene's ``[transfer]`` and ``[medium]`` to its
volume once and returns a :class:`volgi.medium.GridMedium` (NumPy, float32)
(``docs/ALGORITHM.md`` section 2):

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

:func:`gradient_volume` is the one other per-medium precomputation: the
extinction gradient that surface shading reads on both backends.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from .errors import SceneError
from .limits import FLOAT32_MAX
from .medium import GridMedium, Volume
from .scene import Scene
from .volumes import load_volume

# ---------------------------------------------------------------------------
# presets: transfer maps a [transfer] section names instead of writing them out


@dataclass(frozen=True)
class TransferPreset:
    """Named ``[transfer]`` maps (``transfer.preset = "<name>"``): the density
    ``(s, d)`` and albedo ``(s, r, g, b)`` control points a scene gets unless it
    gives its own ``density`` or ``albedo``, and the ``density_scale`` they are
    made for (a box of longest side 2)."""

    name: str
    summary: str
    density: tuple[tuple[float, float], ...]
    albedo: tuple[tuple[float, float, float, float], ...]
    density_scale: float
    notes: str = ""


_SOFT = (0.9, 0.6, 0.5)        # soft tissue: pink, red scattered most
_BONE = (0.95, 0.93, 0.85)     # bone: ivory

#: A CT in Hounsfield units (HU: water 0, air -1000). Typical values (e.g.
#: Bushberg et al., *The Essential Physics of Medical Imaging*, 3rd ed., ch. 10):
#: air -1000, lung -900 to -500, fat -100 to -50, water 0, soft tissue and blood
#: +20 to +80, cancellous bone +300 to +800, cortical bone +1000 and above.
#: Air and lung are empty; fat and soft tissue a faint haze (density 0.005 to
#: 0.01, so the skin's outline shows); bone ramps from +150 to full density at
#: +700. Values below -1000 (outside the scanner's circle) and above +3000
#: (metal) clamp to the end points.
CT_HOUNSFIELD = TransferPreset(
    "ct_hounsfield",
    "a CT in Hounsfield units: air and lung (below -200 HU) empty, fat and soft tissue "
    "(-150 to +150 HU) a faint pink haze (density 0.005 to 0.01), bone (+150 to +700 HU and above) dense ivory; "
    "made for density_scale 20 on a box of side 2",
    density=((-1000.0, 0.0), (-200.0, 0.0), (-150.0, 0.005), (150.0, 0.01), (700.0, 1.0),
             (3000.0, 1.0)),
    albedo=((-1000.0, *_SOFT), (150.0, *_SOFT), (400.0, *_BONE), (3000.0, *_BONE)),
    density_scale=20.0,
    notes="Typical Hounsfield values (Bushberg et al., *The Essential Physics of Medical "
          "Imaging*, 3rd ed., ch. 10): air -1000, lung -900 to -500, fat -100 to -50, water 0, "
          "soft tissue and blood +20 to +80, cancellous bone +300 to +800, cortical bone "
          "+1000 and above. Values below -1000 (outside the scanner's field) and above "
          "+3000 (metal) clamp to the end points. A `.nrrd` or `.mha` CT keeps its voxel "
          "spacing; `volume.downsample = 2` averages 2^3 blocks of a large scan.")

#: presets by name (the choices of ``transfer.preset``)
TRANSFER_PRESETS = {p.name: p for p in (CT_HOUNSFIELD,)}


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
    if emission_grid is None and med.emission is not None and any(e > 0 for e in med.emission):
        # an emission map or label table gave zero where [medium] emission is set:
        # a zero grid says so (without a grid the backends fall back on [medium])
        emission_grid = np.zeros(s.shape + (3,), dtype=np.float32)

    sigma64 = med.density_scale * np.asarray(density, dtype=np.float64)   # (z, y, x)
    # refused here, not by the cast: float32(inf) would warn and reach the API's check
    if sigma64.size and sigma64.max() > FLOAT32_MAX:
        where = str(scene.path) if scene.path is not None else "<scene>"
        raise SceneError(f"{where}: medium.density_scale: density_scale x density reaches "
                         f"{sigma64.max():.3g} per world unit; expected at most "
                         f"{FLOAT32_MAX:.8g} (float32)")
    sigma_t = np.ascontiguousarray(sigma64, dtype=np.float32)  # (z, y, x) per world unit
    return GridMedium(sigma_t=sigma_t, box_min=tuple(volume.box_min),
                      box_max=tuple(volume.box_max), albedo=albedo_grid,
                      albedo_const=albedo_const, emission=emission_grid,  # type: ignore
                      extinction=tuple(float(e) for e in med.extinction))  # type: ignore


def gradient_volume(sigma_t: np.ndarray, voxel_size) -> tuple[np.ndarray, float]:
    """World-space gradient of ``sigma_t`` by central differences, ``(z, y, x, 3)``
    with components ``(d/dx, d/dy, d/dz)``, and the reference magnitude
    ``g_ref`` (a quarter of the largest) that sets how surface-like a sample is.

    Surface shading reads only the gradient's direction and ``|grad| / g_ref``,
    so both are divided by the largest magnitude: the stored gradient is at
    most 1 long and ``g_ref`` is 0.25. Kept in world units, ``|grad|^2`` of a
    dense medium overflowed float32 in the shaders (density 1e30 on 0.25-unit
    voxels: inf / inf = NaN pixels) and a faint one (1e-25) fell under their
    1e-20 floor on ``|grad|``, leaving normals far shorter than 1.
    """
    if min(sigma_t.shape) < 2:
        g = np.zeros(sigma_t.shape + (3,), np.float32)
        return g, 1.0
    gz, gy, gx = np.gradient(sigma_t.astype(np.float64), voxel_size[2], voxel_size[1],
                             voxel_size[0])
    g = np.stack([gx, gy, gz], axis=-1)                       # (z, y, x, 3) float64
    gmax = float(np.sqrt((g * g).sum(-1)).max())
    if not gmax > 0 or not np.isfinite(gmax):
        return g.astype(np.float32), 1.0
    return (g / gmax).astype(np.float32), 0.25
