"""Which method for a budget (:mod:`bench.recommend`): the rules on rows whose
answers follow from their numbers, the section both reports open with, and
``report.html`` driven in headless Chromium (skipped, saying why, where there
is none: ``tests/browser.py``).
"""
from __future__ import annotations

import json

import pytest

from tests.browser import PageLog, browser, screenshot_dir  # noqa: F401 - the fixture

FLOOR = 0.01    # the reference's noise floor: resolves 5 % and up (2 f = 2 %), not 1 %


def _row(method, role, ms, err, settings, **kw):
    s = ";".join(f"{k}={v}" for k, v in settings.items())
    return dict(key=f"{method}-{s}", scene="s", method=method, backend="warp-cpu", role=role,
                status="ok", settings=settings, settings_str=s, time_median=ms / 1e3,
                time_min=ms / 1e3, time_max=ms / 1e3, pt_rel_l2=err, device="a CPU", **kw)


def rows():
    """A truth at floor 0.01; answers by construction: 5 % the rival at 64 spp,
    10 % the rival at 16 spp (faster than diffusion), 20 % shadowed at 32 slices.
    ``shadowed`` is close to single scattering (0.011) and far from the truth."""
    return [
        dict(key="pt", scene="s", method="pathtrace", backend="warp", role="reference",
             status="ok", settings={}, settings_str="", spp=4096, noise_rel_l2=FLOOR,
             time_median=8.0, width=16, height=16),
        _row("shadowed", "mode", 5.0, 0.15, {"slices": 32}, ref_name="raymarch_single",
             ref_rel_l2=0.011),
        _row("shadowed", "mode", 9.0, 0.14, {"slices": 64}, ref_name="raymarch_single",
             ref_rel_l2=0.006),
        _row("diffusion", "mode", 40.0, 0.09, {"slices": 64}, ref_name="pathtrace"),
        _row("pathtrace_oidn", "rival", 30.0, 0.08, {"spp": 16}, ref_name="pathtrace"),
        _row("pathtrace_oidn", "rival", 100.0, 0.045, {"spp": 64}, ref_name="pathtrace"),
        _row("pathtrace_oidn", "rival", 400.0, 0.03, {"spp": 256}, ref_name="pathtrace"),
    ]


def test_recommend_picks_the_fastest_run_within_each_resolved_budget():
    from bench.recommend import recommend, resolved

    assert not resolved(0.01, FLOOR) and resolved(0.05, FLOOR) and not resolved(0.2, None)
    picks = {p.budget: p for p in recommend(rows())}
    assert picks[0.01].status == "unresolved"
    assert picks[0.01].closest["settings"] == {"spp": 256}    # the least error, shown beside
    assert (picks[0.05].row["method"], picks[0.05].row["settings"]) == \
        ("pathtrace_oidn", {"spp": 64})
    assert (picks[0.10].row["method"], picks[0.10].row["settings"]) == \
        ("pathtrace_oidn", {"spp": 16})
    assert [a["method"] for a in picks[0.10].also] == ["diffusion"]
    assert (picks[0.20].row["method"], picks[0.20].row["settings"]) == ("shadowed", {"slices": 32})
    # nothing within 5 % but the rival: without it, 5 % is not reached
    rest = [r for r in rows() if r["method"] != "pathtrace_oidn"]
    assert {p.budget: p.status for p in recommend(rest)}[0.05] == "not reached"


def _write(tmp_path):
    from bench.report import write_report
    meta = {"config": {"preset": "default", "command": "volgi bench s.toml"},
            "scenes": {"s": {"width": 16, "height": 16}}}
    write_report(tmp_path, rows(), meta)
    return (tmp_path / "report.md").read_text(encoding="utf-8"), \
        (tmp_path / "report.html").read_text(encoding="utf-8")


def test_both_reports_open_with_the_recommendation(tmp_path):
    md, page = _write(tmp_path)
    sections = [line for line in md.splitlines() if line.startswith("## ")]
    assert sections[:2] == ["## Which method for a budget", "## Time to reach an error"]
    answer = ("For a budget of 1 % / 5 % / 10 % / 20 %: **1 %**: unresolved; **5 %**: use "
              "pathtrace_oidn (rival) at spp=64 on warp-cpu (100 ms on this device)")
    assert answer in md
    assert "**20 %**: use shadowed at slices=32 on warp-cpu (5 ms on this device)" in md
    # the page: the same answer, first, then the time-to-error table, then the results
    assert page.index('id="recommendation"') < page.index('id="time-to-error-table"') \
        < page.index('id="results"')
    assert "use pathtrace_oidn (rival) at spp=64 on warp-cpu (100 ms on this device)" in page


def test_errors_are_against_the_full_truth_single_scattering_apart(tmp_path):
    from bench.plots import timed_rows
    from bench.report_html import pareto_points

    md, page = _write(tmp_path)
    # shadowed is on no front at 0.011 (single scattering): its 0.15 is what is plotted
    pts = {(p["method"], p["settings"]): p["rel_l2"] for p in pareto_points(rows(), "s")}
    assert pts[("shadowed", "slices=32")] == 0.15
    assert {r["method"] for r in timed_rows(rows(), "ref_rel_l2")} == {"shadowed"}
    head = next(line for line in md.splitlines() if line.startswith("| method | backend | settings | time median"))
    assert "rel L2 vs pathtrace (full truth)" in head
    assert "single scattering only: rel L2 vs raymarch_single" in head
    line = next(line for line in md.splitlines() if line.startswith("| shadowed | warp-cpu | slices=32"))
    assert "| 0.15 |" in line and "| 0.011 |" in line
    assert "single scattering only: rel L2 vs raymarch_single" in page


def test_check_results_join_the_recommendation(tmp_path):
    from bench.recommend import CHECK_FILE, CHECK_HEADER
    (tmp_path / CHECK_FILE).write_text(json.dumps({"factor": 4, "checks": [
        dict(scene="s", budget=0.05, meets=True, error_saved=0.043, error_fresh=0.046,
             fresh_seed=7, check_spp=16384, check_noise=0.005)]}))
    md, page = _write(tmp_path)
    assert CHECK_HEADER in md and "meets it: 0.043 (its image), 0.046" in md
    assert CHECK_HEADER in page


def test_report_html_recommendation_in_chromium(browser, tmp_path):  # noqa: F811
    """The page, opened from disk with every network request refused, shows the
    recommendation first (one row per budget) and the time-to-error table."""
    _write(tmp_path)
    t = PageLog(browser)
    page = t.page
    page.route("**/*", lambda r: r.continue_() if r.request.url.startswith("file:")
               else r.abort())
    page.goto((tmp_path / "report.html").as_uri())
    section = page.locator("#recommendation")
    assert section.is_visible()
    assert page.locator("h2").first.inner_text() == "Which method for a budget"
    text = section.inner_text()
    assert "For a budget of 1 % / 5 % / 10 % / 20 %" in text and "unresolved" in text
    assert page.locator("#recommend-0 tbody tr").count() == 4
    cells = page.locator("#recommend-0 tbody tr:nth-child(2) td")
    assert cells.nth(0).inner_text() == "5 %" and cells.nth(1).inner_text() == \
        "pathtrace_oidn (rival)"
    assert page.locator("#time-to-error-table tbody tr").count() >= 3
    page.screenshot(path=str(screenshot_dir() / "report_recommend.png"), full_page=True)
    assert t.errors == []
    t.close()
