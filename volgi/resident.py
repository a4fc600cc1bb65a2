"""What a backend keeps of one medium between frames: its resident state.

A frame reads the medium's extinction, albedo and emission, the majorant grid,
the gradient volume and the coarse media of the grid methods. None of these
depends on the camera or the light, so a backend builds each once, on its
device, into a :class:`ResidentState` held by the caller's
:class:`volgi.render.Renderer`; frames read them from there and never pass over
the host volume again. Light state (photon grids, diffusion solutions, slicer
renderers with their light buffers) lives in the same object, keyed by the
settings it depends on, so a moved camera reuses it and
:meth:`ResidentState.forget_light` drops it.

Both backend families subclass it (:mod:`gpu_warp.resident`,
:mod:`cpu_reference.resident`). Every part is built through :meth:`part`,
which counts and times the build: a test counts that a second frame builds
nothing, and the bench reports build time apart from frame time.
"""
from __future__ import annotations

import time
import weakref
from collections import Counter
from typing import Callable, Optional

from .medium import GridMedium, check_extinction

#: every live state, so that :func:`volgi.registry.forget_light_state` reaches
#: them (a set of objects callers hold, not a cache: it keeps none alive)
LIVE: "weakref.WeakSet[ResidentState]" = weakref.WeakSet()


class ResidentState:
    """The parts of one medium a backend keeps on ``device``.

    ``parts``: built once per medium (keyed by what they depend on: a feature
    set, a block size, a grid shape); ``light``: per-light state by name;
    ``builds``: how many times each part was built; ``build_seconds``: all the
    time spent building parts.
    """

    def __init__(self, medium: GridMedium, device: str):
        self.medium, self.device = medium, device
        self.parts: dict = {}
        self.light: dict = {}
        self.stores: dict = {}
        self.store_bytes: dict = {}       # store -> key -> bytes, for kept()'s budget
        self.builds: Counter = Counter()
        self.build_seconds = 0.0
        self._pending = 0.0
        LIVE.add(self)

    def part(self, key: tuple, make: Callable[[], object]):
        """The part under ``key`` (its first item names it), built by ``make()``
        on first use."""
        hit = self.parts.get(key)
        if hit is None:
            hit = self.parts[key] = self._built(key[0], make)
        return hit

    def _built(self, name: str, make: Callable[[], object]):
        """``make()``, counted under ``name`` and timed."""
        t0 = time.perf_counter()
        hit = make()
        dt = time.perf_counter() - t0
        self.builds[name] += 1
        self.build_seconds += dt
        self._pending += dt
        return hit

    def kept(self, store: str, key: tuple, make: Callable[[], object], capacity: int = 8,
             max_bytes: Optional[int] = None, size: Optional[Callable[[object], int]] = None):
        """Like :meth:`part`, in a bounded ``store``, the least recently used
        out first: per-setting objects such as slicer renderers with their
        buffers. At most ``capacity`` of them and, with ``max_bytes``, at most
        that many bytes by ``size(obj)`` (the newest is kept whatever its size)."""
        kept = self.stores.setdefault(store, {})
        nbytes = self.store_bytes.setdefault(store, {})
        hit = kept.pop(key, None)
        if hit is None:
            hit = self._built(store, make)
            nbytes[key] = int(size(hit)) if size else 0
            while kept and (len(kept) >= capacity or (
                    max_bytes is not None and sum(nbytes.values()) > max_bytes)):
                nbytes.pop(old := next(iter(kept)), None)
                kept.pop(old)
        kept[key] = hit
        return hit

    def light_state(self, name: str, make: Callable[[], object]):
        """The light state ``name`` (a cache object the method keys by light)."""
        hit = self.light.get(name)
        if hit is None:
            hit = self.light[name] = make()
        return hit

    def forget_light(self, name: Optional[str] = None) -> None:
        """Drop the light state ``name`` (a method's is named after it), or
        every one: the next frame of that method solves its light anew."""
        if name is None:
            self.light.clear()
        else:
            self.light.pop(name, None)

    def take_build_seconds(self) -> float:
        """Build time spent since the last call (what a frame spent building)."""
        dt, self._pending = self._pending, 0.0
        return dt

    def check_medium(self, medium: GridMedium) -> None:
        """Refuse NaN, inf or negative extinction before any frame reads it,
        and keep the medium's ``sigma_t_max`` and ``sigma_t_mean`` (found in
        the same passes). Here on the host, kept on the caller's ``medium`` and
        on the state's view of it; a device backend overrides it with one
        reduction where the medium lies."""
        check_extinction(medium.sigma_t)
        for kept in ("sigma_t_max", "sigma_t_mean"):
            self.medium.__dict__[kept] = getattr(medium, kept)

    def build_all(self, scene) -> None:
        """Build the parts every frame of ``scene`` reads (a backend overrides it)."""
