"""What the bench records about each row, and where it goes.

A :class:`Recorder` owns the :class:`~bench.store.ResultStore` of a run and the
:class:`~bench.timing.Clock` that splits its wall time: it starts a row with
everything that says where it ran (:func:`Recorder.base_row`: key, settings,
device, library versions, commit), saves its image (PNG for the eye, NPY for
the scores) and stores it. The runner (:mod:`bench.runner`) decides what to
render; the recorder only writes down what happened.
"""
from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np

from volgi.imageio import save_npy, save_png

from .config import BenchConfig, SceneCase
from .environment import cpu_name, cuda_backend_of, device_name, git_commit, library_versions
from .store import ResultStore, row_key, settings_str
from .timing import Clock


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
             std=None) -> None:
        """PNG (at ``exposure``) and NPY of ``image``, their paths put in ``row``."""
        if not self.cfg.images:
            return
        with self.clock.measure("images"):
            d = self.image_dir(case.name)
            row["image"] = str(save_png(d / f"{stem}.png", image, exposure).relative_to(self.out))
            row["npy"] = str(save_npy(d / f"{stem}.npy", image.astype(np.float32))
                             .relative_to(self.out))
            if std is not None:
                save_npy(d / f"{stem}.std.npy", std.astype(np.float32))

    # -- the store
    def add(self, row: dict, write: bool = True) -> None:
        """Store a row (the scoring thread and the main thread share the store).

        The meta's ``timing_running`` follows the clock with every row, so that
        an invocation killed before its end (a device lease running out) still
        leaves its wall, render and overhead times behind for the next one."""
        with self._lock, self.clock.measure("store"):
            self.store.update_meta(timing_running=self.timing_entry())
            self.store.add(row, write=write)

    def timing_entry(self) -> dict:
        """The clock's summary, with what ran: command, start time, devices."""
        return {**self.clock.summary(), "command": self.cfg.command,
                "started": self.started, "devices": sorted(set(self._devices.values()))}

    def record_timing(self, history: list) -> dict:
        """This invocation's times, finished (no longer ``timing_running``)."""
        summary = self.timing_entry()
        self.store.meta.pop("timing_running", None)
        self.store.update_meta(timing=summary, timing_history=list(history) + [summary])
        return summary
