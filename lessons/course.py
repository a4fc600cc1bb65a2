"""The course: eleven lessons, their starter files, and running their checks.

:data:`LESSONS` is the one table the CLI (``volgi lesson list|start|check``),
the notebooks and the tests read. A lesson's checks live in its module (named
by ``module``, imported only when the lesson is checked, so ``volgi lesson
list`` does not load Warp); each module's ``CHECKS`` pairs a check with the
names of the student functions it takes.

Files:

- ``lessons/starters/lessonNN/*.py``: what ``start`` copies, one file per
  exercise (signature, docstring, TODO);
- ``lessons/notebooks/NN_*.py``: the lesson itself, a percent-cell script
  (jupytext opens it as a notebook), also copied by ``start``;
- worked answers are kept with the test suite, out of the package and out of
  a student's reach; a check refuses a function that is not the student's own
  (:mod:`lessons.provenance`).
"""
from __future__ import annotations

import hashlib
import importlib
import importlib.util
import os
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

from .checking import CheckFailed, NotDone, Passed, error_text
from .provenance import refusal
from .views import pictures_to

ROOT = Path(__file__).resolve().parent


@dataclass(frozen=True)
class LessonInfo:
    """One lesson: its number, title, checker module, notebook and starter files.

    ``checks`` says in a line what its checker verifies (shown by ``list``).
    """

    number: int
    slug: str
    title: str
    module: str
    files: tuple[str, ...]
    checks: str

    @property
    def notebook(self) -> str:
        return f"{self.number:02d}_{self.slug}.py"

    @property
    def folder(self) -> str:
        return f"lesson{self.number:02d}"


LESSONS: dict[int, LessonInfo] = {les.number: les for les in (
    LessonInfo(1, "emission_absorption", "Emission-absorption: opacity, under and over, opacity "
               "correction", "lessons.lesson01_compositing",
               ("opacity.py", "under.py", "over.py", "opacity_correction.py"),
               "opacity of thin and opaque slices in float32; under and over with alpha 0 and 1 "
               "and in-place code; under front to back equals over back to front; opacity "
               "correction; your operators inside the renderer"),
    LessonInfo(2, "ground_truth", "Ray-marched ground truth: trilinear sampling, transmittance, "
               "slab closed forms", "lessons.lesson02_ground_truth",
               ("trilinear.py", "transmittance.py", "slab.py"),
               "cell-centred trilinear sampling (clamp, zero outside); transmittance by ray "
               "marching with its measured convergence order; the slab's single-scattering "
               "closed forms against quadrature"),
    LessonInfo(3, "half_angle", "The half vector and the slice planes",
               "lessons.lesson03_half_angle", ("calc_vectors.py", "slice_planes.py"),
               "half vector and compositing order at 0, 90 and 180 degrees; slice placement "
               "and spacing; path length per slice; sliced transmittance exp(-tau) for any "
               "slice count in the renderer"),
    LessonInfo(4, "slice_loop", "The slice loop: eye pass, then light pass, ping-pong",
               "lessons.lesson04_slice_loop", ("attenuate.py", "slice_loop.py"),
               "light attenuation per slice; eye before light, slice i lit by slices < i, "
               "no pass reading what it writes; your loop renders 'shadowed'; bias sign and "
               "order on the slab"),
    LessonInfo(5, "shadow_volume", "Shadow volume against half-angle slicing",
               "lessons.lesson05_shadow_volume", ("sweep.py",),
               "the light sweep stores the light reaching each plane; your sweep renders "
               "'shadow_volume'; both methods agree with the slab's closed form"),
    LessonInfo(6, "phase_functions", "Phase functions: Henyey-Greenstein in float32, Mie, "
               "mixtures, sampling", "lessons.lesson06_phase_functions",
               ("hg.py", "mie.py", "mixture.py", "sampling.py"),
               "HG stable at |g| -> 1 in float32 without float64; normalisation and mean cosine; "
               "Mie hazy and murky; mixtures; sampling by a chi-square test"),
    LessonInfo(7, "blur", "Approximate multiple scattering: the blur of the indirect light",
               "lessons.lesson07_blur", ("tap_pattern.py", "blur.py"),
               "taps even in area; radius from the cone; a constant buffer stays constant, "
               "K = 1 is no blur; blur while propagating and at lookup inside the renderer"),
    LessonInfo(8, "chromatic", "Chromatic attenuation and surface shading",
               "lessons.lesson08_chromatic", ("indirect.py", "surface.py"),
               "indirect extinction by chromatic absorption and by transport colour; surface "
               "shading mixed by gradient strength; the wax and the leaves rendered with yours"),
    LessonInfo(9, "path_tracing", "Path tracing and the speed/accuracy trade",
               "lessons.lesson09_path_tracing", ("tracking.py", "furnace.py", "budget.py"),
               "delta and ratio tracking by z-tests against exp(-tau); next-event estimation "
               "against the slab's closed form; the white furnace; the Pareto front and a "
               "setting for a time budget"),
    LessonInfo(10, "numpy_to_warp", "From NumPy to Warp: the light pass as a kernel",
               "lessons.lesson10_warp", ("light_kernel.py",),
               "your Warp light pass (one thread per texel, ping-pong) equals the reference's "
               "light buffer after every slice on Warp's CPU device"),
    LessonInfo(11, "multiple_scattering", "Multiple scattering in 3-D: the diffusion source",
               "lessons.lesson11_multiple_scattering", ("source.py",),
               "the once-scattered sun light per stratum against the slab's closed form for any "
               "thickness; it integrates to albedo (1 - T); delta tracking's first collisions; "
               "your source renders 'diffusion'"),
)}


