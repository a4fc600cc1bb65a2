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

:func:`converged_reference` traces ``pathtrace`` until its noise floor (the
relative L2 of its standard error, :func:`measure.metrics.noise_rel_l2`) is at
most a target, in chunks whose means and variances it pools, reporting after
each chunk the samples so far, the floor and an estimate of the time left
(the floor falls as ``1/sqrt(spp)``).

The cache lives in the user's cache directory (:func:`default_cache_dir`:
``$VOLGI_CACHE``, else ``$XDG_CACHE_HOME/volgi``, else ``~/.cache/volgi``),
never in the directory the user stands in.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable, Optional

import numpy as np

import cpu_reference
import gpu_warp
import volgi
from volgi.features import plan_features
from volgi.imageio import save_npz
from volgi.registry import GROUND_TRUTH_METHODS
from volgi.render import RenderResult, render
from volgi.scene import Scene

#: Environment variable naming the cache's root folder (references go into
#: ``<root>/reference``).
CACHE_ENV = "VOLGI_CACHE"


def default_cache_dir() -> Path:
    """Where references are cached: ``$VOLGI_CACHE/reference``, else
    ``$XDG_CACHE_HOME/volgi/reference``, else ``~/.cache/volgi/reference``
    (read from the environment at each call)."""
    root = os.environ.get(CACHE_ENV)
    if not root:
        xdg = os.environ.get("XDG_CACHE_HOME")
        root = Path(xdg) / "volgi" if xdg else Path.home() / ".cache" / "volgi"
    return Path(root).expanduser() / "reference"


#: The cache folder as it was at import (the default argument of the studies that
#: take a ``cache_dir``); :func:`reference_image` reads :func:`default_cache_dir`
#: at each call when given none.
DEFAULT_CACHE_DIR = default_cache_dir()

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
                    spp: Optional[int] = None, cache_dir: Optional[Path] = None, *,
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
    cache_dir : Path, optional
        Default :func:`default_cache_dir`.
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
    path = _entry(scene, method, backend, params, cache_dir)
    if path.is_file() and not refresh:
        return _read(path, scene, method)
    result = render(scene, method, backend, medium=medium, progress=progress, **params)
    return _write(path, result)


def _entry(scene: Scene, method: str, backend: str, params: dict, cache_dir) -> Path:
    key = cache_key(scene, method, backend, params)
    return Path(default_cache_dir() if cache_dir is None else cache_dir) \
        / f"{scene.name}-{method}-{key}.npz"


def _read(path: Path, scene: Scene, method: str) -> RenderResult:
    with np.load(path, allow_pickle=False) as z:
        image = z["image"]
        std_error = z["std_error"] if "std_error" in z.files else None
        info = json.loads(str(z["info"]))
    info.update(cache="hit", cache_path=str(path))
    return RenderResult(image=image, features=plan_features(scene, method),
                        std_error=std_error, info=info)


def _write(path: Path, result: RenderResult) -> RenderResult:
    arrays = dict(image=result.image,
                  info=np.array(json.dumps(result.info, default=str)))
    if result.std_error is not None:
        arrays["std_error"] = result.std_error
    save_npz(path, **arrays)
    result.info.update(cache="miss", cache_path=str(path))
    return result


# --- a reference converged to a stated noise floor ---------------------------

#: Samples of the first chunk (it compiles the kernel; the floor it measures
#: gives the first estimate of the samples needed).
PROBE_SPP = 16
#: Seconds a later chunk aims to take (how often progress is reported).
CHUNK_SECONDS = 2.0
#: Chunks are whole batches of the path tracer (its default ``batch_spp``).
CHUNK_QUANTUM = 16
#: Samples beyond the estimate a chunk adds (the floor measured so far is itself noisy).
ESTIMATE_MARGIN = 1.05
#: Largest 31-bit seed.
SEED_MODULUS = 2 ** 31 - 1


