"""Where the page spends its part of the explorer's latency (issue 26): a probe in Chromium.

`env -u OPENBLAS_CORETYPE python -m volgi_explore.page_probe [SIZE]` (default 512):
`volgi explore` on warp-cpu (cloud, `shadowed`, 64 slices), 12 light moves; a script
put into the page before it loads wraps `fetch` to stamp each posted setting, each
view's headers and its parsed body; with the page's own slider-to-screen times it
splits a move into the server's part, the view's body and parse, and parse to
painted (the images' decode and the two animation frames the page waits for).
"""
import shutil
import statistics
import sys
import time

from .cli import Server
from .latency_bench import _set, _wait

INIT = """
window.__probe = [];
const _f = window.fetch;
window.fetch = function(url, opts) {
  const t0 = performance.now();
  return _f(url, opts).then(r => {
    if (String(url).startsWith('/api/render')) { window.__probe.push({post: t0, seq: JSON.parse(opts.body).seq}); }
    if (String(url).startsWith('/api/view')) {
      const t1 = performance.now();
      const j = r.json.bind(r);
      r.json = () => j().then(v => { window.__probe.push({t0, t1, t2: performance.now(), seq: v.seq, len: JSON.stringify(v).length}); return v; });
    }
    return r;
  });
};
"""
def main() -> None:
    from playwright.sync_api import sync_playwright

    size = int(sys.argv[1]) if len(sys.argv) > 1 else 512
    srv = Server("cloud", "warp-cpu", port=0, size=size).start()
    try:
        with sync_playwright() as p:
            b = p.chromium.launch(executable_path=shutil.which("chromium"), args=["--no-sandbox"])
            page = b.new_page(viewport={"width": 1300, "height": 950})
            page.add_init_script(INIT)
            page.goto(srv.url)
            _wait(page)
            _set(page, "method", "shadowed")
            _wait(page)
            _set(page, "slices", 64)
            _wait(page)
            page.focus("#light-el")
            report(page, moves(page, 12))
            b.close()
    finally:
        srv.stop()


def moves(page, n: int) -> list:
    """``[(seq, slider-to-screen ms), ...]`` of ``n`` light moves."""
    shown = []
    for _ in range(n):
        page.keyboard.press("ArrowUp")
        _wait(page)
        shown.append(page.evaluate("() => [volgiState.shownSeq, "
                                   "volgiState.latencies[volgiState.latencies.length - 1]]"))
        time.sleep(0.3)
    return shown


def report(page, shown: list) -> None:
    probe = page.evaluate("() => window.__probe")
    posts = {q["seq"]: q["post"] for q in probe if "post" in q}
    views = {}
    for q in probe:             # a seq's first view: later ones are redraws (the truth moved on)
        if "t2" in q:
            views.setdefault(q["seq"], q)
    rows = [(views[sq]["t1"] - posts[sq], views[sq]["t2"] - views[sq]["t1"],
             posts[sq] + lat - views[sq]["t2"], views[sq]["len"])
            for sq, lat in shown if sq in posts and sq in views]
    print("slider to screen median", round(statistics.median(lat for _, lat in shown), 1), "ms")
    for name, k in (("post to view headers", 0), ("view body + parse", 1),
                    ("parse to painted", 2)):
        print(name, round(statistics.median(r[k] for r in rows), 1), "ms")
    print("view JSON characters", rows[-1][3], "(", len(rows), "moves matched )")


if __name__ == "__main__":
    main()
