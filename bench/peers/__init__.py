"""Independent peer renderers the tests and the bench validate against.

Optional extras (``pip install volgi[peers]``), imported lazily:

- :mod:`bench.peers.mitsuba_peer`: Mitsuba 3 ``volpath`` (unbiased; the
  mapping is validated against closed forms in ``tests/test_peers.py``);
- :mod:`bench.peers.vtk_peer`: VTK's GPU ray caster with volumetric
  scattering (interactive-grade lighting model; shapes, not values);
- :mod:`bench.peers.stage_mitsuba`: packs Mitsuba + Dr.Jit wheels for an
  offline GPU machine.
"""
