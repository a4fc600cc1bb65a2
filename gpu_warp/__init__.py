"""The Warp twins of the CPU reference's stages, on CUDA or Warp's CPU device.

Importing the package registers it as the ``warp`` backend family of
:mod:`volgi.registry`; Warp itself and a method's kernels load on its first
render (:func:`gpu_warp.device.init_warp`), so importing the package costs
nothing and rendering one method loads no other method's module.
"""
from volgi.registry import register_family

from .device import cuda_available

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


def _raymarch_single():
    from .raymarch import render_raymarch_single
    return render_raymarch_single


def _pathtrace():
    from .pathtrace import render_pathtrace
    return render_pathtrace


def _pathtrace_oidn():
    from .denoise import render_pathtrace_denoised
    return render_pathtrace_denoised


def _photon_grid():
    from .photon_grid import render_photon_grid
    return render_photon_grid


#: the stage entries a method's registry ``entry["warp"]`` may name, and their loaders
ENTRIES = {"half_angle": _half_angle, "shadow_volume": _shadow_volume, "diffusion": _diffusion,
           "raymarch_single": _raymarch_single, "pathtrace": _pathtrace,
           "pathtrace_oidn": _pathtrace_oidn, "photon_grid": _photon_grid}


def _render(entry, *request, **options):
    from .methods import run_method
    return run_method(ENTRIES[entry](), *request, **options)


def _resident(medium, backend):
    from .resident import make_resident
    return make_resident(medium, backend)


def _memory_bytes(backend):
    from .resident import memory_bytes
    return memory_bytes(backend)


register_family("warp", _render, tuple(ENTRIES), cuda_available=cuda_available,
                resident=_resident, memory_bytes=_memory_bytes)
