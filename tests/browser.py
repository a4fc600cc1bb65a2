"""Headless Chromium for the browser tests: Debian's ``chromium`` driven by
Playwright's Python package (``executable_path``: Playwright cannot download
its own browsers here). ``make test`` installs the browser where it can; the
tests skip, saying why, only where none is installed.

Screenshots go to ``$VOLGI_SCREENSHOTS`` (default ``out/test-screenshots``).
"""
from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome")


def chromium_path():
    for name in CHROMIUM_NAMES:
        path = shutil.which(name)
        if path:
            return path
    return None


def screenshot_dir() -> Path:
    d = Path(os.environ.get("VOLGI_SCREENSHOTS", "out/test-screenshots"))
    d.mkdir(parents=True, exist_ok=True)
    return d


@pytest.fixture(scope="module")
def browser():
    sync = pytest.importorskip("playwright.sync_api",
                               reason="playwright is not installed (pip install -e '.[dev]')")
    exe = chromium_path()
    if exe is None:
        pytest.skip("no Chromium on this machine: `apt-get install chromium` (make test tries "
                    "it as root) or put one of chromium, chromium-browser on PATH")
    with sync.sync_playwright() as p:
        b = p.chromium.launch(executable_path=exe, args=["--no-sandbox", "--disable-gpu"])
        yield b
        b.close()


class PageLog:
    """A page with its console errors, page errors and requested URLs collected."""

    def __init__(self, browser, **kw):
        self.page = browser.new_page(viewport={"width": 1300, "height": 950}, **kw)
        self.errors: list[str] = []
        self.requests: list[str] = []
        self.page.on("request", lambda r: self.requests.append(r.url))
        self.page.on("console", lambda m: m.type == "error" and self.errors.append(m.text))
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))

    def close(self):
        self.page.close()
