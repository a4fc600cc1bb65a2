"""The web app: a Starlette ASGI app in front of the :class:`~.engine.Engine`.

The page (``static/``) and the plot shared with ``report.html``
(``bench/html/``) are served from the installed packages; nothing is fetched
from the network. Requests that change anything are JSON ``POST`` s carrying
the page's token in ``X-Volgi-Token``: another site's page cannot send those
(a custom header needs a CORS pre-flight, which this app never grants), and
the ``Host`` header must name this machine (no DNS rebinding). The app reads
scene files only when a setting names one (the engine's
:class:`~.settings.SceneBook`) and runs no shell.

Routes: ``/`` the page; ``POST /api/session`` a tab's session; ``GET
/api/options`` scenes, methods (the registry), backends; ``POST /api/render``
a tab's new setting; ``GET /api/view`` the tab's view once newer than
``after`` (long poll); ``GET /api/stats`` its render log; ``GET
/api/truth.npy`` its truth image; ``GET /api/pareto`` the bench folder's points
for a scene.
"""
from __future__ import annotations

import asyncio
import contextlib
import io
import math
import secrets
from importlib import resources
from pathlib import Path
from typing import Optional

import numpy as np
from starlette.applications import Starlette
from starlette.middleware import Middleware
from starlette.middleware.trustedhost import TrustedHostMiddleware
from starlette.requests import Request
from starlette.responses import HTMLResponse, JSONResponse, Response
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles

from bench.contact import HEAT_LABEL, HEAT_RANGE
from bench.report_html import load_rows, pareto_points
from volgi.registry import BACKENDS, METHODS

from .display import colour_bar_url
from .engine import Engine
from .settings import KNOBS, SIZES, SceneBook, scene_defaults

#: Seconds a long poll waits for a newer view.
POLL_SECONDS = 15.0
LOOPBACK_HOSTS = ["127.0.0.1", "localhost", "::1", "[::1]"]


