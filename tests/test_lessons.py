"""The course as a student meets it: ``volgi lesson list|start|check``, the
starter files, the worked solutions, and what a check prints.

The solutions in ``lessons/solutions/`` must pass every check of their lesson
and the untouched starters must pass none; each lesson's wrong answers are
kept in ``tests/test_lesson<NN>_*.py``.
"""
from __future__ import annotations

import ast
import importlib
import inspect
from pathlib import Path

import pytest

from lessons.checking import CheckFailed, NotDone, Passed
from lessons.course import (LESSONS, lesson, load_functions, notebook_path, run_checks,
                            solutions_dir, start, starters_dir)
from volgi_cli.main import main

ROOT = Path(__file__).resolve().parents[1]
BUILT = tuple(range(1, 11))


def test_the_course_has_ten_lessons_with_their_files():
    assert sorted(LESSONS) == list(range(1, 11))
    for n in BUILT:
        les = LESSONS[n]
        assert notebook_path(n).is_file(), les.notebook
        for f in les.files:
            assert (starters_dir(n) / f).is_file(), f"lesson {n}: starter {f}"
            assert (solutions_dir(n) / f).is_file(), f"lesson {n}: solution {f}"


@pytest.mark.parametrize("n", BUILT)
def test_solutions_pass_every_check(n):
    outcomes = run_checks(n, solutions_dir(n))
    failed = [str(o) for o in outcomes if not isinstance(o, Passed)]
    assert not failed, "\n".join(failed)
    assert len(outcomes) == len(importlib.import_module(LESSONS[n].module).CHECKS)


@pytest.mark.parametrize("n", BUILT)
def test_starters_pass_nothing_and_say_what_is_missing(n):
    outcomes = run_checks(n, starters_dir(n))
    assert outcomes and all(isinstance(o, NotDone) for o in outcomes), \
        [str(o) for o in outcomes]
    functions, problems = load_functions(n, starters_dir(n))
    assert not problems
    for name, fn in functions.items():
        if not getattr(fn, "__module__", "").startswith("volgi_student_"):
            continue                      # a helper the starter imports (lesson 7's lookup)
        args = [None] * len(inspect.signature(fn).parameters)
        with pytest.raises(NotImplementedError):
            fn(*args)


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            out.add(("." * node.level) + (node.module or ""))
    return out


def test_no_lesson_module_imports_the_solutions():
    for path in (ROOT / "lessons").rglob("*.py"):
        if "solutions" in path.parts:
            continue
        assert not any("solutions" in m for m in _imports(path)), path


#: where the answers live: a checker reaches them only under private names
ANSWER_MODULES = ("cpu_reference", "gpu_warp", "volgi.frame", "volgi.closed_forms")


@pytest.mark.parametrize("n", BUILT)
def test_the_lesson_namespace_holds_checks_not_answers(n):
    """What a student sees of a checker module (``dir`` without underscores)
    holds checks and lesson helpers, never a reference function: the
    issue's ``L.reference_opacity`` is gone."""
    module = importlib.import_module(LESSONS[n].module)
    for name in module.__all__:
        obj = getattr(module, name)
        if callable(obj):
            assert obj.__module__.startswith("lessons."), (name, obj.__module__)
    leaks = [k for k, v in vars(module).items() if not k.startswith("_") and callable(v)
             and (getattr(v, "__module__", None) or "").startswith(ANSWER_MODULES)]
    assert not leaks, leaks


def test_lesson_numbers_are_checked():
    with pytest.raises(ValueError, match="1 to 10"):
        lesson(11)
    with pytest.raises(ValueError, match="1 to 10"):
        lesson("one")


# --- the CLI ------------------------------------------------------------------------


def test_list_names_every_lesson(capsys):
    assert main(["lesson", "list"]) == 0
    out = capsys.readouterr().out
    for les in LESSONS.values():
        assert les.title in out and les.notebook in out


def test_start_copies_the_starters_and_the_notebook(tmp_path, capsys):
    target = tmp_path / "l1"
    assert main(["lesson", "start", "1", str(target)]) == 0
    names = sorted(p.name for p in target.iterdir())
    assert names == sorted(LESSONS[1].files + (LESSONS[1].notebook,))
    for f in LESSONS[1].files:
        assert (target / f).read_text() == (starters_dir(1) / f).read_text()
    assert "volgi lesson check 1" in capsys.readouterr().out


def test_start_never_overwrites_a_students_file(tmp_path, capsys):
    target = tmp_path / "l1"
    target.mkdir()
    (target / "under.py").write_text("my work\n")
    assert main(["lesson", "start", "1", str(target)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("volgi: error: ") and "under.py" in err and "\n" not in err
    assert (target / "under.py").read_text() == "my work\n"
    assert not (target / "opacity.py").exists()


def test_check_exits_0_on_pass_and_1_on_fail(tmp_path, capsys):
    assert main(["lesson", "check", "1", str(solutions_dir(1))]) == 0
    out = capsys.readouterr().out
    assert "PASS lesson 1: 7 of 7 checks pass" in out and "largest relative error" in out
    start(1, tmp_path / "l1")
    assert main(["lesson", "check", "1", str(tmp_path / "l1")]) == 1
    assert "not written yet" in capsys.readouterr().out


def test_check_reports_a_wrong_answer_with_its_inputs(tmp_path, capsys):
    start(1, tmp_path / "l1")
    for f in LESSONS[1].files:
        (tmp_path / "l1" / f).write_text((solutions_dir(1) / f).read_text())
    (tmp_path / "l1" / "under.py").write_text(
        "def composite_under(C, T, c, alpha):\n    return C + T * (c / alpha) * alpha, T * (1 - alpha)\n")
    assert main(["lesson", "check", "1", str(tmp_path / "l1")]) == 1
    out = capsys.readouterr().out
    assert "FAIL composite_under: transparent slices (alpha = 0, c = 0), slice 0" in out
    assert "alpha = [0]" in out and "= nan, expected 0" in out and "0/0" in out
    assert "PASS opacity" in out


def test_check_reports_a_file_that_does_not_load(tmp_path, capsys):
    start(1, tmp_path / "l1")
    (tmp_path / "l1" / "over.py").write_text("def composite_over(C, T, c, alpha)\n")
    assert main(["lesson", "check", "1", str(tmp_path / "l1")]) == 1
    assert "over.py does not load: SyntaxError (line 1)" in capsys.readouterr().out


@pytest.mark.parametrize("argv, message", [
    (["lesson", "check", "12", "."], "expected a number from 1 to 10"),
    (["lesson", "start", "x", "."], "expected a number from 1 to 10"),
    (["lesson", "check", "1", "/no/such/folder"], "no such folder"),
])
def test_user_errors_are_one_line(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err == err.splitlines()[0] and message in err and err.startswith("volgi: error: ")


def test_a_failure_names_case_inputs_output_and_hint():
    e = CheckFailed("composite_under", "slice 3", inputs={"alpha": "0"}, output="C[pixel 1]",
                    got="nan", expected="0.5", error="not finite", hint="no 0/0")
    text = str(e)
    assert text.splitlines() == ["FAIL composite_under: slice 3", "  inputs: alpha = 0",
                                 "  output C[pixel 1] = nan, expected 0.5 (not finite)",
                                 "  hint: no 0/0"]
