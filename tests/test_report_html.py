"""``report.html``: written by every bench run, self-contained, and working in a
real browser opened from ``file://`` with every network request refused.

The bench folder is the one ``tests.test_bench``'s stand-in renderer makes
(closed-form images: rel L2 = slices^-2), so it is built in a second.
"""
from __future__ import annotations

import re

import pytest

from tests.browser import PageLog, browser, screenshot_dir  # noqa: F401 - the fixture
from tests.test_bench import _tiny_scene, fake_bench  # noqa: F401 - the fixture


@pytest.fixture
def bench_folder(fake_bench, tmp_path):  # noqa: F811 - the fixture
    from bench.runner import Bench, BenchConfig

    cfg = BenchConfig(out=tmp_path, scenes=[_tiny_scene()], methods=("fake_fast",),
                      backends=("numpy",), sweep={"slices": (8, 16, 32)}, repeat=1, ref_spp=4,
                      peers=(), progress=False)
    Bench(cfg).run()
    return tmp_path


def test_report_html(browser, bench_folder):  # noqa: F811 - the fixture
    """One bench run (about 20 s here) for both halves."""
    check_self_contained(bench_folder)
    check_in_browser(browser, bench_folder)


def check_self_contained(bench_folder):
    html = (bench_folder / "report.html").read_text(encoding="utf-8")
    assert (bench_folder / "report.md").exists()
    # nothing is loaded from anywhere: no src/href but data: URLs and in-page anchors
    refs = re.findall(r'(?:src|href)="([^"]*)"', html)
    assert refs and all(r.startswith("data:") or r.startswith("#") for r in refs)
    assert "<table id=\"results\"" in html and "contact_tiny" not in html  # embedded, not linked
    assert html.count("data:image/png;base64,") >= 4   # contact sheets, row images, error maps


def check_in_browser(browser, bench_folder):
    t = PageLog(browser)
    page = t.page
    asked = []

    def route(r):
        asked.append(r.request.url)
        return r.continue_() if r.request.url.startswith("file:") else r.abort()

    page.route("**/*", route)
    page.goto((bench_folder / "report.html").as_uri())
    assert all(u.startswith("file:") for u in asked)
    headers = page.locator("#results thead th")
    col = next(i for i in range(headers.count()) if headers.nth(i).inner_text().startswith("time median"))

    def column():
        return [c for c in page.eval_on_selector_all(
            f"#results tbody tr td:nth-child({col + 1})", "tds => tds.map(td => td.dataset.v)")]

    def numbers(vals):
        return [float(v) for v in vals if v]

    headers.nth(col).click()
    up = numbers(column())
    assert len(up) >= 3 and up == sorted(up)
    headers.nth(col).click()
    down = numbers(column())
    assert down == sorted(down, reverse=True)

    points = page.locator("#pareto-0 circle.point")
    assert points.count() >= 3
    points.nth(0).hover()
    page.wait_for_selector("#hover-0 img.row-image")
    assert page.get_attribute("#hover-0 img.row-image", "src").startswith("data:image/png")
    assert page.get_attribute("#hover-0 img.row-heat", "src").startswith("data:image/png")
    assert page.locator("#contact-0 img.sheet").count() == 1
    assert "git commit" in page.inner_text("#environment")
    page.screenshot(path=str(screenshot_dir() / "report_html.png"), full_page=True)
    assert t.errors == []
    t.close()


def test_writer_thumbnails_equal_the_reports_own(bench_folder):
    """The thumbnails and error maps the writer thread made beside the renders
    (:func:`bench.thumbnails.write_thumbnails`) are the PNGs the report would
    make itself from the row's NPY and the reference (the expected value: the
    same functions at report time, on a copy of the row without the files' mark)."""
    import numpy as np

    from bench.store import ResultStore
    from bench.thumbnails import row_images

    rows = [r for r in ResultStore(bench_folder).all_rows()
            if r.get("role") == "mode" and r.get("status") == "ok"]
    truth = np.load(bench_folder / "images" / rows[0]["scene"] / "ref_pathtrace.npy")
    assert rows and all((bench_folder / (r["npy"][:-4] + ".thumb.png")).is_file() for r in rows)
    for r in rows:
        e = r["thumb_exposure"]
        made = row_images(bench_folder, r, truth.astype(np.float64), e)
        fresh = row_images(bench_folder, {**r, "thumb_exposure": None}, truth.astype(np.float64), e)
        assert set(made) == {"image", "heat"} and made == fresh