def lesson(number) -> LessonInfo:
    """The lesson numbered ``number`` (int or text); ValueError names the range."""
    try:
        n = int(number)
    except (TypeError, ValueError):
        n = None
    if n not in LESSONS:
        raise ValueError(f"lesson: expected a number from 1 to {len(LESSONS)}, got {number!r}")
    return LESSONS[n]


def starters_dir(number) -> Path:
    return ROOT / "starters" / lesson(number).folder


def notebook_path(number) -> Path:
    return ROOT / "notebooks" / lesson(number).notebook


def start(number, directory) -> list[Path]:
    """Copy a lesson's starter files and its notebook into ``directory``.

    Raises
    ------
    OSError
        A file of the same name is already there (a student's work is never
        overwritten), or ``directory`` is a file.
    """
    les = lesson(number)
    target = Path(directory)
    if target.exists() and not target.is_dir():
        raise NotADirectoryError(f"{target}: exists and is not a folder")
    sources = [starters_dir(les.number) / f for f in les.files] + [notebook_path(les.number)]
    existing = [target / s.name for s in sources if (target / s.name).exists()]
    if existing:
        raise FileExistsError(f"{existing[0]}: already exists; not overwriting your work "
                              "(move it away or start in another folder)")
    target.mkdir(parents=True, exist_ok=True)
    copied = []
    for src in sources:
        dst = target / src.name
        shutil.copyfile(src, dst)
        copied.append(dst)
    return copied


# --- loading a student's files ----------------------------------------------------


@dataclass
class LoadedFile:
    """One exercise file: its functions, or why it did not load."""

    path: Path
    namespace: Optional[dict] = None
    error: Optional[str] = None


def load_file(path: Path) -> LoadedFile:
    """Import a student's file under a name of its own (its path and contents
    hashed), so an edited file is loaded afresh and two files of the same name
    (a student's and a solution) never share a module, nor a Warp module."""
    path = Path(path)
    if not path.is_file():
        return LoadedFile(path, error=f"{path}: no such file")
    digest = hashlib.sha1(str(path.resolve()).encode() + path.read_bytes()).hexdigest()[:12]
    name = f"volgi_student_{path.stem}_{digest}"
    if name in sys.modules:
        return LoadedFile(path, vars(sys.modules[name]))
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module           # Warp finds a kernel's source through its module
    try:
        spec.loader.exec_module(module)
    except Exception as e:  # the student's file: report, do not crash the checker
        del sys.modules[name]
        line = getattr(e, "lineno", None)
        where = f" (line {line})" if line else ""
        return LoadedFile(path, error=f"{path.name} does not load: {type(e).__name__}{where}: "
                          f"{error_text(e)}")
    return LoadedFile(path, vars(module))


