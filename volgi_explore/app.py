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

Starlette is imported when the app is made (:func:`make_app`), not when the
CLI starts: :class:`Explorer` answers in plain values, ``(status, object)``.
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


class Explorer:
    """The app's state and answers: the engine, the page token and the long
    polls' wake-up. Each handler returns ``(status, JSON object)``."""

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
        loop = self._loop
        if loop is not None and not loop.is_closed():
            try:
                loop.call_soon_threadsafe(self._pulse)
            except RuntimeError:        # closed meanwhile: the server is stopping
                pass

    def _pulse(self) -> None:
        ev, self._event = self._event, asyncio.Event()
        if ev is not None:
            ev.set()

    async def startup(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._event = asyncio.Event()

    def refuse(self, headers) -> Optional[tuple[int, dict]]:
        """Why a changing request is refused (None: it is not)."""
        if headers.get("x-volgi-token") != self.token:
            return 403, {"error": "volgi: error: missing or wrong X-Volgi-Token"}
        if not headers.get("content-type", "").startswith("application/json"):
            return 415, {"error": "volgi: error: expected application/json"}
        return None

    def page(self) -> str:
        html = resources.files("volgi_explore").joinpath("static/index.html").read_text("utf-8")
        return html.replace("__VOLGI_TOKEN__", self.token)

    def new_session(self) -> tuple[int, dict]:
        return 200, {"id": self.engine.new_session(self.token[:6]).id}

    def options(self) -> tuple[int, dict]:
        book: SceneBook = self.engine.book
        scenes = {}
        for name in book.names():
            try:
                scenes[name] = dict(defaults=scene_defaults(book.load(name)), error=None)
            except ValueError as exc:
                scenes[name] = dict(defaults=None, error=f"volgi: error: {exc}")
        methods = [dict(name=m.name, summary=m.summary, kind=m.kind, backends=list(m.backends),
                        knobs=[k for k in KNOBS if k in m.sweep]) for m in METHODS.values()]
        truth = self.engine.truth
        return 200, dict(scenes=scenes, methods=methods, backends=list(BACKENDS), sizes=SIZES,
                         knobs=KNOBS, default_scene=self.default_scene,
                         default_backend=self.default_backend, default_size=self.size,
                         bench=self.bench_rows is not None, heat_range=HEAT_RANGE,
                         heat_label=HEAT_LABEL, colour_bar=colour_bar_url(),
                         truth=dict(target_spp=truth.target_spp, target_error=truth.target_error,
                                    backend=truth.backend))

    def submit(self, body) -> tuple[int, dict]:
        try:
            sid, seq, settings = body["session"], int(body["seq"]), body["settings"]
            return 200, {"accepted": self.engine.submit(sid, seq, settings)}
        except (ValueError, KeyError, TypeError) as exc:
            return 400, {"error": f"volgi: error: request: {exc}"}

    def _session(self, sid):
        try:
            return self.engine.session(sid)
        except KeyError:
            return None

    async def view(self, sid, after: int, has_truth: str = "") -> tuple[int, Optional[dict]]:
        """The session's view once its version passes ``after`` (204 after
        :data:`POLL_SECONDS` without one); without its truth image where the
        page has that one already (``has_truth``, the view's ``truth_id``: a
        512^2 image is 1.4 MB of JSON a view)."""
        s = self._session(sid)
        if s is None:
            return 404, {"error": "volgi: error: session: unknown (reload the page)"}
        loop = asyncio.get_running_loop()
        deadline = loop.time() + POLL_SECONDS
        while True:
            ev = self._event            # taken before the check: a pulse after it sets ev
            if s.version > after:
                view = s.view
                if has_truth and view.get("truth_id") == has_truth:
                    view = dict(view, truth=None, truth_kept=True)
                return 200, view
            remaining = deadline - loop.time()
            if remaining <= 0:
                return 204, None
            try:
                await asyncio.wait_for(ev.wait(), remaining)
            except asyncio.TimeoutError:
                pass

    def stats(self, sid) -> tuple[int, dict]:
        s = self._session(sid)
        return (200, s.stats()) if s is not None else (404, {"error": "unknown session"})

    def truth_npy(self, sid) -> tuple[int, object]:
        """The session's truth as ``.npy`` bytes (with its spp), or an error."""
        s = self._session(sid)
        if s is None or s.frame is None:
            return 404, {"error": "volgi: error: no view yet"}
        image, progress = self.engine.truth.snapshot(s.frame.truth)
        if image is None:
            return 404, {"error": "volgi: error: no truth samples yet"}
        buf = io.BytesIO()
        np.save(buf, image)
        return 200, (buf.getvalue(), progress["spp"])

    def pareto(self, name: str) -> tuple[int, dict]:
        if self.bench_rows is None:
            return 200, {"points": [], "note": "no --bench folder"}
        stem = Path(name).stem if name.endswith(".toml") else name
        return 200, dict(points=pareto_points(self.bench_rows, stem), scene=stem,
                         folder=str(self.bench_dir))


def make_app(e: Explorer, allowed_hosts=None):
    """The Starlette app serving ``e``."""
    from starlette.applications import Starlette
    from starlette.middleware import Middleware
    from starlette.middleware.trustedhost import TrustedHostMiddleware
    from starlette.responses import HTMLResponse, JSONResponse, Response
    from starlette.routing import Mount, Route
    from starlette.staticfiles import StaticFiles

    def answer(status, obj):
        if status == 204:
            return Response(status_code=204)
        return JSONResponse(_finite(obj), status_code=status)

    async def page(request):
        return HTMLResponse(e.page())

    async def session(request):
        return answer(*(e.refuse(request.headers) or e.new_session()))

    async def options(request):
        return answer(*e.options())

    async def render(request):
        refused = e.refuse(request.headers)
        if refused:
            return answer(*refused)
        try:
            body = await request.json()
        except ValueError as exc:
            return answer(400, {"error": f"volgi: error: request: {exc}"})
        return answer(*e.submit(body))

    async def view(request):
        q = request.query_params
        try:
            after = int(q.get("after", "0"))
        except ValueError:
            return answer(400, {"error": "volgi: error: after: expected an integer"})
        return answer(*(await e.view(q.get("session"), after, q.get("truth", ""))))

    async def stats(request):
        return answer(*e.stats(request.query_params.get("session")))

    async def truth(request):
        status, out = e.truth_npy(request.query_params.get("session"))
        if status != 200:
            return answer(status, out)
        return Response(out[0], media_type="application/octet-stream",
                        headers={"X-Truth-Spp": str(out[1])})

    async def pareto(request):
        return answer(*e.pareto(request.query_params.get("scene", "")))

    @contextlib.asynccontextmanager
    async def lifespan(app):
        await e.startup()
        yield
        e._loop = None

    routes = [
        Route("/", page), Route("/api/session", session, methods=["POST"]),
        Route("/api/options", options), Route("/api/render", render, methods=["POST"]),
        Route("/api/view", view), Route("/api/stats", stats),
        Route("/api/truth.npy", truth), Route("/api/pareto", pareto),
        Mount("/static", StaticFiles(packages=[("volgi_explore", "static")]), name="static"),
        Mount("/bench-assets", StaticFiles(packages=[("bench", "html")]), name="bench"),
    ]
    middleware = [Middleware(TrustedHostMiddleware,
                             allowed_hosts=allowed_hosts or LOOPBACK_HOSTS)]
    return Starlette(routes=routes, middleware=middleware, lifespan=lifespan)
