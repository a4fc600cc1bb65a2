"""The explorer's latency where there is no browser: from a posted light
setting to its view arriving over HTTP.

:mod:`volgi_explore.latency_bench` times slider to screen in Chromium. A lent
GPU machine has no browser, so this client does what the page does, without
the page: it posts each new light elevation to ``/api/render`` and long-polls
``/api/view`` until the view of that request arrives (its image already encoded
as a PNG data URL). What it leaves out is the browser's own part, the decode
and paint of that PNG (a few milliseconds at 512^2). The truth converges in its
background process meanwhile, as it does for a user.

    python -m volgi_explore.latency_http --backend warp-cuda --size 512 --slices 256 \\
        --methods shadowed multiple --moves 30 --out DIR/explore_http.json
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
import urllib.request
from pathlib import Path

from measure.environment import run_record
from volgi.imageio import write_text_atomic

from .cli import Server


def _call(base: str, path: str, body=None, token: str = ""):
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(base + path, data=data, method="POST" if data else "GET",
                                 headers={"Content-Type": "application/json",
                                          "X-Volgi-Token": token})
    with urllib.request.urlopen(req, timeout=600) as r:
        return r.status, (json.loads(r.read()) if r.status == 200 else None)


class Client:
    """One session of the page, driven from Python."""

    def __init__(self, base: str, token: str, scene: str, backend: str, size: int):
        self.base, self.token, self.scene, self.backend, self.size = base, token, scene, backend, size
        self.sid = _call(base, "/api/session", {}, token)[1]["id"]
        self.seq, self.version, self.truth_id = 0, 0, ""

    def move(self, method: str, slices: int, elevation: float) -> dict:
        """Post one setting and wait for its view; returns the view."""
        self.seq += 1
        settings = dict(scene=self.scene, method=method, backend=self.backend, size=self.size,
                        light=dict(azimuth=30.0, elevation=elevation), orbit=None,
                        exposure=None, slices=slices)
        _call(self.base, "/api/render", dict(session=self.sid, seq=self.seq, settings=settings),
              self.token)
        while True:
            status, view = _call(self.base, f"/api/view?session={self.sid}&after={self.version}"
                                            f"&truth={self.truth_id}")
            if status != 200:
                continue
            self.version = view["version"]
            if not view.get("truth_kept"):      # as the page: it keeps the truth it has
                self.truth_id = view.get("truth_id") or ""
            if view.get("error"):
                raise RuntimeError(view["error"])
            if view.get("seq") == self.seq:
                return view


def measure(client: Client, method: str, slices: int, moves: int, warm: int,
            pause_s: float) -> dict:
    lat, frames = [], []
    for i in range(warm + moves):
        t0 = time.perf_counter()
        view = client.move(method, slices, 20.0 + (i % 40))
        if i >= warm:
            lat.append((time.perf_counter() - t0) * 1e3)
            frames.append(view["frame_ms"])
        time.sleep(pause_s)
    q = statistics.quantiles(lat, n=10)
    return dict(method=method, slices=slices, moves=len(lat),
                latency_ms=dict(median=statistics.median(lat), p10=q[0], p90=q[-1],
                                min=min(lat), max=max(lat)),
                render_ms_median=statistics.median(frames))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m volgi_explore.latency_http",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default="cloud")
    ap.add_argument("--backend", default="warp-cuda")
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--slices", type=int, default=256)
    ap.add_argument("--methods", nargs="+", default=["shadowed", "multiple"])
    ap.add_argument("--moves", type=int, default=30)
    ap.add_argument("--warm", type=int, default=3, help="moves not counted (compiles, caches)")
    ap.add_argument("--pause", type=float, default=0.1, help="seconds between moves")
    ap.add_argument("--out", type=Path, help="write the figures as JSON here")
    args = ap.parse_args(argv)
    srv = Server(args.scene, args.backend, port=0, size=args.size).start()
    try:
        client = Client(srv.url.rstrip("/"), srv.explorer.token, args.scene, args.backend,
                        args.size)
        results = [measure(client, m, args.slices, args.moves, args.warm, args.pause)
                   for m in args.methods]
    finally:
        srv.stop()
    for r in results:
        la = r["latency_ms"]
        print(f"{args.scene} {r['method']} {args.backend} {args.size}^2 {r['slices']} slices: "
              f"setting to view over HTTP median {la['median']:.1f} ms (p10 {la['p10']:.1f}, "
              f"p90 {la['p90']:.1f}; {r['moves']} moves), render median "
              f"{r['render_ms_median']:.1f} ms")
    if args.out:
        record = dict(run_record("volgi_explore.latency_http", argv), scene=args.scene,
                      backend=args.backend, size=args.size, client="urllib, no browser",
                      results=results)
        write_text_atomic(args.out, json.dumps(record, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