def load_functions(number, directory) -> tuple[dict, dict]:
    """The functions a student's lesson folder defines.

    Returns
    -------
    functions : dict
        Name -> callable, over all the lesson's exercise files.
    problems : dict
        File name -> why it gave nothing (missing, does not load).
    """
    les = lesson(number)
    functions, problems = {}, {}
    for fname in les.files:
        loaded = load_file(Path(directory) / fname)
        if loaded.error:
            problems[fname] = loaded.error
            continue
        own = loaded.namespace["__name__"]
        for key, value in loaded.namespace.items():
            if key.startswith("_") or not callable(value) or isinstance(value, type):
                continue
            # a name a file defines wins over one another file merely imports (a
            # Warp kernel is an object whose module is Warp's, so test the key)
            defined = getattr(value, "__module__", None) == own or \
                getattr(getattr(value, "func", None), "__module__", None) == own
            if defined or key not in functions:
                functions[key] = value
    return functions, problems


def refusals(number, folder, functions: dict) -> dict:
    """Name -> why that function is not the student's own (see
    :mod:`lessons.provenance`); the helpers the starter files import are allowed."""
    starters = [load_file(starters_dir(number) / f) for f in lesson(number).files]
    allowed = [v for s in starters if s.namespace for k, v in s.namespace.items()
               if callable(v) and s.namespace.get("__name__") != getattr(v, "__module__", None)]
    out = {}
    for name, fn in functions.items():
        why = refusal(name, fn, folder, allowed)
        if why:
            out[name] = why
    return out


def checks_of(number):
    """The lesson's ``CHECKS`` table (imports its checker module)."""
    return importlib.import_module(lesson(number).module).CHECKS


def check_name(check) -> str:
    name = check.__name__
    return name[len("check_"):] if name.startswith("check_") else name


def pictures_folder(directory) -> Path:
    """Where a check's pictures go: ``$VOLGI_LESSON_OUT``, else ``pictures/``
    in the student's folder (the notebook's choice too)."""
    env = os.environ.get("VOLGI_LESSON_OUT")
    return Path(env) if env else Path(directory) / "pictures"


def run_checks(number, directory=None, functions: Optional[dict] = None,
               pictures=None) -> list:
    """Run every check of a lesson on a student's functions.

    Give either ``directory`` (a folder made by :func:`start`) or ``functions``
    (name -> callable). Returns one :class:`Passed` or :class:`CheckFailed`
    per check, in the lesson's order; nothing is raised for a student's bug.
    Render-level checks write ``yours / reference / difference`` into
    ``pictures`` (default :func:`pictures_folder` of ``directory``), in place
    of the last run's ``check_*.png``.
    """
    if pictures is None and directory is not None:
        pictures = pictures_folder(directory)
    if pictures is not None:             # last run's views would mislead: this run writes its own
        for old in Path(pictures).glob("check_*.png"):
            old.unlink()
    with pictures_to(pictures):
        return _run_checks(number, directory, functions)


def _run_checks(number, directory, functions) -> list:
    problems, refused = {}, {}
    if functions is None:
        folder = Path(directory)
        if not folder.is_dir():
            raise FileNotFoundError(f"{folder}: no such folder (make it with "
                                    f"`volgi lesson start {lesson(number).number} {folder}`)")
        functions, problems = load_functions(number, folder)
        refused = refusals(number, folder, functions)
    outcomes = []
    for check, names in checks_of(number):
        label = check_name(check)
        missing = [n for n in names if n not in functions]
        if missing:
            why = "; ".join(problems.values()) or \
                f"no function named {', '.join(missing)} in the lesson's files"
            outcomes.append(CheckFailed(label, f"needs {', '.join(missing)}", detail=why))
            continue
        own = [refused[n] for n in names if n in refused]
        if own:
            outcomes.append(CheckFailed(label, "not your own code", detail=own[0]))
            continue
        try:
            outcomes.append(check(*(functions[n] for n in names)))
        except CheckFailed as e:
            outcomes.append(e)
        except NotImplementedError as e:   # raised deep inside the renderer
            outcomes.append(NotDone(label, str(e) if str(e) in names else " / ".join(names)))
        except Exception as e:  # a student's function failing deep inside the renderer
            outcomes.append(CheckFailed(label, "while running your functions",
                                        detail=f"raised {type(e).__name__}: {error_text(e)}"))
    return outcomes


def report(number, outcomes) -> str:
    """The text ``volgi lesson check`` prints."""
    les = lesson(number)
    passed = sum(isinstance(o, Passed) for o in outcomes)
    lines = [f"lesson {les.number}: {les.title}"]
    lines += [str(o) for o in outcomes]
    verdict = "PASS" if passed == len(outcomes) else "FAIL"
    lines.append(f"{verdict} lesson {les.number}: {passed} of {len(outcomes)} checks pass")
    return "\n".join(lines)
