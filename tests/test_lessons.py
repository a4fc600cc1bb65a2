"""The course as a student meets it: ``volgi lesson list|start|check``, the
starter files, the worked solutions, and what a check prints.

The solutions in ``tests/lesson_solutions/`` must pass every check of their lesson
and the untouched starters must pass none; each lesson's wrong answers are
kept in ``tests/test_lesson<NN>_*.py``.
"""
from __future__ import annotations

import ast
import importlib
import inspect
from pathlib import Path

import numpy as np
import pytest

from lessons.checking import CheckFailed, NotDone, Passed
from lessons.course import (LESSONS, lesson, load_functions, notebook_path, run_checks, start,
                            starters_dir)
from tests.lesson_solutions import solutions_dir
from volgi_cli.main import main

ROOT = Path(__file__).resolve().parents[1]
BUILT = tuple(range(1, 12))


@pytest.fixture(autouse=True)
def _pictures_elsewhere(tmp_path, monkeypatch):
    """The checks' pictures go to a temporary folder, not into the answers' folders."""
    monkeypatch.setenv("VOLGI_LESSON_OUT", str(tmp_path / "pictures"))


def test_the_course_has_eleven_lessons_with_their_files():
    assert sorted(LESSONS) == list(range(1, 12))
    for n in BUILT:
        les = LESSONS[n]
        assert notebook_path(n).is_file(), les.notebook
        for f in les.files:
            assert (starters_dir(n) / f).is_file(), f"lesson {n}: starter {f}"
            assert (solutions_dir(n) / f).is_file(), f"lesson {n}: solution {f}"


@pytest.mark.parametrize("n", BUILT)
def test_solutions_pass_every_check(n, tmp_path):
    outcomes = run_checks(n, solutions_dir(n))
    failed = [str(o) for o in outcomes if not isinstance(o, Passed)]
    assert not failed, "\n".join(failed)
    assert len(outcomes) == len(importlib.import_module(LESSONS[n].module).CHECKS)
    renders = any(c.__name__ in ("check_render", "check_sliced_transmittance")
                  for c, _ in importlib.import_module(LESSONS[n].module).CHECKS)
    assert bool(list((tmp_path / "pictures").glob("check_*.png"))) == renders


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
        assert not any("solutions" in m for m in _imports(path)), path


def test_the_solutions_are_out_of_a_students_reach(tmp_path, monkeypatch):
    """Not in the package (nor its package data), not importable from a
    student's folder, and the course module does not point at them."""
    import importlib.util
    import lessons.course
    monkeypatch.chdir(tmp_path)
    spec = importlib.util.find_spec("lessons.solutions")
    # None, or (an editable install of another checkout maps the name there) not this one's
    assert spec is None or not any(Path(p).resolve().is_relative_to(ROOT)
                                   for p in spec.submodule_search_locations)
    assert not (ROOT / "lessons" / "solutions").exists()
    assert not hasattr(lessons.course, "solutions_dir")
    assert "solutions" not in (ROOT / "pyproject.toml").read_text().split("package-data]")[1]


def _student_folder(tmp_path, n, files: dict):
    folder = tmp_path / f"l{n}"
    start(n, folder)
    for name, text in files.items():
        (folder / name).write_text(text)
    return folder


def test_a_starter_that_imports_the_solution_is_refused(tmp_path):
    folder = _student_folder(tmp_path, 4, {
        "slice_loop.py": "from tests.lesson_solutions.lesson04.slice_loop import slice_loop\n",
        "attenuate.py": "from tests.lesson_solutions.lesson04.attenuate import attenuate\n"})
    outcomes = run_checks(4, folder)
    assert all(isinstance(o, CheckFailed) and o.case == "not your own code" for o in outcomes)
    text = str(outcomes[0])
    assert "attenuate comes from a worked answer, not from your folder" in text
    assert "lesson_solutions" not in text             # does not say where the answers live
    assert len(text.splitlines()) == 2


@pytest.mark.parametrize("source", [
    "from cpu_reference.transfer import opacity\n",
    "import functools\nfrom cpu_reference.transfer import opacity as _o\n"
    "opacity = functools.partial(_o)\n",
    "import functools\nfrom cpu_reference.transfer import opacity as _o\n"
    "opacity = functools.wraps(_o)(lambda s, ds: _o(s, ds))\n",
    "import cpu_reference.transfer as T\n\ndef opacity(sigma, ds):\n    return T.opacity(sigma, ds)\n",
    "from cpu_reference import transfer\n\ndef opacity(sigma, ds):\n"
    "    f = lambda: transfer.opacity(sigma, ds)\n    return f()\n",
], ids=["re-export", "partial", "wraps", "module attribute", "nested lambda"])
def test_the_reference_under_any_wrapper_is_refused(tmp_path, source):
    folder = _student_folder(tmp_path, 1, {"opacity.py": source})
    first = run_checks(1, folder)[0]
    assert isinstance(first, CheckFailed) and first.case == "not your own code", str(first)
    assert "cpu_reference/transfer.py" in str(first)


