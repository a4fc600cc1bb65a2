"""``volgi explore [SCENE] [--backend B] [--port P] [--bench DIR] [--open]``.

:func:`add_parser` is the CLI's hook; :func:`serve` starts the page's server
(uvicorn) on 127.0.0.1 unless ``--host`` says otherwise, prints its URL and
runs until interrupted. The web stack is imported only when the command runs.
"""
from __future__ import annotations

import argparse
import socket
import threading
from pathlib import Path
from typing import Optional

from volgi.registry import BACKENDS

from .settings import SIZES, SceneBook

DEFAULT_HOST = "127.0.0.1"


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "explore", help="a live local web page: move the light, compare a method with the truth",
        description="Serve a local web page that renders SCENE live as the light, the camera "
                    "and the method's settings move, beside the path-traced truth of the same "
                    "view, the error map and (with --bench) the scene's error-time plot. "
                    "Binds 127.0.0.1 unless --host is given.")
    p.add_argument("scene", nargs="?", default="cloud",
                   help="built-in scene name or a .toml file (default cloud); others can be "
                        "picked on the page")
    p.add_argument("--backend", default="warp", choices=list(BACKENDS),
                   help="the live render's backend (default warp: CUDA if present, else CPU)")
    p.add_argument("--port", type=int, default=8765, help="TCP port (default 8765; 0: any free)")
    p.add_argument("--host", default=DEFAULT_HOST, help="address to bind (default 127.0.0.1)")
    p.add_argument("--bench", type=Path, help="a `volgi bench` folder: its error-time points")
    p.add_argument("--size", type=int, default=128, choices=SIZES, help="image side (default 128)")
    p.add_argument("--truth-spp", type=int, default=1024,
                   help="the truth's most samples per pixel (default 1024)")
    p.add_argument("--truth-error", type=float, default=0.02,
                   help="the truth stops once its noise floor (the relative L2 of its standard "
                        "error) is this low (default 0.02)")
    p.add_argument("--truth-backend", default="warp", choices=["warp", "warp-cpu", "warp-cuda"],
                   help="where the truth is path-traced (default warp)")
    p.add_argument("--open", action="store_true", help="open the page in the default browser")
    p.set_defaults(func=cmd_explore)
    return p


class Server:
    """The explorer's uvicorn server on a socket bound before it starts (so the
    URL is known, also for port 0), in this thread (:meth:`run`) or another
    (:meth:`start`)."""

    def __init__(self, scene: str = "cloud", backend: str = "warp", host: str = DEFAULT_HOST,
                 port: int = 0, bench: Optional[Path] = None, size: int = 128,
                 truth_spp: int = 1024, truth_error: float = 0.02, truth_backend: str = "warp"):
        import uvicorn

        # the page, the engine and the truth process load with the command, not with
        # `volgi --help` (they bring the bench's report code)
        from .app import Explorer, make_app
        from .engine import Engine
        from .truth import TruthService
        if bench is not None and not (Path(bench) / "results.json").is_file():
            raise ValueError(f"--bench: {bench}: expected a bench folder with results.json")
        if truth_spp < 2 or not truth_error > 0:
            raise ValueError("--truth-spp: expected at least 2 and --truth-error above 0, got "
                             f"{truth_spp} and {truth_error}")
        book = SceneBook([scene])
        book.load(scene)                     # a bad scene is refused before anything starts
        self.engine = Engine(book, TruthService(truth_backend, truth_spp, truth_error))
        self.explorer = Explorer(self.engine, book.add(scene), backend, bench, size)
        loopback = host in ("127.0.0.1", "localhost", "::1")
        app = make_app(self.explorer, None if loopback else ["*"])
        self.sock = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind((host, port))
        self.sock.listen(128)        # connections wait in the backlog until uvicorn serves
        self.host, self.port = host, self.sock.getsockname()[1]
        self.server = uvicorn.Server(uvicorn.Config(app, log_level="warning", access_log=False))
        self._thread: Optional[threading.Thread] = None

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    def run(self) -> None:
        self.engine.start()
        try:
            self.server.run(sockets=[self.sock])
        finally:
            self.engine.stop()

    def start(self) -> "Server":
        self._thread = threading.Thread(target=self.run, name="volgi-explore", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self.server.should_exit = True
        if self._thread is not None:
            self._thread.join(timeout=10)


def cmd_explore(args) -> int:
    srv = Server(args.scene, args.backend, args.host, args.port, args.bench, args.size,
                 args.truth_spp, args.truth_error, args.truth_backend)
    print(f"volgi explore: {srv.url} (Ctrl-C stops)", flush=True)
    if args.open:
        import webbrowser
        webbrowser.open(srv.url)
    srv.run()
    return 0
