"""What the bench records about each row, and where it goes.

A :class:`Recorder` owns the :class:`~bench.store.ResultStore` of a run and the
:class:`~measure.timing.Clock` that splits its wall time: it starts a row with
everything that says where it ran (:func:`Recorder.base_row`: key, settings,
device, library versions, commit), saves its image (PNG for the eye, NPY for
the scores) and stores it. The runner (:mod:`bench.runner`) decides what to
render; the recorder only writes down what happened.

Images and rows go to disk on a :class:`Writer` thread, in the order they were
queued, so that no timed render waits on PNG encoding, ``fsync`` or the
rewrite of ``results.json``; a row is stored only after its images, so a bench
killed at any point leaves no stored row without them (a resumed run renders
the rows the writer had not stored yet again).
"""
from __future__ import annotations

import queue
import threading
import time
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from volgi.imageio import save_npy, save_png

from .config import BenchConfig, SceneCase
from measure.environment import cpu_name, cuda_backend_of, device_name, git_commit, library_versions
from .store import ResultStore, row_key, settings_str
from .thumbnails import write_thumbnails
from measure.timing import Clock


class Recorder:
    """The rows of a bench run: their common fields, images and the store.

    Parameters
    ----------
    cfg : BenchConfig
        ``out``, ``resume``, ``images``, ``preset`` and ``command`` are read.
    """

    def __init__(self, cfg: BenchConfig):
        self.cfg = cfg
        self.out = Path(cfg.out)
        self.store = ResultStore(self.out, resume=cfg.resume, owner=cfg.command)
        self.clock = Clock()
        self.started = time.strftime("%Y-%m-%dT%H:%M:%S")
        # an earlier invocation that was killed left its times in timing_running
        cut = self.store.meta.pop("timing_running", None)
        if cut:
            self.store.meta["timing_history"] = \
                list(self.store.meta.get("timing_history", [])) + [{**cut, "interrupted": True}]
        self.versions = library_versions()
        self.commit = git_commit()
        self._devices: dict[str, str] = {}
        self._lock = threading.Lock()
        self.writer = Writer()

    # -- where a row ran
    def device(self, backend: str) -> str:
        """The readable name of ``backend``'s device (looked up once per backend)."""
        if backend not in self._devices:
            self._devices[backend] = device_name(backend)
        return self._devices[backend]

    def readable_device(self, dev, default: str, backend: str = "warp") -> str:
        """A device name for a method's ``info["device"]`` (``cpu``, ``cuda:0``, ...)."""
        if not isinstance(dev, str) or not dev:
            return default
        if dev == "cpu":
            return cpu_name()
        if dev.startswith("cuda"):
            return self.device(cuda_backend_of(backend) or backend)
        return dev

    def base_row(self, case: SceneCase, method: str, backend: str, settings: dict,
                 role: str) -> dict:
        """The fields every row of ``case`` x ``method`` x ``backend`` x ``settings`` has."""
        return {"key": row_key(case.name, method, backend, settings, case.scene_hash),
                "scene": case.name, "method": method, "backend": backend,
                "settings": dict(settings), "settings_str": settings_str(settings),
                "role": role, "scene_hash": case.scene_hash,
                "width": case.scene.camera.width, "height": case.scene.camera.height,
                "volume": "x".join(str(s) for s in reversed(case.medium.sigma_t.shape))
                if case.medium is not None else "",
                "device": self.device(backend), "versions": self.versions,
                "git_commit": self.commit, "preset": self.cfg.preset,
                "timestamp": time.strftime("%Y-%m-%dT%H:%M:%S")}

    # -- images
    def image_dir(self, scene: str) -> Path:
        return self.out / "images" / scene

    @staticmethod
    def file_stem(method: str, backend: str, settings: dict) -> str:
        s = settings_str(settings).replace(";", "_").replace("=", "")
        return f"{method}__{backend}__{s}".replace("/", "-").replace("-_", "_")

    def save(self, case: SceneCase, stem: str, image, row: dict, exposure: float,
             std=None, truth=None) -> None:
        """PNG (at ``exposure``) and NPY of ``image``, their paths put in ``row`` now
        and the files written by the writer thread (before ``row`` is stored),
        with the report's thumbnail and error map against ``truth``
        (:func:`bench.thumbnails.write_thumbnails`)."""
        if not self.cfg.images:
            return
        d = self.image_dir(case.name)
        row["image"] = str((d / f"{stem}.png").relative_to(self.out))
        row["npy"] = str((d / f"{stem}.npy").relative_to(self.out))
        row["thumb_exposure"] = exposure
        self.writer.put(self._write_images, row["key"], d / stem, image, exposure, std, truth)

    def _write_images(self, base: Path, image, exposure: float, std, truth) -> None:
        with self.clock.measure("images"):
            save_png(base.with_name(base.name + ".png"), image, exposure)
            npy = base.with_name(base.name + ".npy")
            save_npy(npy, np.asarray(image, dtype=np.float32))
            if std is not None:
                save_npy(base.with_name(base.name + ".std.npy"),
                         np.asarray(std, dtype=np.float32))
            write_thumbnails(npy, np.asarray(image, dtype=np.float32), truth, exposure)

    # -- the store
    def add(self, row: dict, write: bool = True) -> None:
        """Store a row, after every image queued before it is on disk.

        The writer thread stores it (a copy: the caller may go on changing
        ``row``), so that a killed bench never has a stored row without its
        images; a row whose images failed is stored as ``failed``. The meta's
        ``timing_running`` follows the clock with every row, so that an
        invocation killed before its end (a device lease running out) still
        leaves its wall, render and overhead times behind for the next one."""
        self.writer.put(self._add_now, ("row", row.get("key")), dict(row), write)

    def _add_now(self, row: dict, write: bool) -> None:
        error = self.writer.take_error(row.get("key"))  # its images' write
        if error and row.get("status") == "ok":
            row.update(status="failed", reason=f"images: {error}")
        with self._lock, self.clock.measure("store"):
            self.store.update_meta(timing_running=self.timing_entry())
            self.store.add(row, write=write)

    def flush(self) -> None:
        """Wait until every queued image and row is written."""
        self.writer.flush()

    def timing_entry(self) -> dict:
        """The clock's summary, with what ran: command, start time, devices."""
        return {**self.clock.summary(), "command": self.cfg.command,
                "started": self.started, "devices": sorted(set(self._devices.values()))}

    def record_timing(self, history: list) -> dict:
        """This invocation's times, finished (no longer ``timing_running``)."""
        self.flush()
        summary = self.timing_entry()
        self.store.meta.pop("timing_running", None)
        self.store.update_meta(timing=summary, timing_history=list(history) + [summary])
        return summary


