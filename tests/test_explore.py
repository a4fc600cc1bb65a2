"""``volgi explore`` in a real browser (headless Chromium, :mod:`tests.browser`).

One server for the module, on a tiny scene (32^2 pixels, 16 slices, a 32^2
light buffer; NumPy live, the truth 8 spp on Warp's CPU device). Each test
opens its own tab: a new session. Expected values: the relative L2 shown must
equal its definition, ``||test - truth|| / ||truth||`` written out here in
float64 (not :func:`measure.metrics.rel_l2`, which the page itself uses and so
cannot check), between the server's truth and the image ``volgi render`` writes
for the same setting.
"""
from __future__ import annotations

import json
import time
import urllib.error
import urllib.request

import numpy as np
import pytest

from volgi_cli.main import main
from tests.browser import PageLog, browser, screenshot_dir  # noqa: F401 - the fixture

TINY = """description = "explorer test: a small sphere"
[volume]
source = "sphere"
resolution = 24
[medium]
density_scale = 3.0
albedo = 0.9
phase = { type = "hg", g = 0.3 }
[light]
direction = [1.0, 0.0, 0.0]
irradiance = 2.0
[camera]
position = [0.0, 0.0, 4.0]
fov = 36.0
width = 32
height = 32
[render]
method = "shadowed"
slices = 16
light_buffer = 32
spp = 4
"""
WAIT_MS = 240_000     # a loaded 2-core machine; Warp's first compile of the path tracer


@pytest.fixture(scope="module")
def scene_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("explore") / "tiny.toml"
    p.write_text(TINY)
    return p


@pytest.fixture(scope="module")
def server(scene_file):
    from volgi_explore.cli import Server

    srv = Server(str(scene_file), backend="numpy", port=0, size=32, truth_spp=8,
                 truth_error=1e-9, truth_backend="warp-cpu").start()
    yield srv
    srv.stop()


@pytest.fixture
def tab(browser, server):  # noqa: F811 - the fixture
    t = PageLog(browser)
    t.page.goto(server.url)
    wait_shown(t.page)
    yield t
    t.close()


def wait_shown(page, timeout=WAIT_MS):
    """Until the newest setting sent is the one on screen."""
    page.wait_for_function("() => volgiState.lastView && volgiState.shownSeq === volgiState.seq",
                           timeout=timeout)


def last_view(page) -> dict:
    return page.evaluate("() => volgiState.lastView")


def press(page, selector: str, key: str, times: int = 1, gap_s: float = 0.0):
    page.focus(selector)
    for _ in range(times):
        page.keyboard.press(key)
        if gap_s:
            time.sleep(gap_s)


def get_json(server, path: str) -> dict:
    with urllib.request.urlopen(server.url.rstrip("/") + path, timeout=30) as r:
        return json.loads(r.read())


def test_page_loads_renders_and_light_slider_changes_image(tab, server):
    page = tab.page
    v0 = last_view(page)
    assert v0["error"] is None and v0["live"].startswith("data:image/bmp;base64,")
    assert page.is_visible("#live") and page.is_hidden("#error")
    # the browser decoded the BMP: the image has its pixels (0 wide if it failed)
    assert page.evaluate("document.getElementById('live').naturalWidth") > 0
    press(page, "#light-el", "ArrowUp", 10)        # the light rises 10 degrees
    wait_shown(page)
    v1 = last_view(page)
    assert v1["seq"] > v0["seq"] and v1["live"] != v0["live"]
    assert v1["light"]["elevation"] == pytest.approx(v0["light"]["elevation"] + 10)
    box = page.locator("#live").bounding_box()      # drag the image: the camera orbits
    x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.move(x, y)
    page.mouse.down()
    page.mouse.move(x + 40, y + 10, steps=4)
    page.mouse.up()
    wait_shown(page)
    v2 = last_view(page)
    assert v2["orbit"]["azimuth"] != pytest.approx(v1["orbit"]["azimuth"], abs=1)
    assert v2["live"] != v1["live"]
    page.screenshot(path=str(screenshot_dir() / "explore_page.png"))
    assert tab.errors == []
    # every asset came from this server (the installed packages), none from the network
    assert tab.requests and all(u.startswith(server.url) or u.startswith("data:")
                                for u in tab.requests)


