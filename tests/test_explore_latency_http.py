"""``python -m volgi_explore.latency_http``: the explorer driven over HTTP, no browser.

A real server on a free port, a tiny image: each move's view is the one of its
own request (the client waits for its ``seq``), and the JSON record holds the
moves asked for with positive latencies no shorter than their own renders.
"""
from __future__ import annotations

import json

from volgi_explore import latency_http


def test_latency_http_records_each_move(tmp_path):
    out = tmp_path / "lat.json"
    assert latency_http.main(["--backend", "numpy", "--size", "16", "--slices", "8",
                              "--methods", "shadowed", "--moves", "3", "--warm", "1",
                              "--pause", "0", "--out", str(out)]) == 0
    rec = json.loads(out.read_text())
    (r,) = rec["results"]
    assert r["method"] == "shadowed" and r["moves"] == 3 and rec["client"].startswith("urllib")
    assert 0 < r["render_ms_median"] <= r["latency_ms"]["median"] <= r["latency_ms"]["max"]


def test_client_waits_for_the_view_of_its_own_request():
    """Each move returns the view of the request just posted: its seq, and the
    light elevation that request asked for (the server's own view of it)."""
    from volgi_explore.cli import Server

    srv = Server("cloud", "numpy", port=0, size=16).start()
    try:
        c = latency_http.Client(srv.url.rstrip("/"), srv.explorer.token, "cloud", "numpy", 16)
        for el in (12.0, 34.0, 56.0):
            v = c.move("shadowed", 8, el)
            assert v["seq"] == c.seq and v["light"]["elevation"] == el
    finally:
        srv.stop()
