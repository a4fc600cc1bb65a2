"""The explorer's latency, measured in a real browser: from a moved light
slider to the new image on screen.

Starts ``volgi explore`` on a free port, opens it in headless Chromium
(Debian's ``chromium`` through Playwright), sets the method and the slice
count, then moves the light's elevation slider one step at a time, waiting
for each image: the page itself times each move, from the input event to the
frame after the new image is decoded (``volgiState.latencies``). The truth
converges in its background process meanwhile, as it does for a user.

    python -m volgi_explore.latency_bench --backend warp-cpu --size 128 --slices 64 \
        --methods shadowed multiple --moves 30 --out bench/results/explore_latency.json
"""
from __future__ import annotations

import argparse
import json
import shutil
import statistics
import sys
import time
from pathlib import Path

from measure.environment import run_record
from volgi.imageio import write_text_atomic

from .cli import Server

WAIT_MS = 600_000


def _set(page, element_id: str, value) -> None:
    page.evaluate("([id, v]) => { const e = document.getElementById(id); e.value = v;"
                  " e.dispatchEvent(new Event(e.tagName === 'SELECT' ? 'change' : 'input')); }",
                  [element_id, value])


def _wait(page) -> None:
    page.wait_for_function("() => volgiState.lastView && volgiState.shownSeq === volgiState.seq",
                           timeout=WAIT_MS)


def measure(page, method: str, slices: int, moves: int, warm: int, pause_s: float) -> dict:
    _set(page, "method", method)
    _wait(page)
    _set(page, "slices", slices)
    _wait(page)
    page.focus("#light-el")
    n0 = None
    frames = []
    for i in range(warm + moves):
        if i == warm:
            n0 = page.evaluate("() => volgiState.latencies.length")
        page.keyboard.press("ArrowUp" if (i // 20) % 2 == 0 else "ArrowDown")
        _wait(page)
        if i >= warm:
            frames.append(page.evaluate("() => volgiState.lastView.frame_ms"))
        time.sleep(pause_s)
    lat = page.evaluate("() => volgiState.latencies")[n0:]
    q = statistics.quantiles(lat, n=10)
    log = page.evaluate("() => fetch('/api/stats?session=' + volgiState.session)"
                        ".then(r => r.json()).then(s => s.log)")
    done = [e for e in log if e.get("kind") == "render"][-moves:]
    server = [(e["finished"] - e["arrived"]) * 1e3 for e in done]
    return dict(method=method, slices=slices, moves=len(lat),
                latency_ms=dict(median=statistics.median(lat), p10=q[0], p90=q[-1],
                                min=min(lat), max=max(lat)),
                render_ms_median=statistics.median(frames),
                server_ms_median=statistics.median(server),
                last_view=page.evaluate("() => ({method: volgiState.lastView.method, "
                                        "scene: volgiState.lastView.scene})"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m volgi_explore.latency_bench",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default="cloud")
    ap.add_argument("--backend", default="warp-cpu")
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--slices", type=int, default=64)
    ap.add_argument("--methods", nargs="+", default=["shadowed", "multiple"])
    ap.add_argument("--moves", type=int, default=30)
    ap.add_argument("--warm", type=int, default=3, help="moves not counted (compiles, caches)")
    ap.add_argument("--pause", type=float, default=0.2, help="seconds between moves")
    ap.add_argument("--out", type=Path, help="write the figures as JSON here")
    ap.add_argument("--bench", type=Path, help="a bench folder for the page's error-time plot")
    ap.add_argument("--screenshot", type=Path, help="after the moves, a PNG of the page here")
    ap.add_argument("--settle", type=float, default=60.0,
                    help="seconds the truth converges before the screenshot (default 60)")
    args = ap.parse_args(argv)
    from playwright.sync_api import sync_playwright

    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        print("latency_bench: no chromium on PATH (apt-get install chromium)", file=sys.stderr)
        return 2
    srv = Server(args.scene, args.backend, port=0, size=args.size, bench=args.bench).start()
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=exe, args=["--no-sandbox"])
            page = browser.new_page(viewport={"width": 1300, "height": 950})
            page.goto(srv.url)
            _wait(page)
            results = [measure(page, m, args.slices, args.moves, args.warm, args.pause)
                       for m in args.methods]
            if args.screenshot:
                time.sleep(args.settle)
                page.screenshot(path=str(args.screenshot), full_page=True)
            browser.close()
    finally:
        srv.stop()
    record = dict(run_record("volgi_explore.latency_bench", argv), scene=args.scene,
                  backend=args.backend, size=args.size, browser=exe, results=results)
    for r in results:
        la = r["latency_ms"]
        print(f"{args.scene} {r['method']} {args.backend} {args.size}^2 {r['slices']} slices: "
              f"slider to screen median {la['median']:.0f} ms (p10 {la['p10']:.0f}, p90 "
              f"{la['p90']:.0f}; {r['moves']} moves), render median {r['render_ms_median']:.0f} ms, "
              f"request to view on the server {r['server_ms_median']:.0f} ms")
    if args.out:
        write_text_atomic(args.out, json.dumps(record, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
