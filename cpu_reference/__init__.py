"""The CPU reference: every stage in readable NumPy/Torch (``docs/ALGORITHM.md``).

Importing the package registers it as the ``cpu`` backend family of
:mod:`volgi.registry`; a method's stage module loads on its first render, so
importing the package (as :mod:`measure` and :mod:`lessons` do, to wire the
backends) costs nothing.
"""
from volgi.registry import register_family

# Each loader imports one stage module: the import happens on the first render.


def _half_angle():
    from .slicer import render_half_angle
    return render_half_angle


def _shadow_volume():
    from .shadow_volume import render_shadow_volume
    return render_shadow_volume


def _diffusion():
    from .diffusion import render_diffusion
    return render_diffusion


def _photon_grid():
    from .photon_grid import render_photon_grid
    return render_photon_grid


#: the stage entries a method's registry ``entry["cpu"]`` may name, and their loaders
ENTRIES = {"half_angle": _half_angle, "shadow_volume": _shadow_volume, "diffusion": _diffusion,
           "photon_grid": _photon_grid}


def _render(entry, *request, **options):
    from .methods import run_method
    return run_method(ENTRIES[entry](), *request, **options)


def _resident(medium, backend):
    from .resident import CpuResident
    return CpuResident(medium, backend)


register_family("cpu", _render, tuple(ENTRIES), resident=_resident)
