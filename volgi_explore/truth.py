"""The truth for the page's view: the path tracer, converging in the background.

Each view (the scene with its camera and light; not the method or its knobs)
has one :class:`TruthJob`, cached by :func:`measure.reference_cache.scene_key`
of the truth's scene and the backend, the most recent :data:`KEEP` kept. A
thread feeds batches of the most recently asked-for unfinished job to a
separate process (``spawn``, at lower priority), which renders them with
``pathtrace`` through :func:`volgi.render.render`; the batches are merged by
:class:`~volgi_explore.accumulate.Accumulator` until ``target_spp`` samples or
its noise floor ``target_error`` (the relative L2 of its standard error).
Rendering in another process keeps the live render's thread free and its CPU
time first in line.
"""
from __future__ import annotations

import multiprocessing as mp
import os
import threading
import time
from collections import OrderedDict
from dataclasses import replace
from typing import Callable, Optional

from measure.reference_cache import scene_key
from volgi.render import render
from volgi.scene import Scene
from volgi.transfer_functions import prepare_medium

from .accumulate import Accumulator
from .errors import USER_ERRORS, error_line

#: Views whose truth is kept.
KEEP = 16
#: Seconds a batch should take, so a newer view's truth starts soon.
BATCH_SECONDS = 0.4
MIN_BATCH_SPP, MAX_BATCH_SPP = 2, 64
#: Seconds after a live request before the next truth batch starts: while the
#: user moves a control, the live render has the CPU to itself.
HOLD_SECONDS = 0.5


def truth_scene(scene: Scene, base: Scene) -> Scene:
    """``scene``'s view (camera, light) with ``base``'s own render settings and
    ``pathtrace``: what the truth of any method's view is."""
    return replace(scene, render=replace(base.render, method="pathtrace"))


class TruthJob:
    """The truth of one view: its samples so far, or why it failed."""

    def __init__(self, key: str, scene: Scene, target_spp: int, target_error: float):
        self.key, self.scene = key, scene
        self.target_spp, self.target_error = int(target_spp), float(target_error)
        self.acc = Accumulator()
        self.error: Optional[str] = None
        self.batches = 0
        self.seconds = 0.0
        self.asked = time.monotonic()

    @property
    def done(self) -> bool:
        return self.error is not None or self.acc.n >= self.target_spp or (
            self.acc.n >= 2 * MIN_BATCH_SPP and self.acc.noise <= self.target_error)

    def progress(self) -> dict:
        noise = self.acc.noise if self.acc.n else float("inf")
        return dict(spp=self.acc.n, target_spp=self.target_spp, target_error=self.target_error,
                    noise=noise if noise != float("inf") else None, done=self.done,
                    error=self.error, seconds=round(self.seconds, 2), batches=self.batches)


def _serve(conn, backend: str) -> None:
    """The truth process: render ``(scene, spp, seed)`` batches until told to stop."""
    try:
        os.nice(10)
    except OSError:
        pass
    media: dict = {}
    while True:
        try:
            msg = conn.recv()
        except EOFError:         # the server has gone
            return
        if msg is None:
            return
        scene, spp, seed = msg
        try:
            key = repr((scene.volume, scene.transfer, scene.medium))
            if key not in media:
                media.clear()
                media[key] = prepare_medium(scene)
            r = render(scene, "pathtrace", backend, medium=media[key], spp=spp, seed=seed)
            conn.send(("ok", r.image, r.std_error))
        except USER_ERRORS as exc:
            conn.send(("error", error_line(exc), None))


class TruthService:
    """Truth jobs and the thread and process that advance them."""

    def __init__(self, backend: str = "warp", target_spp: int = 1024, target_error: float = 0.02,
                 on_update: Optional[Callable[[TruthJob], None]] = None):
        self.backend = backend
        self.target_spp, self.target_error = int(target_spp), float(target_error)
        self.on_update = on_update or (lambda job: None)
        self.jobs: OrderedDict[str, TruthJob] = OrderedDict()
        self._cv = threading.Condition()
        self._stop = False
        self._hold_until = 0.0
        self._proc = self._conn = None
        self._thread = threading.Thread(target=self._loop, name="volgi-truth", daemon=True)

    def start(self) -> None:
        ctx = mp.get_context("spawn")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_serve, args=(child, self.backend), daemon=True,
                                 name="volgi-truth")
        self._proc.start()
        self._thread.start()

    def stop(self) -> None:
        with self._cv:
            self._stop = True
            self._cv.notify_all()
        if self._proc is not None:
            try:
                self._conn.send(None)
            except (OSError, ValueError):
                pass
            self._proc.join(timeout=5)
            if self._proc.is_alive():
                self._proc.terminate()

    def request(self, scene: Scene, base: Scene) -> TruthJob:
        """The job of ``scene``'s view, made or moved to the front."""
        ts = truth_scene(scene, base)
        key = f"{self.backend}:{scene_key(ts)}"
        with self._cv:
            job = self.jobs.get(key)
            if job is None:
                job = self.jobs[key] = TruthJob(key, ts, self.target_spp, self.target_error)
                while len(self.jobs) > KEEP:
                    self.jobs.popitem(last=False)
            self.jobs.move_to_end(key)
            job.asked = time.monotonic()
            self._cv.notify_all()
        return job

    def hold(self) -> None:
        """A live render was asked for: start no batch for :data:`HOLD_SECONDS`."""
        with self._cv:
            self._hold_until = time.monotonic() + HOLD_SECONDS

    def snapshot(self, job: TruthJob):
        """``(image or None, progress)`` of ``job``, consistent with each other."""
        with self._cv:
            return (job.acc.image if job.acc.n else None), job.progress()

    def _next(self) -> Optional[TruthJob]:
        todo = [j for j in self.jobs.values() if not j.done]
        return max(todo, key=lambda j: j.asked) if todo else None

    def _loop(self) -> None:
        spp = MIN_BATCH_SPP
        while True:
            with self._cv:
                while not self._stop and self._next() is None:
                    self._cv.wait()
                while not self._stop and time.monotonic() < self._hold_until:
                    self._cv.wait(max(0.001, self._hold_until - time.monotonic()))
                if self._stop:
                    return
                job = self._next()
                if job is None:
                    continue
            seed = int(job.scene.render.seed) + 7919 * (job.batches + 1)
            n = max(MIN_BATCH_SPP, min(spp, job.target_spp - job.acc.n))
            t0 = time.perf_counter()
            try:
                self._conn.send((job.scene, n, seed))
                status, image, std_error = self._conn.recv()
            except (EOFError, OSError) as exc:
                job.error = f"volgi: error: the truth process stopped ({exc or 'no reply'})"
                self.on_update(job)
                return
            dt = time.perf_counter() - t0
            with self._cv:
                job.seconds += dt
                job.batches += 1
                if status == "ok":
                    job.acc.add(image, std_error, n)
                else:
                    job.error = image
            self.on_update(job)
            per_spp = dt / n
            spp = int(min(MAX_BATCH_SPP, max(MIN_BATCH_SPP, BATCH_SECONDS / max(per_spp, 1e-6))))