def test_path_tracer_is_progressive(tab, server):
    """While the view is still, the live path tracer's batches (the scene's 4 spp)
    accumulate, up to the truth's sample count (8 here)."""
    page = tab.page
    page.select_option("#backend", "warp-cpu")
    page.select_option("#method", "pathtrace")
    wait_shown(page)
    assert last_view(page)["error"] is None and page.input_value("#spp") == "4"
    page.wait_for_function("() => volgiState.lastView.spp >= 8", timeout=WAIT_MS)
    sid = page.evaluate("() => volgiState.session")
    renders = [e for e in get_json(server, f"/api/stats?session={sid}")["log"]
               if e.get("kind") == "render"]
    assert last_view(page)["seq"] == renders[-1]["seq"]   # more samples, no new request


def test_rel_l2_shown_equals_cli_render(tab, server, scene_file, tmp_path):
    page = tab.page
    page.wait_for_function("() => volgiState.lastView.truth_done && volgiState.lastView.rel_l2",
                           timeout=WAIT_MS)
    shown = float(page.get_attribute("#rel-l2", "data-value"))
    sid = page.evaluate("() => volgiState.session")
    with urllib.request.urlopen(f"{server.url}api/truth.npy?session={sid}", timeout=30) as r:
        truth = np.load(__import__("io").BytesIO(r.read()))
    out = tmp_path / "cli.npy"
    assert main(["render", str(scene_file), "--backend", "numpy", "-q", "-o", str(out)]) == 0
    test = np.load(out).astype(np.float64)
    truth = truth.astype(np.float64)
    expected = float(np.sqrt(np.sum((test - truth) ** 2)) / np.sqrt(np.sum(truth ** 2)))
    assert 0.0 < expected < 1.0 and np.all(np.isfinite(test))
    assert shown == pytest.approx(expected, rel=1e-5, abs=1e-7)
    page.screenshot(path=str(screenshot_dir() / "explore_truth.png"))
    # the page keeps the truth it shows; a view it polls for leaves that image out
    assert page.evaluate("document.getElementById('truth').naturalWidth") > 0
    full = get_json(server, f"/api/view?session={sid}&after=0")
    assert full["truth"].startswith("data:image/") and full["truth_id"]
    kept = get_json(server, f"/api/view?session={sid}&after=0&truth={full['truth_id']}")
    assert kept["truth"] is None and kept["truth_kept"] and kept["live"] == full["live"]
    other = get_json(server, f"/api/view?session={sid}&after=0&truth=t0")
    assert other["truth"] == full["truth"] and not other.get("truth_kept")


def test_bad_scene_and_impossible_setting_show_the_error(tab, tmp_path):
    page = tab.page
    bad = tmp_path / "broken.toml"
    bad.write_text("[volume]\nsource = 'sphere'\nresolution = -4\n")
    page.fill("#scene-path", str(bad))
    page.click("#open-scene")
    page.wait_for_selector("#error:not([hidden])", timeout=WAIT_MS)
    text = page.inner_text("#error")
    assert text.startswith("volgi: error: ") and "broken.toml" in text and "\n" not in text
    page.screenshot(path=str(screenshot_dir() / "explore_error.png"))
    # an impossible setting, sent as the page sends its own
    page.evaluate("""() => { const S = volgiState, seq = ++S.seq;
        fetch('/api/render', {method: 'POST', headers: {'Content-Type': 'application/json',
          'X-Volgi-Token': document.body.dataset.token},
          body: JSON.stringify({session: S.session, seq: seq, settings: {scene: 'sphere',
            method: 'shadowed', backend: 'numpy', size: 32, slices: 2 ** 40}})}); }""")
    page.wait_for_function("() => volgiState.shownSeq === volgiState.seq", timeout=WAIT_MS)
    assert "slices" in page.inner_text("#error")
    # the server kept running: the first scene renders again
    page.select_option("#scene", index=page.evaluate(
        "() => Array.from(document.getElementById('scene').options).findIndex(o => o.value.endsWith('tiny.toml'))"))
    wait_shown(page)
    assert page.is_hidden("#error") and last_view(page)["error"] is None


