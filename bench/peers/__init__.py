"""The peer registry: independent renderers the tests and the bench validate against.

In the style of :data:`volgi.registry.METHODS`, every fact about a peer is one
:class:`PeerInfo` entry in :data:`PEERS`; the bench's presets, run matrix and
runner read it instead of naming peers. A peer is an optional extra
(``pip install volgi[peers]``): its ``entry`` is a loader that imports the
peer's module only when it runs, and :meth:`PeerInfo.unavailable` says why it
cannot run here without importing it.

- ``mitsuba`` (:mod:`bench.peers.mitsuba_peer`): Mitsuba 3 ``volpath``
  (unbiased; the mapping is validated against closed forms in
  ``tests/test_peers.py``);
- ``vtk`` (:mod:`bench.peers.vtk_peer`): VTK's GPU ray caster with volumetric
  scattering (interactive-grade lighting model; shapes, not values).

:mod:`bench.peers.stage_mitsuba` packs Mitsuba + Dr.Jit wheels for an offline
GPU machine.

Every entry function has the signature
``fn(scene, medium, *, spp, max_depth, gpu) -> (image, seconds, notes)``:
``spp`` and ``max_depth`` are the bench's reference settings (a peer that does
not sample ignores them), ``gpu`` says whether a CUDA device is present,
``image`` is ``(H, W, 3)`` linear radiance, ``seconds`` the peer's own time
and ``notes`` what of the scene it could not map; a peer that loads a scene
before it renders (Mitsuba's ``load_dict``) returns a fourth item, the load's
seconds, and its ``seconds`` are the render's alone (the bench's build and
frame columns, as for our methods).
"""
from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from typing import Callable, Optional



def _vtk_entry():
    from .vtk_peer import bench_render
    return bench_render


def _mitsuba_entry():
    from .mitsuba_peer import bench_render
    return bench_render


@dataclass(frozen=True)
class PeerInfo:
    """Every fact about a peer renderer.

    Attributes
    ----------
    name, summary : str
    entry : callable
        Returns the function the bench renders it with, importing its module
        then (see the module docstring).
    reference : str
        The ground truth it is measured against first (as
        :attr:`volgi.registry.MethodInfo.reference`; it is also measured
        against ``pathtrace``).
    backend : str
        What its rows name as backend: the library it runs on.
    requires : tuple of str
        Top-level modules it imports; any missing one makes it unavailable.
    """

    name: str
    summary: str
    entry: Callable[[], Callable]
    reference: str
    backend: str
    requires: tuple[str, ...] = ()

    def unavailable(self) -> Optional[str]:
        """Why the peer cannot run here (a module it needs is not installed), or None."""
        missing = [m for m in self.requires if importlib.util.find_spec(m) is None]
        if missing:
            return f"peer {self.name} needs {', '.join(missing)} (not installed)"
        return None

    def load(self) -> Callable:
        """The entry function, imported now."""
        return self.entry()


PEERS: dict[str, PeerInfo] = {p.name: p for p in (
    PeerInfo("vtk", "VTK's GPU ray caster, volumetric scattering (pyvista, off screen)",
             _vtk_entry, reference="raymarch_single",
             backend="pyvista", requires=("vtk", "pyvista")),
    PeerInfo("mitsuba", "Mitsuba 3 volpath, an unbiased path tracer of the full RTE",
             _mitsuba_entry, reference="pathtrace",
             backend="mitsuba", requires=("mitsuba", "drjit")),
)}


def peer_unavailable(name: str) -> Optional[str]:
    """Why peer ``name`` cannot run here (unknown or not installed), or None."""
    if name not in PEERS:
        return f"unknown peer {name!r} (have: {', '.join(PEERS)})"
    return PEERS[name].unavailable()