class Writer:
    """A thread that runs queued writes one after another, in the order queued.

    ``put(fn, key, *args)`` queues ``fn(*args)``. A write that raises is kept
    under ``key``: :meth:`take_error` hands it to a later write of the same
    key (the row's own store write), and :meth:`flush` raises the first one
    nobody took.
    """

    def __init__(self):
        self._q: queue.Queue = queue.Queue()
        self._errors: dict = {}
        self._thread: Optional[threading.Thread] = None

    def put(self, fn: Callable, key, *args) -> None:
        if self._thread is None or not self._thread.is_alive():
            self._thread = threading.Thread(target=self._loop, name="bench-writer", daemon=True)
            self._thread.start()
        self._q.put((fn, key, args))

    def _loop(self) -> None:
        while True:
            fn, key, args = self._q.get()
            try:
                fn(*args)
            except BaseException as exc:  # noqa: BLE001 - reported by take_error / flush
                self._errors.setdefault(key, exc)
            finally:
                self._q.task_done()

    def take_error(self, key) -> Optional[str]:
        """The error of an earlier write of ``key`` (None if there was none)."""
        exc = self._errors.pop(key, None)
        return None if exc is None else f"{type(exc).__name__}: {exc}"

    def flush(self) -> None:
        """Wait for every queued write; raise a write's error that no row took."""
        if self._thread is not None:
            self._q.join()
        if self._errors:
            key, exc = next(iter(self._errors.items()))
            del self._errors[key]
            raise exc


def checked_image(image, scene, run) -> np.ndarray:
    """``image`` as float32 ``(H, W, 3)``, refused when its shape is wrong or a pixel
    is not finite."""
    image = np.asarray(image, dtype=np.float32)
    if image.shape != (scene.camera.height, scene.camera.width, 3):
        raise ValueError(f"{run.method} returned an image of shape {image.shape}")
    if not np.all(np.isfinite(image)):
        raise FloatingPointError(f"{run.method} on {run.backend} produced non-finite pixels")
    return image