def chunk_seed(seed: int, stream: int, chunk: int) -> int:
    """The seed of chunk ``chunk`` of stream ``stream`` of a converged reference
    (a splitmix-style hash, so that no chunk repeats the seeds ``seed + 1``,
    ``seed + 2`` the bench renders its rows at, nor another stream's)."""
    z = (int(seed) * 0x9E3779B97F4A7C15 + (int(stream) + 1) * 0xD1B54A32D192ED03
         + (int(chunk) + 1) * 0xBF58476D1CE4E5B9) & (2 ** 64 - 1)
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & (2 ** 64 - 1)
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & (2 ** 64 - 1)
    return int((z ^ (z >> 31)) % SEED_MODULUS)


@dataclass
class Progress:
    """Where a converging reference stands after a chunk.

    Attributes
    ----------
    spp : int
        Samples per pixel traced so far.
    noise : float
        Its noise floor now (relative L2 of the standard error).
    target : float or None
        The floor it converges to (None: it traces ``max_spp``).
    spp_needed : int
        The samples the floor is estimated to need (``spp (noise / target)^2``,
        at most ``max_spp``).
    max_spp : int
    seconds : float
        Time spent so far.
    seconds_left : float or None
        Estimated time to ``spp_needed`` (None before a compiled chunk has run).
    """

    spp: int
    noise: float
    target: Optional[float]
    spp_needed: int
    max_spp: int
    seconds: float
    seconds_left: Optional[float]

    def line(self, label: str = "reference") -> str:
        left = "time left: estimating" if self.seconds_left is None else \
            f"about {_secs(self.seconds_left)} left"
        goal = f"{self.spp_needed} spp" if self.target is None else \
            f"target {self.target:.4f}), about {self.spp_needed} spp needed (at most {self.max_spp}"
        return (f"{label}: {self.spp} spp, noise floor {self.noise:.4f} ({goal}), "
                f"{_secs(self.seconds)} so far, {left}")


def _secs(s: float) -> str:
    return f"{s:.0f} s" if s >= 10 else f"{s:.1f} s"


def print_progress(label: str = "reference", stream=None) -> Callable[[Progress], None]:
    """A progress callback that prints :meth:`Progress.line` (to stderr)."""
    def show(p: Progress) -> None:
        print(p.line(label), file=stream or sys.stderr, flush=True)
    return show


class _Pool:
    """Pooled per-pixel sums of independent chunks: ``n``, ``sum``, ``sum of squares``."""

    def __init__(self):
        self.n, self.s, self.s2, self.truncated = 0, None, None, 0.0

    def add(self, image, std_error, n: int, truncated: float) -> None:
        m = np.asarray(image, np.float64)
        se = np.zeros_like(m) if std_error is None else np.asarray(std_error, np.float64)
        s, s2 = n * m, (n - 1) * n * se * se + n * m * m   # the chunk's own sums back
        self.s = s if self.s is None else self.s + s
        self.s2 = s2 if self.s2 is None else self.s2 + s2
        self.truncated += truncated * n
        self.n += n

    def mean_std(self):
        n = self.n
        mean = self.s / n
        var = np.maximum(self.s2 - n * mean * mean, 0.0) / max(n - 1, 1)
        return mean.astype(np.float32), np.sqrt(var / n).astype(np.float32)


