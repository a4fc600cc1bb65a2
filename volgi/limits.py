"""What a scene may ask for: count limits, number ranges and a memory estimate.

A scene is refused at load, naming the file and the key, when it asks for more
than the backends can hold or count; nothing is allocated first. Every limit
here is quoted by the scene schema (:mod:`volgi.scene_schema`), so the
reference page ``docs/SCENE_FORMAT.md`` states the same numbers the validator
applies.

The memory estimate (:func:`memory_estimate`) is a lower bound: it counts only
the arrays every backend must hold for a scene (the volume and the medium made
from it, the eye buffer, the light buffer, the per-slice tables), so a scene it
refuses could never have rendered on this machine. :func:`check_memory` is what
the loader calls; the CLI calls it again after its ``--width``, ``--height``,
``--light-buffer`` and ``--slices`` overrides.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Mapping, Optional

import numpy as np

from .errors import SceneError
from .registry import METHODS
from .scene import Scene, VolumeSpec

#: largest value of a 32-bit signed integer: Warp kernels take counts, seeds
#: and depths as ``int`` (int32) and index arrays with int32 shapes
INT32_MAX = 2 ** 31 - 1
#: largest finite float32: the medium, the light and the images are float32
FLOAT32_MAX = float(np.finfo(np.float32).max)
#: largest irradiance, ambient, emission or background radiance. Radiance is
#: multiplied by phase values up to (1 + g) / (4 pi (1 - g)^2) ~ 1.6e7 at
#: g = 0.9999 and summed over pixels; 1e30 keeps every such product inside
#: float32 (images were found linear in irradiance up to 1e30)
MAX_RADIANCE = 1e30
#: most samples along one ray through the box: slices of the slicers and
#: box diagonal / ``render.step`` of the ray marcher (before its refinement)
MAX_SAMPLES_PER_RAY = 2 ** 16
#: most blur taps: a K-tap disk average has a relative error ~ 1/K, so past a
#: few hundred taps the blur is as good as exact and only costs time
MAX_TAPS = 256
#: largest light-buffer side: side^2 texels must index as int32
MAX_LIGHT_BUFFER = math.isqrt(INT32_MAX)
#: largest ``diffusion`` grid side: 512^3 cells of float64 fluence, flux and
#: a 7-entry sparse row are ~10 GB, past any machine this runs on
MAX_DIFFUSION_GRID = 512

#: bytes per voxel every render holds at once: the float32 scalar, the float64
#: ``density_scale * density`` product and the float32 extinction
BYTES_PER_VOXEL = 4 + 8 + 4
#: bytes per voxel of each RGB float32 grid (an albedo or emission map)
BYTES_PER_RGB_VOXEL = 12
#: bytes per pixel: the eye ray's origin and direction in float64 (48) and the
#: float32 RGB image with its transmittance (16)
BYTES_PER_PIXEL = 64
#: bytes per light-buffer texel: direct and indirect light, four float32
#: channels, in two ping-pong copies
BYTES_PER_TEXEL = 32
#: bytes per slice: its float64 plane offset; with indirect light also two
#: float32 (du, dv) tap offsets per tap (propagation and lookup)
BYTES_PER_SLICE = 8
BYTES_PER_SLICE_TAP = 16
#: the memory limit when the machine's physical memory cannot be read
FALLBACK_MEMORY_BYTES = 16 * 2 ** 30


def physical_memory_bytes() -> int:
    """The machine's physical memory (``FALLBACK_MEMORY_BYTES`` if unknown)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, OSError, ValueError):
        return FALLBACK_MEMORY_BYTES


def box_diagonal(volume: VolumeSpec) -> float:
    """Length of the volume box's diagonal in world units, known at load.

    Exact for ``volume.size`` and for procedural sources (longest side 2, the
    others by voxel count); for a file, whose voxel counts are read later, the
    largest diagonal a box of longest side 2 can have, ``2 sqrt(3)``.
    """
    if volume.size is not None:
        return math.hypot(*volume.size)
    if volume.path is not None or volume.source == "frog":
        return 2.0 * math.sqrt(3.0)
    counts = (1, 1, 1) if volume.source == "voxel" else volume.resolution
    return math.hypot(*(2.0 * c / max(counts) for c in counts))


def procedural_voxels(volume: VolumeSpec) -> Optional[int]:
    """Voxel count of a procedural source (None for a file, read later)."""
    if volume.path is not None or volume.source == "frog":
        return None
    if volume.source == "voxel":
        return 1
    nx, ny, nz = volume.resolution
    return nx * ny * nz


