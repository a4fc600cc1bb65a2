"""Cached ground-truth images, so benches and tests render each reference once.

:func:`reference_image` renders ``pathtrace`` (or ``raymarch_single``) for a
scene and stores ``image`` and ``std_error`` in ``cache_dir`` as ``.npz``
(written to a temporary file, then renamed, so a crash never leaves half a
file). The key hashes

- the scene's content: the dataclass ``repr`` (every key that changes the
  picture) plus the SHA-256 of the volume file's bytes when it has one,
- the method and its arguments (``spp``, ``max_depth``, ``seed``, ...),
- the code version: the source of the modules the reference is made of.

Changing any of these makes a new entry; old ones are simply not read again.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import replace
from pathlib import Path
from typing import Optional

import numpy as np

import cpu_reference
import gpu_warp
import volgi
from volgi.features import plan_features
from volgi.imageio import save_npz
from volgi.registry import GROUND_TRUTH_METHODS
from volgi.render import RenderResult, render
from volgi.scene import Scene

DEFAULT_CACHE_DIR = Path(".cache/volgi-ref")

#: modules whose source is part of the cache key, as (package, module); their
#: files are read, not imported, so the key costs no Warp start-up
REFERENCE_MODULES = ((gpu_warp, "pathtrace"), (gpu_warp, "raymarch"), (gpu_warp, "phase"),
                     (gpu_warp, "medium_grid"), (gpu_warp, "rays"), (cpu_reference, "phase"),
                     (volgi, "transfer_functions"), (volgi, "volumes"), (volgi, "camera"))


def _file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def code_version(modules=REFERENCE_MODULES) -> str:
    """SHA-256 of the source of ``modules`` (those whose file is missing count
    by name only). The same digest as hashing each module's full source text."""
    h = hashlib.sha256()
    for package, module in modules:
        h.update(f"{package.__name__}.{module}".encode())
        try:
            h.update((Path(package.__file__).parent / f"{module}.py").read_bytes())
        except OSError:
            h.update(b"<missing>")
    return h.hexdigest()


def scene_key(scene: Scene) -> str:
    """SHA-256 of the scene's content: ``repr`` without the TOML path, plus the
    volume file's bytes."""
    h = hashlib.sha256(repr(replace(scene, path=None)).encode())
    path = scene.volume.path
    if path is not None and Path(path).is_file():
        h.update(_file_sha256(Path(path)).encode())
    return h.hexdigest()


def cache_key(scene: Scene, method: str, backend: str, params: dict) -> str:
    payload = json.dumps(dict(scene=scene_key(scene), method=method, backend=backend,
                              params=params, code=code_version()), sort_keys=True)
    return hashlib.sha256(payload.encode()).hexdigest()[:32]


def reference_image(scene: Scene, method: str = "pathtrace", backend: str = "warp",
                    spp: Optional[int] = None, cache_dir: Path = DEFAULT_CACHE_DIR, *,
                    max_depth: Optional[int] = None, seed: Optional[int] = None,
                    target_rel_error: Optional[float] = None, medium=None,
                    refresh: bool = False, progress: bool = False,
                    **options) -> RenderResult:
    """The ground-truth image of ``scene``, from the cache or rendered and stored.

    Parameters
    ----------
    scene : Scene
    method : {"pathtrace", "raymarch_single"}
    backend : str
        ``warp``, ``warp-cpu`` or ``warp-cuda``; the name as given is part of
        the key (``warp`` resolves to CUDA when present, else CPU; both give
        the same reference within its standard error).
    spp, max_depth, seed, target_rel_error
        Path-tracer arguments (defaults from ``scene.render``).
    cache_dir : Path
    refresh : bool
        Render and overwrite even when an entry exists.

    Returns
    -------
    RenderResult
        ``image`` and ``std_error`` (None for ``raymarch_single``);
        ``info["cache"]`` is ``"hit"`` or ``"miss"`` and ``info["cache_path"]``
        the file.
    """
    if method not in GROUND_TRUTH_METHODS:
        raise ValueError(f"method: expected one of {', '.join(GROUND_TRUTH_METHODS)}, "
                         f"got {method!r}")
    r = scene.render
    params = dict(options)
    if method == "pathtrace":
        params.update(spp=int(r.spp if spp is None else spp),
                      max_depth=int(r.max_depth if max_depth is None else max_depth),
                      seed=int(r.seed if seed is None else seed),
                      target_rel_error=target_rel_error)
    key = cache_key(scene, method, backend, params)
    cache_dir = Path(cache_dir)
    path = cache_dir / f"{scene.name}-{method}-{key}.npz"
    if path.is_file() and not refresh:
        with np.load(path, allow_pickle=False) as z:
            image = z["image"]
            std_error = z["std_error"] if "std_error" in z.files else None
            info = json.loads(str(z["info"]))
        info.update(cache="hit", cache_path=str(path))
        return RenderResult(image=image, features=plan_features(scene, method),
                            std_error=std_error, info=info)

    result = render(scene, method, backend, medium=medium, progress=progress, **params)
    arrays = dict(image=result.image,
                  info=np.array(json.dumps(result.info, default=str)))
    if result.std_error is not None:
        arrays["std_error"] = result.std_error
    save_npz(path, **arrays)
    result.info.update(cache="miss", cache_path=str(path))
    return result
