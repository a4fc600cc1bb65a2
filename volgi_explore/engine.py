"""The render worker: every tab's latest setting, rendered one at a time.

Each browser tab is a :class:`Session` with its own settings, last frame and
view; nothing a session holds is shared, and the caches they share (scenes,
media, truths) are keyed by content. A tab's new setting replaces the one it
had waiting: a setting that a newer one makes stale is dropped, never queued,
so after a burst of slider moves the next render is the last setting's.

One thread renders (the CPU backends and Warp's CPU device each use the cores
themselves, so two renders at once would only share them). Its order: a
waiting setting first (the tab that has waited longest), then redrawing the
error map of a tab whose truth has grown, then one more batch of a
progressive path tracer (its samples accumulate while the view is still).
"""
from __future__ import annotations

import itertools
import threading
import time
import traceback
from collections import OrderedDict, deque
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from gpu_warp.device import warp_device
from measure.metrics import exposure_for
from volgi.registry import BACKENDS
from volgi.render import render, resolve_backend
from volgi.transfer_functions import prepare_medium

from . import display
from .accumulate import Accumulator
from .errors import USER_ERRORS, error_line
from .settings import (KNOBS, SceneBook, Settings, build_scene, light_angles, orbit_angles,
                       parse_settings, scene_defaults)
from .truth import TruthJob, TruthService

#: Most tabs served at once; the longest idle beyond it is forgotten.
MAX_SESSIONS = 32
#: Media kept prepared (one per scene file).
KEEP_MEDIA = 4


@dataclass
class Request:
    seq: int
    raw: dict
    arrived: float


@dataclass
class Frame:
    """A session's last good render."""

    settings: Settings
    scene: object
    base: object
    acc: Optional[Accumulator]       # a path tracer's samples so far
    image: np.ndarray
    frame_ms: float
    truth: TruthJob
    seq: int
    batches: int = 0


@dataclass
class Session:
    id: str
    pending: Optional[Request] = None
    version: int = 0
    view: dict = field(default_factory=dict)
    frame: Optional[Frame] = None
    truth_dirty: bool = False
    last_seq: int = -1
    dropped: int = 0
    auto_exposure: dict = field(default_factory=dict)
    log: deque = field(default_factory=lambda: deque(maxlen=256))
    seen: float = field(default_factory=time.monotonic)

    def stats(self) -> dict:
        return dict(dropped=self.dropped, last_seq=self.last_seq, version=self.version,
                    log=list(self.log))