@dataclass(frozen=True)
class MemoryItem:
    """One allocation the estimate counts: the scene ``key`` that sets its
    size, a ``count`` in words (``"100000^3 voxels"``) and its ``bytes``."""

    key: str
    count: str
    bytes: int


def _voxel_words(volume: VolumeSpec) -> str:
    nx, ny, nz = volume.resolution
    return f"{nx}^3 voxels" if nx == ny == nz else f"{nx} x {ny} x {nz} voxels"


def memory_estimate(scene: Scene, method: Optional[str] = None) -> list[MemoryItem]:
    """The arrays a render of ``scene`` must hold, largest first (a lower bound).

    Parameters
    ----------
    scene : Scene
    method : str, optional
        The method to be run (default ``scene.render.method``): the light
        buffer and the blur's tap tables count only for methods that use them.

    Returns
    -------
    list of MemoryItem
        The volume (procedural sources only; a file's size is checked when it is
        read), the eye buffer, the light buffer and the per-slice tables.
    """
    info = METHODS.get(method or scene.render.method)
    r, cam = scene.render, scene.camera
    items = []
    voxels = procedural_voxels(scene.volume)
    if voxels is not None:
        tf = scene.transfer
        grids = int(tf.albedo is not None) + int(tf.emission is not None
                                                 or scene.medium.emission is not None)
        items.append(MemoryItem("volume.resolution", _voxel_words(scene.volume),
                                voxels * (BYTES_PER_VOXEL + grids * BYTES_PER_RGB_VOXEL)))
    items.append(MemoryItem("camera.width", f"{cam.width} x {cam.height} pixels",
                            cam.width * cam.height * BYTES_PER_PIXEL))
    slicer = info is not None and info.is_slicer
    if slicer and info.light_pass:
        items.append(MemoryItem("render.light_buffer",
                                f"{r.light_buffer} x {r.light_buffer} texels",
                                r.light_buffer ** 2 * BYTES_PER_TEXEL))
    if slicer:
        per_slice = BYTES_PER_SLICE + (r.taps * BYTES_PER_SLICE_TAP if info.indirect else 0)
        items.append(MemoryItem("render.slices", f"{r.slices} slices", r.slices * per_slice))
    return sorted(items, key=lambda item: -item.bytes)


def refuse_memory(where: str, key: str, count: str, needed: int,
                  limit_bytes: Optional[int] = None, total: Optional[int] = None) -> None:
    """Raise the one-line refusal when ``needed`` bytes exceed the limit."""
    limit = physical_memory_bytes() if limit_bytes is None else int(limit_bytes)
    if needed <= limit and (total is None or total <= limit):
        return
    in_all = f" ({total:.2g} in all)" if total is not None and total != needed else ""
    source = " (this machine's memory)" if limit_bytes is None else ""
    raise SceneError(f"{where}: {key}: {count} need at least {needed:.2g} bytes{in_all}; "
                     f"the limit is {limit:.2g} bytes{source}")


def check_memory(scene: Scene, method: Optional[str] = None, *,
                 limit_bytes: Optional[int] = None, where: Optional[str] = None,
                 names: Optional[Mapping[str, str]] = None) -> int:
    """Refuse a scene whose arrays cannot fit, before anything is allocated.

    Parameters
    ----------
    scene : Scene
    method : str, optional
        The method to be run (default ``scene.render.method``).
    limit_bytes : int, optional
        Default: the machine's physical memory (:func:`physical_memory_bytes`).
    where : str, optional
        What the message starts with (default: the scene file, or ``<scene>``).
    names : mapping, optional
        How to call a key in the message, e.g. ``{"camera.width": "--width"}``
        when the value came from a command-line flag.

    Returns
    -------
    int
        The estimated bytes (:func:`memory_estimate`, summed).

    Raises
    ------
    SceneError
        ``file: key: <count> need at least <bytes>; the limit is <bytes>``,
        naming the largest allocation; or a count past ``INT32_MAX`` elements.
    """
    where = where or (str(scene.path) if scene.path is not None else "<scene>")
    names = names or {}
    items = memory_estimate(scene, method)
    total = sum(item.bytes for item in items)
    if items:
        top = items[0]
        refuse_memory(where, names.get(top.key, top.key), top.count, top.bytes,
                      limit_bytes, total)
    counts = {"volume.resolution": procedural_voxels(scene.volume) or 0,
              "camera.width": scene.camera.width * scene.camera.height}
    for key, n in counts.items():
        if n > INT32_MAX:
            item = next(i for i in items if i.key == key)
            raise SceneError(f"{where}: {names.get(key, key)}: {item.count} exceed "
                             f"{INT32_MAX} elements (arrays are indexed with int32)")
    return total
