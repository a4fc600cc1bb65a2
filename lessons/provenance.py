"""Where a student's function comes from: the checker runs the student's own code.

A check of a folder refuses a function whose code was not written in that
folder: the reference (``cpu_reference``, ``gpu_warp``, the core's
``volgi.frame`` and ``volgi.closed_forms``), the worked answers, or any other
file. A function of the student's own that merely calls one of those (a
wrapper, a ``functools.partial``, a re-export under another name) is refused
too, unless the lesson's starter file itself imports that helper for the
student to call (lesson 10's ``gpu_warp.sampling.trilinear``).

The code object is what is judged (``__code__.co_filename``), reached through
``__wrapped__`` (``functools.wraps``, ``lru_cache``), ``.func``
(``functools.partial``, a Warp kernel or function), ``__func__`` (a bound
method), ``pyfunc`` (``np.vectorize``) and ``__call__`` (an instance).
"""
from __future__ import annotations

import functools
import types
from pathlib import Path
from typing import Iterable, Iterator, Optional

_PROJECT = Path(__file__).resolve().parents[1]
#: the answers a student could call instead of writing them: packages and files
ANSWER_PLACES = (_PROJECT / "cpu_reference", _PROJECT / "gpu_warp",
                 _PROJECT / "volgi" / "frame.py", _PROJECT / "volgi" / "closed_forms.py")
#: a folder of worked answers (wherever a test suite keeps it) has this name
SOLUTIONS_FOLDER = "lesson_solutions"
#: where wrappers keep what they wrap: functools.wraps and lru_cache, partial and Warp
#: kernels, bound methods, np.vectorize
_WRAPPED = ("__wrapped__", "func", "__func__", "pyfunc")


def _inside(path: Path, place: Path) -> bool:
    return path == place or place in path.parents


def is_answer_file(path: Path) -> bool:
    """True for a reference file or a worked answer."""
    path = Path(path).resolve()
    return any(_inside(path, p) for p in ANSWER_PLACES) or SOLUTIONS_FOLDER in path.parts


def code_objects(obj, depth: int = 0) -> Iterator[types.CodeType]:
    """The code objects behind a callable, unwrapping what hides them."""
    if depth > 8 or obj is None:
        return
    code = getattr(obj, "__code__", None)
    if isinstance(code, types.CodeType):
        yield code
    if isinstance(obj, functools.partial):
        yield from code_objects(obj.func, depth + 1)
    for attr in _WRAPPED:
        inner = getattr(obj, attr, None)
        if inner is not None and inner is not obj and callable(inner):
            yield from code_objects(inner, depth + 1)
    if code is None and not isinstance(obj, (types.FunctionType, types.BuiltinFunctionType,
                                             functools.partial, type)):
        call = getattr(type(obj), "__call__", None)
        if isinstance(call, types.FunctionType):
            yield from code_objects(call, depth + 1)


def origin(obj) -> Optional[Path]:
    """The file the callable's outermost code was written in (None: no Python code)."""
    for code in code_objects(obj):
        return Path(code.co_filename).resolve()
    return None


def _names_used(code: types.CodeType) -> set:
    names = set(code.co_names)
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            names |= _names_used(const)
    return names


def _referenced(obj) -> Iterator[tuple[str, object]]:
    """The callables a function reaches: the globals its code names, its
    closure's cells, its defaults, and a partial's bound arguments."""
    seen = set()
    for code_owner in _owners(obj):
        glob = getattr(code_owner, "__globals__", {}) or {}
        names = _names_used(code_owner.__code__)
        modules = [glob[n] for n in names if isinstance(glob.get(n), types.ModuleType)]
        for name in names:
            if name in glob and callable(glob[name]):
                yield name, glob[name]
            for module in modules:           # ``T.opacity`` after ``import ... as T``
                value = getattr(module, name, None)
                if callable(value) and not isinstance(value, type):
                    yield f"{module.__name__}.{name}", value
        for cell in code_owner.__closure__ or ():
            try:
                value = cell.cell_contents
            except ValueError:           # an empty cell
                continue
            if callable(value) and id(value) not in seen:
                seen.add(id(value))
                yield getattr(value, "__name__", "a closure's function"), value
        for value in (code_owner.__defaults__ or ()) + tuple((code_owner.__kwdefaults__ or {})
                                                             .values()):
            if callable(value):
                yield getattr(value, "__name__", "a default"), value
    if isinstance(obj, functools.partial):
        for value in tuple(obj.args) + tuple(obj.keywords.values()):
            if callable(value):
                yield getattr(value, "__name__", "a bound argument"), value


def _owners(obj, depth: int = 0) -> Iterator[types.FunctionType]:
    if depth > 8 or obj is None:
        return
    if isinstance(obj, types.FunctionType):
        yield obj
    for attr in _WRAPPED:
        inner = getattr(obj, attr, None)
        if inner is not None and inner is not obj:
            yield from _owners(inner, depth + 1)


def _short(path: Path) -> str:
    """The file in words: a worked answer is not located (it would say where they are)."""
    if SOLUTIONS_FOLDER in path.parts:
        return "a worked answer"
    try:
        return str(path.relative_to(_PROJECT))
    except ValueError:
        return str(path)


def refusal(name: str, fn, folder: Path, allowed: Iterable = ()) -> Optional[str]:
    """Why the function ``name`` is not the student's own work, or None.

    Parameters
    ----------
    folder : Path
        The student's folder: the function's code must be written there.
    allowed : iterable
        Helpers the lesson's starter file imports for the student to call.
    """
    folder = Path(folder).resolve()
    where = origin(fn)
    if where is None:
        return (f"{name} is not a Python function written in your files "
                f"({type(fn).__name__}): write it in its starter file")
    if not _inside(where, folder):
        return (f"{name} comes from {_short(where)}, not from your folder: the check runs the "
                "code you write, so write it in its starter file")
    allowed_ids = {id(a) for a in allowed}
    for used, value in _referenced(fn):
        if id(value) in allowed_ids:
            continue
        inner = origin(value)
        if inner is not None and is_answer_file(inner) and not _inside(inner, folder):
            return (f"{name} calls {used} from {_short(inner)}: the check runs the code you "
                    "write, not the reference's or a worked answer")
    return None
