"""volgi: real-time global volume illumination, measured (``docs/API.md``).

::

    import volgi
    image = volgi.render("cloud", method="two_stream")   # (H, W, 3) float32 radiance
    volgi.save_png("cloud.png", image)

The one-call API is :mod:`volgi.api` (:func:`~volgi.api.render`,
:func:`~volgi.api.render_result`, :func:`~volgi.api.prepare`). Importing
``volgi`` loads NumPy and the core's rendering layer, never a backend: Warp or
Torch load with the first render that needs them. The other names below load
on first use (so ``python -m volgi.scene_schema`` finds its module unloaded).

``volgi.render`` is both that function and the module :mod:`volgi.render`
(the layer the bench and the backends work with: ``volgi.render.render(scene,
method, backend)``, ``from volgi import render as vm``): calling the module
calls :func:`volgi.api.render`.
"""
from __future__ import annotations

import importlib as _importlib
import types as _types

from . import render as _render_module


class _CallableModule(_types.ModuleType):
    """The module :mod:`volgi.render`, callable as :func:`volgi.api.render`."""

    def __call__(self, *args, **kwargs):
        from .api import render
        return render(*args, **kwargs)


_render_module.__class__ = _CallableModule
render = _render_module   # noqa: F811  (the submodule's attribute, kept: now callable)

#: public name -> the core module it lives in (imported on first use)
_LAZY = {
    "render_result": "api", "prepare": "api", "Prepared": "api", "scene_of": "api",
    "scene_for": "api", "load_scene": "scene_io", "scene_from_dict": "scene_io",
    "save_png": "imageio", "save_npy": "imageio", "Scene": "scene",
    "RenderResult": "results", "METHODS": "registry", "BACKENDS": "registry",
    "default_backend": "registry", "SceneError": "errors", "MethodError": "errors",
    "builtin_scenes": "scenes",
}


def __getattr__(name: str):
    """The names of :data:`_LAZY`, and ``__version__`` (read from the installed
    metadata when asked for)."""
    if name in _LAZY:
        value = getattr(_importlib.import_module(f"{__package__}.{_LAZY[name]}"), name)
        globals()[name] = value
        return value
    if name == "__version__":
        from importlib.metadata import PackageNotFoundError, version
        try:
            return version("volgi")
        except PackageNotFoundError:     # a source tree that was never installed
            return "0+unknown"
    raise AttributeError(f"module 'volgi' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY) | {"__version__"})


def scene_names() -> tuple[str, ...]:
    """The built-in scenes' names (``volgi scenes``)."""
    from .scenes import builtin_scenes
    return tuple(builtin_scenes())


__all__ = ["render", "scene_names", *_LAZY, "__version__"]