def test_two_tabs_do_not_share_state(browser, server):  # noqa: F811 - the fixture
    ctx = browser.new_context()
    a, b = ctx.new_page(), ctx.new_page()
    for p in (a, b):
        p.goto(server.url)
        wait_shown(p)
    va = last_view(a)
    b.select_option("#method", "emission_absorption")
    press(b, "#light-az", "ArrowRight", 5)
    wait_shown(b)
    vb = last_view(b)
    assert vb["method"] == "emission_absorption" and vb["live"] != va["live"]
    press(a, "#light-az", "ArrowLeft", 1)              # a moves on from its own state
    wait_shown(a)
    va2 = last_view(a)
    assert va2["method"] == "shadowed" and a.evaluate("() => volgiState.session") != \
        b.evaluate("() => volgiState.session")
    assert last_view(b)["live"] == vb["live"]          # b untouched by a's render
    ctx.close()


def test_stale_renders_are_dropped_not_queued(tab, server):
    page = tab.page
    page.select_option("#size", "64")                   # slower renders: moves outpace them
    wait_shown(page)
    press(page, "#light-el", "ArrowDown", 20, gap_s=0.05)  # 20 moves in about 1 s
    last_seq = page.evaluate("() => volgiState.seq")
    wait_shown(page)
    assert last_view(page)["seq"] == last_seq
    sid = page.evaluate("() => volgiState.session")
    log = get_json(server, f"/api/stats?session={sid}")["log"]
    final = next(e for e in log if e["seq"] == last_seq and "started" in e)
    # after the last setting arrived, nothing older was started: no pile of stale renders
    assert [e["seq"] for e in log if "started" in e and e["started"] >= final["arrived"]] == \
        [last_seq]
    burst = [e for e in log if e["seq"] > last_seq - 20]
    rendered = [e for e in burst if "started" in e]
    dropped = [e for e in burst if "dropped" in e]
    assert len(rendered) + len(dropped) == 20
    frame_s = [e["finished"] - e["started"] for e in rendered]
    if min(frame_s) > 0.06:             # slower than the moves: some had to be dropped
        assert dropped
    latency = page.evaluate("() => volgiState.latencies[volgiState.latencies.length - 1]")
    print(f"\nexplore: 20 moves, {len(rendered)} rendered, {len(dropped)} dropped; the last "
          f"setting on screen {latency:.0f} ms after its move (frames {min(frame_s) * 1e3:.0f}-"
          f"{max(frame_s) * 1e3:.0f} ms, 64^2 numpy)")


def test_changes_need_the_page_token_and_a_loopback_host(server):
    """Another site's page cannot drive the server: no token, no change; a
    rebinding host name is refused outright."""
    def status(path, data=None, headers=None):
        req = urllib.request.Request(server.url.rstrip("/") + path, data=data,
                                     headers=headers or {}, method="POST" if data else "GET")
        try:
            with urllib.request.urlopen(req, timeout=30) as r:
                return r.status
        except urllib.error.HTTPError as e:
            return e.code

    body = json.dumps({"session": "x", "seq": 1, "settings": {}}).encode()
    assert status("/api/render", body, {"Content-Type": "application/json"}) == 403
    assert status("/api/session", b"{}", {"Content-Type": "text/plain",
                                          "X-Volgi-Token": server.explorer.token}) == 415
    assert status("/api/options", headers={"Host": "evil.example:80"}) == 400
    assert status("/api/options") == 200