class Engine:
    """Sessions, the worker thread and the truth service."""

    def __init__(self, book: SceneBook, truth: TruthService, notify: Callable[[], None] = None):
        self.book, self.truth = book, truth
        self.notify = notify or (lambda: None)
        self.sessions: OrderedDict[str, Session] = OrderedDict()
        self._media: OrderedDict[str, object] = OrderedDict()
        self._truth_urls: OrderedDict[tuple, tuple] = OrderedDict()
        self._truth_count = 0
        self._displays: dict = {}
        self._truth_scales: OrderedDict[tuple, float] = OrderedDict()
        self._cv = threading.Condition()
        self._ids = itertools.count(1)
        self._stop = False
        self._thread = threading.Thread(target=self._loop, name="volgi-render", daemon=True)
        truth.on_update = self.truth_updated

    def start(self) -> None:
        self.truth.start()
        self._thread.start()

    def stop(self) -> None:
        with self._cv:
            self._stop = True
            self._cv.notify_all()
        self.truth.stop()

    # --- called from the web app ------------------------------------------
    def new_session(self, token: str) -> Session:
        with self._cv:
            sid = f"{token}-{next(self._ids)}"
            s = self.sessions[sid] = Session(sid)
            while len(self.sessions) > MAX_SESSIONS:
                self.sessions.popitem(last=False)
            return s

    def session(self, sid: str) -> Session:
        with self._cv:
            s = self.sessions.get(sid)
            if s is None:
                raise KeyError(sid)
            s.seen = time.monotonic()
            self.sessions.move_to_end(sid)
            return s

    def submit(self, sid: str, seq: int, raw: dict) -> bool:
        """Ask for ``raw`` in session ``sid``; False when a newer ``seq`` came first."""
        with self._cv:
            s = self.session(sid)
            if seq <= s.last_seq:
                return False
            now = time.monotonic()
            if s.pending is not None:
                s.dropped += 1
                s.log.append(dict(seq=s.pending.seq, arrived=s.pending.arrived, dropped=now))
            s.pending, s.last_seq = Request(seq, raw, now), seq
            self._cv.notify_all()
        self.truth.hold()
        return True

    def truth_updated(self, job: TruthJob) -> None:
        with self._cv:
            for s in self.sessions.values():
                if s.frame is not None and s.frame.truth is job:
                    s.truth_dirty = True
            self._cv.notify_all()

    # --- the worker ---------------------------------------------------------
    def _task(self):
        waiting = [s for s in self.sessions.values() if s.pending is not None]
        if waiting:
            s = min(waiting, key=lambda s: s.pending.arrived)
            req, s.pending = s.pending, None
            return self._render_request, s, req
        for s in self.sessions.values():
            if s.truth_dirty:
                s.truth_dirty = False
                return self._redraw, s, None
        for s in self.sessions.values():
            f = s.frame
            if f is not None and f.acc is not None and not self._converged(f):
                return self._more_samples, s, None
        return None

    def _converged(self, f: Frame) -> bool:
        t = self.truth
        return f.acc.n >= t.target_spp or (f.acc.n >= 4 and f.acc.noise <= t.target_error)

    def _loop(self) -> None:
        while True:
            with self._cv:
                task = self._task()
                while task is None and not self._stop:
                    self._cv.wait()
                    task = self._task()
                if self._stop:
                    return
            fn, s, arg = task
            try:
                fn(s, arg)
            except USER_ERRORS as exc:    # e.g. a path tracer's batch refused
                self._publish(s, dict(s.view, error=error_line(exc)))
            except Exception as exc:  # noqa: BLE001 - a bug must not stop the server
                traceback.print_exc()
                self._publish(s, dict(s.view, error=f"volgi: internal error: {exc}"))

    def _medium(self, scene):
        key = repr((scene.path, scene.volume, scene.transfer, scene.medium))
        if key not in self._media:
            self._media[key] = prepare_medium(scene)
            while len(self._media) > KEEP_MEDIA:
                self._media.popitem(last=False)
        self._media.move_to_end(key)
        return self._media[key]

    def _render_request(self, s: Session, req: Request) -> None:
        entry = dict(seq=req.seq, arrived=req.arrived, started=time.monotonic())
        try:
            st = parse_settings(req.raw)
            base = self.book.load(st.scene)
            f = s.frame
            if f is not None and f.settings.render_key() == st.render_key():
                f.settings, f.seq = st, req.seq          # the exposure alone changed
                entry["kind"] = "display"
            else:
                f = self._render(st, base, req.seq)
                entry["kind"] = "render"
            s.frame = f
            view = self._view(s, f)
        except USER_ERRORS as exc:
            entry["kind"] = "error"
            view = dict(s.view, error=error_line(exc), seq=req.seq)
        entry["finished"] = time.monotonic()
        s.log.append(entry)
        self._publish(s, view)

    def _render(self, st: Settings, base, seq: int) -> Frame:
        scene = build_scene(st, base)
        medium = self._medium(scene)
        t0 = time.perf_counter()
        result = render(scene, st.method, st.backend, medium=medium)
        ms = (time.perf_counter() - t0) * 1e3
        acc = None
        if result.std_error is not None:   # an unbiased estimate: more samples refine it
            acc = Accumulator()
            acc.add(result.image, result.std_error, scene.render.spp)
        truth = self.truth.request(scene, base)
        return Frame(st, scene, base, acc, result.image, ms, truth, seq)

    def _more_samples(self, s: Session, _) -> None:
        f = s.frame
        sc = f.scene
        f.batches += 1
        seed = int(sc.render.seed) + 104729 * f.batches
        try:
            r = render(sc, f.settings.method, f.settings.backend, medium=self._medium(sc),
                       seed=seed)
        except Exception:
            f.acc = None               # no more batches for this frame; the error is shown
            raise
        with self._cv:
            if s.frame is not f:       # a newer setting came meanwhile
                return
        f.acc.add(r.image, r.std_error, sc.render.spp)
        f.image = f.acc.image
        self._publish(s, self._view(s, f))

    def _redraw(self, s: Session, _) -> None:
        if s.frame is not None:
            self._publish(s, self._view(s, s.frame))

    def _view(self, s: Session, f: Frame) -> dict:
        st = f.settings
        auto = s.auto_exposure.setdefault(st.scene, exposure_for(f.image))
        exposure = st.exposure or auto
        truth, progress = self.truth.snapshot(f.truth)
        scale = self._truth_scale(f.truth, progress, truth)
        dd = self._device_display(st.backend)
        if dd is None:
            live = display.image_url(f.image, exposure)
            heat, rel = display.compare(f.image, truth, scale)
        else:
            live = dd.image_url(f.image, exposure)
            heat, rel = dd.compare(f.image, truth, scale, (f.truth.key, progress["spp"]))
        light = st.light or light_angles(f.scene)
        orbit = st.orbit or orbit_angles(f.scene)
        return dict(
            seq=f.seq, error=None, scene=st.scene, method=st.method, backend=st.backend,
            size=st.size, knobs={k: getattr(f.scene.render, k) for k in KNOBS},
            defaults=scene_defaults(f.base), exposure=exposure, auto_exposure=auto,
            light=dict(azimuth=light[0], elevation=light[1]),
            orbit=dict(azimuth=orbit[0], elevation=orbit[1]),
            live=live,
            **self._truth_fields(f.truth, progress, truth, exposure),
            heat=heat, rel_l2=rel, frame_ms=f.frame_ms,
            spp=None if f.acc is None else f.acc.n, truth_progress=progress)

    def _device_display(self, backend: str):
        """The display made on the device for a frame Warp rendered on CUDA
        (:class:`volgi_explore.display.DeviceDisplay`), None for the host's NumPy."""
        name = resolve_backend(backend)
        info = BACKENDS[name]
        if info.family != "warp" or info.device != "cuda":
            return None
        if name not in self._displays:
            self._displays[name] = display.DeviceDisplay(warp_device(name))
        return self._displays[name]

    def _truth_scale(self, job: TruthJob, progress: dict, image) -> Optional[float]:
        """The error map's scale, ``1 / L_99.5`` of the truth, once per truth state."""
        if image is None:
            return None
        return display.kept(self._truth_scales, (job.key, progress["spp"]),
                            lambda: exposure_for(image), MAX_SESSIONS)

    def _truth_fields(self, job: TruthJob, progress: dict, image, exposure: float) -> dict:
        """``truth`` (the truth's image, encoded once per truth state and exposure,
        not per live frame) and ``truth_id``, its name in this engine: a page
        that has that image says so and is sent the view without it
        (:meth:`volgi_explore.app.Explorer.view`)."""
        if image is None:
            return dict(truth=None, truth_id=None)
        def encode():
            self._truth_count += 1
            return display.image_url(image, exposure), f"t{self._truth_count}"

        url, tid = display.kept(self._truth_urls, (job.key, progress["spp"], exposure), encode,
                                MAX_SESSIONS)
        return dict(truth=url, truth_id=tid)

    def _publish(self, s: Session, view: dict) -> None:
        with self._cv:
            s.version += 1
            s.view = dict(view, version=s.version)
        self.notify()