def converged_reference(scene: Scene, target_noise: Optional[float], *, max_spp: int = 65536,
                        backend: str = "warp", cache_dir: Optional[Path] = None,
                        medium=None, max_depth: Optional[int] = None,
                        seed: Optional[int] = None, stream: int = 0,
                        progress: Optional[Callable[[Progress], None]] = None,
                        refresh: bool = False) -> RenderResult:
    """``pathtrace`` of ``scene`` until its noise floor is at most ``target_noise``.

    Traces a probe chunk of :data:`PROBE_SPP` samples, then chunks of about
    :data:`CHUNK_SECONDS` each towards the estimated total
    ``spp * (noise / target_noise)^2``, each at its own seed
    (:func:`chunk_seed`), pooling their sums, until the floor
    (:func:`measure.metrics.noise_rel_l2`) is at most ``target_noise`` or
    ``max_spp`` samples are traced. Cached like :func:`reference_image`.

    Parameters
    ----------
    target_noise : float or None
        The noise floor to reach, relative L2 of the standard error (None:
        exactly ``max_spp`` samples, in the same chunks and seeds).
    max_spp : int
        Most samples per pixel.
    stream : int
        Another stream gives an independent reference of the same scene (a check
        against a reference of more samples must not share the first one's).
    progress : callable, optional
        Called with a :class:`Progress` after every chunk (see :func:`print_progress`).

    Returns
    -------
    RenderResult
        ``image``, ``std_error``; ``info`` with ``spp``, ``noise_rel_l2``,
        ``target_noise``, ``reached``, ``time_s``, ``time_per_spp`` (compiled
        chunks only), ``chunks``, ``cache``.
    """
    from .metrics import noise_rel_l2   # metrics imports scikit-image: not at import time

    if target_noise is not None and not target_noise > 0:
        raise ValueError(f"target_noise: expected > 0 or None, got {target_noise!r}")
    goal = 0.0 if target_noise is None else float(target_noise)
    r = scene.render
    max_depth = int(r.max_depth if max_depth is None else max_depth)
    seed = int(r.seed if seed is None else seed)
    max_spp = int(max_spp)
    params = dict(target_noise=target_noise and float(target_noise), max_spp=max_spp, max_depth=max_depth,
                  seed=seed, stream=int(stream), probe=PROBE_SPP, quantum=CHUNK_QUANTUM)
    path = _entry(scene, "pathtrace", backend, dict(params, converged=True), cache_dir)
    if path.is_file() and not refresh:
        return _read(path, scene, "pathtrace")

    pool, t0, rates, info, chunk = _Pool(), time.perf_counter(), [], {}, 0
    noise, spp_needed = math.inf, min(PROBE_SPP, max_spp)
    while pool.n < max_spp and (chunk == 0 or noise > goal):
        k = _next_chunk(pool.n, spp_needed, rates, max_spp)
        tc = time.perf_counter()
        res = render(scene, "pathtrace", backend, medium=medium, spp=k, max_depth=max_depth,
                     seed=chunk_seed(seed, stream, chunk))
        dt = time.perf_counter() - tc
        if chunk == 1:   # the probe compiled: its rate only bounded this chunk
            rates.clear()
        rates.append(dt / k)
        info = res.info
        pool.add(res.image, res.std_error, k, float(info.get("truncated_fraction", 0.0)))
        chunk += 1
        image, std = pool.mean_std()
        noise = noise_rel_l2(image, std) if pool.n > 1 else math.inf
        spp_needed = max_spp if not (math.isfinite(noise) and goal > 0) else \
            min(max_spp, max(pool.n, math.ceil(pool.n * (noise / goal) ** 2)))
        rate = float(np.median(rates)) if chunk > 1 else None
        if progress is not None:
            progress(Progress(pool.n, noise, target_noise, spp_needed, max_spp,
                              time.perf_counter() - t0,
                              None if rate is None else max(spp_needed - pool.n, 0) * rate))
    image, std = pool.mean_std()
    total = time.perf_counter() - t0
    info = dict(backend=info.get("backend", "warp"), device=info.get("device"),
                method="pathtrace", spp=pool.n, chunks=chunk, max_depth=max_depth, seed=seed,
                stream=int(stream), noise_rel_l2=noise, target_noise=target_noise,
                max_spp=max_spp, reached=bool(noise <= goal or pool.n >= max_spp
                                              and target_noise is None), time_s=total,
                time_per_spp=float(np.median(rates)) if chunk > 1 else None,
                truncated_fraction=pool.truncated / pool.n, flags=info.get("flags"))
    return _write(path, RenderResult(image=image, features=plan_features(scene, "pathtrace"),
                                     std_error=std, info=info))


def _next_chunk(done: int, needed: int, rates: list, max_spp: int) -> int:
    """Samples of the next chunk: the estimate's remainder (with a margin), at
    most :data:`CHUNK_SECONDS` of work, whole :data:`CHUNK_QUANTUM` batches."""
    if done == 0:
        return min(PROBE_SPP, max_spp)
    want = max(needed * ESTIMATE_MARGIN - done, CHUNK_QUANTUM)
    if rates:
        want = min(want, max(CHUNK_SECONDS / float(np.median(rates)), CHUNK_QUANTUM))
    k = int(math.ceil(want / CHUNK_QUANTUM) * CHUNK_QUANTUM)
    return max(1, min(k, max_spp - done))
