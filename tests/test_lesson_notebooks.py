"""Every lesson's notebook runs headless, top to bottom, at small size, with
the worked solutions as the student's files, and saves pictures that are not
blank. One notebook also goes through jupytext and nbclient, as a student
opening it in Jupyter would.

A picture is blank when its pixels barely vary (a black render, an empty
plot): the standard deviation of its grey levels must exceed 2% of the range.
"""
from __future__ import annotations

import runpy

import numpy as np
import pytest

from lessons.course import LESSONS, notebook_path
from tests.lesson_solutions import solutions_dir


def _not_blank(path) -> bool:
    import matplotlib.image as mpimg
    img = np.asarray(mpimg.imread(path), np.float64)
    grey = img[..., :3].mean(axis=-1) if img.ndim == 3 else img
    return float(grey.std()) > 0.02 * max(float(grey.max() - grey.min()), 1e-12) and \
        float(grey.max() - grey.min()) > 0.05


@pytest.fixture
def lesson_env(tmp_path, monkeypatch):
    monkeypatch.setenv("VOLGI_LESSON_SMALL", "1")
    monkeypatch.setenv("VOLGI_LESSON_OUT", str(tmp_path / "pictures"))
    monkeypatch.chdir(tmp_path)
    return tmp_path


@pytest.mark.parametrize("n", sorted(LESSONS))
def test_notebook_runs_as_a_script_and_its_pictures_are_not_blank(n, lesson_env, monkeypatch,
                                                                   capsys):
    monkeypatch.setenv("VOLGI_LESSON_DIR", str(solutions_dir(n)))
    ns = runpy.run_path(str(notebook_path(n)), run_name="__main__")
    out = capsys.readouterr().out
    assert f"PASS lesson {n}:" in out, out[-2000:]
    saved = ns["wb"].saved
    assert saved, "the notebook saved no picture"
    blank = [p.name for p in saved if not _not_blank(p)]
    assert not blank, blank


@pytest.mark.parametrize("n", sorted(LESSONS))
def test_notebook_runs_on_the_untouched_starters(n, lesson_env, monkeypatch, capsys):
    """A student who runs the notebook before writing anything sees it run to
    the end, with the reference standing in, and the checks fail (not crash)."""
    from lessons.course import starters_dir
    monkeypatch.setenv("VOLGI_LESSON_DIR", str(starters_dir(n)))
    ns = runpy.run_path(str(notebook_path(n)), run_name="__main__")
    out = capsys.readouterr().out
    assert f"FAIL lesson {n}: 0 of" in out and "not written yet" in out, out[-2000:]
    blank = [p.name for p in ns["wb"].saved if not _not_blank(p)]
    assert not blank, blank


def test_a_notebook_runs_without_a_student_folder(lesson_env, monkeypatch, capsys):
    """Opened straight from the repository, the notebook falls back to the
    reference and says so, and still runs to the end."""
    monkeypatch.delenv("VOLGI_LESSON_DIR", raising=False)
    runpy.run_path(str(notebook_path(1)), run_name="__main__")
    out = capsys.readouterr().out
    assert "using the reference" in out and "no lesson folder" in out


@pytest.mark.parametrize("n", sorted(LESSONS))
def test_every_notebook_opens_as_a_notebook(n):
    """jupytext reads each percent file into markdown and code cells, with the
    motivation first and the check last."""
    jupytext = pytest.importorskip("jupytext")
    nb = jupytext.read(notebook_path(n))
    kinds = [c.cell_type for c in nb.cells]
    assert kinds[0] == "markdown" and kinds.count("markdown") >= 4 and kinds.count("code") >= 3
    assert nb.cells[0].source.startswith(f"# Lesson {n}:")
    assert "wb.check()" in nb.cells[-1].source


def test_a_notebook_executes_through_jupytext_and_nbclient(lesson_env, monkeypatch):
    jupytext = pytest.importorskip("jupytext")
    nbclient = pytest.importorskip("nbclient")
    pytest.importorskip("ipykernel")
    monkeypatch.setenv("VOLGI_LESSON_DIR", str(solutions_dir(1)))
    nb = jupytext.read(notebook_path(1))
    assert sum(c.cell_type == "markdown" for c in nb.cells) >= 4
    client = nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                                     resources={"metadata": {"path": str(lesson_env)}})
    client.execute()
    text = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code"
                   for o in c.get("outputs", []))
    assert "PASS lesson 1: 7 of 7 checks pass" in text
    assert (lesson_env / "pictures" / "emission_absorption.png").is_file()
    # every figure shows inline (the issue: only a PosixPath was shown), once
    with_figures = [c for c in nb.cells if c.cell_type == "code" and
                    c.source.count("wb.figure(") + c.source.count("wb.panels(")]
    assert len(with_figures) >= 3
    for cell in with_figures:
        pngs = [o for o in cell.get("outputs", []) if "image/png" in o.get("data", {})]
        figures = cell.source.count("wb.figure(") + cell.source.count("wb.panels(")
        assert len(pngs) == figures, cell.source[:200]