def _finite(obj):
    """``obj`` with non-finite floats as None (JSON has no inf or NaN)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def _json(obj, status: int = 200) -> JSONResponse:
    return JSONResponse(_finite(obj), status_code=status)


class Explorer:
    """The app's state: the engine, the page token and the long polls' wake-up."""

    def __init__(self, engine: Engine, default_scene: str, default_backend: str,
                 bench_dir: Optional[Path] = None, size: int = 128):
        self.engine, self.token = engine, secrets.token_urlsafe(16)
        self.default_scene, self.default_backend = default_scene, default_backend
        self.size = size
        self.bench_rows = load_rows(bench_dir) if bench_dir is not None else None
        self.bench_dir = bench_dir
        self._event: Optional[asyncio.Event] = None
        self._loop: Optional[asyncio.AbstractEventLoop] = None
        engine.notify = self._notify

    def _notify(self) -> None:
        if self._loop is not None:
            self._loop.call_soon_threadsafe(self._pulse)

    def _pulse(self) -> None:
        ev, self._event = self._event, asyncio.Event()
        if ev is not None:
            ev.set()

    async def startup(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._event = asyncio.Event()

    def _check(self, request: Request) -> Optional[Response]:
        if request.headers.get("x-volgi-token") != self.token:
            return _json({"error": "volgi: error: missing or wrong X-Volgi-Token"}, 403)
        if not request.headers.get("content-type", "").startswith("application/json"):
            return _json({"error": "volgi: error: expected application/json"}, 415)
        return None

    async def page(self, request: Request) -> Response:
        html = resources.files("volgi_explore").joinpath("static/index.html").read_text("utf-8")
        return HTMLResponse(html.replace("__VOLGI_TOKEN__", self.token))

    async def new_session(self, request: Request) -> Response:
        return self._check(request) or _json({"id": self.engine.new_session(self.token[:6]).id})

    async def options(self, request: Request) -> Response:
        book: SceneBook = self.engine.book
        scenes = {}
        for name in book.names():
            try:
                scenes[name] = dict(defaults=scene_defaults(book.load(name)), error=None)
            except ValueError as exc:
                scenes[name] = dict(defaults=None, error=f"volgi: error: {exc}")
        methods = [dict(name=m.name, summary=m.summary, kind=m.kind, backends=list(m.backends),
                        knobs=[k for k in KNOBS if k in m.sweep]) for m in METHODS.values()]
        return _json(dict(scenes=scenes, methods=methods, backends=list(BACKENDS), sizes=SIZES,
                          knobs=KNOBS, default_scene=self.default_scene,
                          default_backend=self.default_backend, default_size=self.size,
                          bench=self.bench_rows is not None, heat_range=HEAT_RANGE,
                          heat_label=HEAT_LABEL, colour_bar=colour_bar_url(),
                          truth=dict(target_spp=self.engine.truth.target_spp,
                                     target_error=self.engine.truth.target_error,
                                     backend=self.engine.truth.backend)))

    async def submit(self, request: Request) -> Response:
        bad = self._check(request)
        if bad:
            return bad
        try:
            body = await request.json()
            sid, seq, settings = body["session"], int(body["seq"]), body["settings"]
            accepted = self.engine.submit(sid, seq, settings)
        except (ValueError, KeyError, TypeError) as exc:
            return _json({"error": f"volgi: error: request: {exc}"}, 400)
        return _json({"accepted": accepted})

    def _session(self, request: Request):
        try:
            return self.engine.session(request.query_params["session"])
        except KeyError:
            return None

    async def view(self, request: Request) -> Response:
        s = self._session(request)
        if s is None:
            return _json({"error": "volgi: error: session: unknown (reload the page)"}, 404)
        after = int(request.query_params.get("after", "0"))
        loop = asyncio.get_running_loop()
        deadline = loop.time() + POLL_SECONDS
        while True:
            ev = self._event            # taken before the check: a pulse after it sets ev
            if s.version > after:
                return _json(s.view)
            remaining = deadline - loop.time()
            if remaining <= 0:
                return Response(status_code=204)
            try:
                await asyncio.wait_for(ev.wait(), remaining)
            except asyncio.TimeoutError:
                pass

    async def stats(self, request: Request) -> Response:
        s = self._session(request)
        return _json(s.stats()) if s is not None else _json({"error": "unknown session"}, 404)

    async def truth_npy(self, request: Request) -> Response:
        s = self._session(request)
        if s is None or s.frame is None:
            return _json({"error": "volgi: error: no view yet"}, 404)
        image, progress = self.engine.truth.snapshot(s.frame.truth)
        if image is None:
            return _json({"error": "volgi: error: no truth samples yet"}, 404)
        buf = io.BytesIO()
        np.save(buf, image)
        return Response(buf.getvalue(), media_type="application/octet-stream",
                        headers={"X-Truth-Spp": str(progress["spp"])})

    async def pareto(self, request: Request) -> Response:
        if self.bench_rows is None:
            return _json({"points": [], "note": "no --bench folder"})
        name = request.query_params.get("scene", "")
        stem = Path(name).stem if name.endswith(".toml") else name
        return _json(dict(points=pareto_points(self.bench_rows, stem), scene=stem,
                          folder=str(self.bench_dir)))


def make_app(explorer: Explorer, allowed_hosts=None) -> Starlette:
    e = explorer
    routes = [
        Route("/", e.page),
        Route("/api/session", e.new_session, methods=["POST"]),
        Route("/api/options", e.options),
        Route("/api/render", e.submit, methods=["POST"]),
        Route("/api/view", e.view),
        Route("/api/stats", e.stats),
        Route("/api/truth.npy", e.truth_npy),
        Route("/api/pareto", e.pareto),
        Mount("/static", StaticFiles(packages=[("volgi_explore", "static")]), name="static"),
        Mount("/bench-assets", StaticFiles(packages=[("bench", "html")]), name="bench"),
    ]
    middleware = [Middleware(TrustedHostMiddleware,
                             allowed_hosts=allowed_hosts or LOOPBACK_HOSTS)]

    @contextlib.asynccontextmanager
    async def lifespan(app):
        await e.startup()
        yield

    return Starlette(routes=routes, middleware=middleware, lifespan=lifespan)
