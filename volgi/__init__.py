"""volgi: real-time global volume illumination, measured (``docs/API.md``).

::

    import volgi
    image = volgi.render("cloud", method="two_stream")   # (H, W, 3) float32 radiance
    volgi.save_png("cloud.png", image)

The one-call API is :mod:`volgi.api` (:func:`~volgi.api.render`,
:func:`~volgi.api.render_result`, :func:`~volgi.api.prepare`). Importing
``volgi`` loads NumPy and the core, never a backend: Warp or Torch load with
the first render that needs them.

``volgi.render`` is both that function and the module :mod:`volgi.render`
(the layer the bench and the backends work with: ``volgi.render.render(scene,
method, backend)``, ``from volgi import render as vm``): calling the module
calls :func:`volgi.api.render`.
"""
from __future__ import annotations

import types as _types

from . import render as _render_module
from .api import Prepared, prepare, render_result, scene_of
from .errors import MethodError, SceneError
from .imageio import save_npy, save_png
from .registry import BACKENDS, METHODS, default_backend
from .results import RenderResult
from .scene import Scene
from .scene_io import load_scene, scene_from_dict
from .scenes import builtin_scenes

class _CallableModule(_types.ModuleType):
    """The module :mod:`volgi.render`, callable as :func:`volgi.api.render`."""

    def __call__(self, *args, **kwargs):
        from .api import render
        return render(*args, **kwargs)


_render_module.__class__ = _CallableModule
render = _render_module   # noqa: F811  (the submodule's attribute, kept: now callable)


def __getattr__(name: str):
    """``volgi.__version__``, read from the installed metadata when asked for
    (importlib.metadata is not loaded by ``import volgi``)."""
    if name == "__version__":
        from importlib.metadata import PackageNotFoundError, version
        try:
            return version("volgi")
        except PackageNotFoundError:     # a source tree that was never installed
            return "0+unknown"
    raise AttributeError(f"module 'volgi' has no attribute {name!r}")


def scene_names() -> tuple[str, ...]:
    """The built-in scenes' names (``volgi scenes``)."""
    return tuple(builtin_scenes())


__all__ = ["render", "render_result", "prepare", "Prepared", "scene_of", "scene_names",
           "load_scene", "scene_from_dict", "save_png", "save_npy", "Scene", "RenderResult",
           "METHODS", "BACKENDS", "default_backend", "SceneError", "MethodError",
           "__version__"]