def test_the_helpers_a_starter_imports_are_allowed(tmp_path):
    """Lesson 10's kernel calls gpu_warp's trilinear and opacity, as its starter
    invites; lesson 7's blur calls the lesson's bilinear_lookup."""
    from lessons.course import refusals
    for n, names in ((10, ("light_pass_kernel", "light_sweep")), (7, ("blur_light_buffer",))):
        functions, _ = load_functions(n, solutions_dir(n))
        refused = refusals(n, solutions_dir(n), functions)
        assert not [refused[k] for k in names if k in refused]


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
    with pytest.raises(ValueError, match="1 to 11"):
        lesson(12)
    with pytest.raises(ValueError, match="1 to 11"):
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
    (["lesson", "check", "12", "."], "expected a number from 1 to 11"),
    (["lesson", "start", "x", "."], "expected a number from 1 to 11"),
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


def test_the_benchmark_step_times_yours_the_reference_and_warp():
    """The lessons' benchmark cell: the bench's harness around your render, the
    reference's and Warp's (a tiny frame; the figures printed, not judged)."""
    from lessons import benchmark
    from lessons.scenes import lopsided
    scene, medium = lopsided("emission_absorption", pixels=8, slices=8)
    timings = benchmark.time_renders(scene, medium, "emission_absorption",
                                     {"composite_under": lambda C, T, c, a: (C + T * c,
                                                                             T - T * a)},
                                     repeat=1)
    assert list(timings)[:2] == ["yours (NumPy)", "reference (NumPy)"]
    assert any(k.startswith("Warp (") for k in timings)
    assert all(t.median_s > 0 and t.first_s > 0 and len(t.times) == 1 for t in timings.values())
    text = benchmark.report(timings, "tiny")
    assert "1.00x yours" in text and len(text.splitlines()) == 1 + len(timings)


def test_a_students_own_code_is_not_refused_under_a_wrapper(tmp_path):
    """Wrapping is refused only around someone else's code: a partial, a
    vectorised function, a callable object or a helper of the student's own pass."""
    from lessons.course import load_file
    from lessons.provenance import refusal
    (tmp_path / "mine.py").write_text(
        "import functools\nimport numpy as np\n\n"
        "def _opacity(sigma, ds, scale=1.0):\n    return -np.expm1(-sigma * ds * scale)\n\n"
        "class Opacity:\n    def __call__(self, sigma, ds):\n        return _opacity(sigma, ds)\n\n"
        "partial = functools.partial(_opacity, scale=1.0)\n"
        "vectorised = np.vectorize(_opacity)\n"
        "instance = Opacity()\n"
        "def helper(sigma, ds):\n    return _opacity(sigma, ds)\n")
    ns = load_file(tmp_path / "mine.py").namespace
    for name in ("partial", "vectorised", "instance", "helper"):
        assert refusal(name, ns[name], tmp_path) is None, name
    assert "not from your folder" in refusal("expm1", ns["np"].vectorize(np.sin), tmp_path)


def test_the_sampler_benchmark_times_yours_and_the_reference():
    """Lesson 2's cell (Warp left out here: its kernel's first compile is the
    notebook's to pay, not the suite's)."""
    from lessons import benchmark
    grid = np.random.default_rng(0).random((4, 5, 6))
    points = np.random.default_rng(1).uniform(-1, 1, (50, 3))

    def sampler(g, lo, hi, p):
        return np.zeros(len(p))
    calls = benchmark.trilinear_calls(sampler, sampler, grid, (-1, -1, -1), (1, 1, 1), points,
                                      warp=False)
    timings = benchmark.time_calls(calls, repeat=2)
    assert list(timings) == ["yours (NumPy)", "reference (NumPy)"]
    assert all(len(t.times) == 2 for t in timings.values())


def test_a_failed_render_check_shows_its_view_in_jupyter(tmp_path, monkeypatch):
    """In a notebook, ``wb.check()`` displays the yours / reference /
    difference view of a render check that failed (and saves it)."""
    import IPython.display
    import lessons.workbook as W
    folder = _student_folder(tmp_path, 1, {f: (solutions_dir(1) / f).read_text()
                                           for f in LESSONS[1].files})
    (folder / "under.py").write_text("def composite_under(C, T, c, alpha):\n"
                                     "    return c + (1 - alpha) * C, T * (1 - alpha)\n")
    shown = []
    monkeypatch.setattr(W, "_in_jupyter", lambda: True)
    monkeypatch.setattr(IPython.display, "display", lambda obj: shown.append(obj))
    monkeypatch.setenv("VOLGI_LESSON_DIR", str(folder))
    outcomes = W.Workbook(1).check()
    failed_render = [o for o in outcomes if o.check == "render" and isinstance(o, CheckFailed)]
    assert failed_render and len(shown) == 1
    assert "check_render_" in shown[0].filename and Path(shown[0].filename).is_file()
