"""The layers point one way: core <- backends <- measurement <- bench, lessons <-
the explorer <- CLI.

Every top-level package is a room on a floor (:data:`FLOORS`). The test walks
every module's imports with :mod:`ast` (no import is executed) and fails on

- an arrow from a lower floor to a higher one;
- an arrow between two rooms of one floor (the two backends; bench and lessons);
- a project import inside a function that leaves its own room (a lazy import
  inside a room is how a backend loads its stage code on the first render; one
  that crosses rooms is the usual way to hide a cycle);
- a hop the walk could not see: ``importlib.import_module`` / ``__import__``
  of another room's module, or a ``"room.module:function"`` string naming one
  (what the registry's entries used to be).

There is no per-module exemption. ``python -m tests.test_import_direction``
prints the floors and the arrows per room pair.
"""
from __future__ import annotations

import ast
import functools
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: room (top-level package) -> floor; a room may import only from its own floor's
#: room or from lower floors
FLOORS = {"volgi": 0, "cpu_reference": 1, "gpu_warp": 1, "measure": 2,
          "bench": 3, "lessons": 3, "volgi_explore": 4, "volgi_cli": 5}
ROOMS = tuple(FLOORS)
DYNAMIC_IMPORTS = {"import_module", "__import__"}


def room(module: str) -> str:
    return module.split(".")[0]


def floor(module: str) -> int:
    return FLOORS[room(module)]


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _resolve(module: str, is_pkg: bool, node: ast.ImportFrom) -> str:
    if node.level == 0:
        return node.module or ""
    base = module.split(".") if is_pkg else module.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


@functools.lru_cache(maxsize=None)
def _is_module(name: str) -> bool:
    path = ROOT / Path(*name.split("."))
    return path.with_suffix(".py").exists() or (path / "__init__.py").exists()


@functools.lru_cache(maxsize=None)
def _parse(path: Path) -> ast.Module:
    return ast.parse(path.read_text(encoding="utf-8"))


def _inner_nodes(tree: ast.Module) -> set:
    funcs = [n for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))]
    return {id(n) for f in funcs for n in ast.walk(f) if n is not f}


def imports(path: Path):
    """Yield ``(target_module, lineno, inside_function)`` for project imports."""
    module = _module_name(path)
    tree = _parse(path)
    inner = _inner_nodes(tree)
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            target = _resolve(module, path.name == "__init__.py", node)
            # "from pkg import sub" may name a submodule
            names = [target] + [f"{target}.{a.name}" for a in node.names
                                if _is_module(f"{target}.{a.name}")]
        else:
            continue
        for name in names:
            if room(name) in FLOORS:
                yield name, node.lineno, id(node) in inner


def project_files():
    for pkg in ROOMS:
        yield from sorted((ROOT / pkg).rglob("*.py"))


def edges():
    """``(source_module, target_module, lineno, inside_function, path)`` for every arrow."""
    out = []
    for path in project_files():
        src = _module_name(path)
        for target, line, inside in imports(path):
            if target != src:
                out.append((src, target, line, inside, path))
    return out


def _docstrings(tree: ast.Module) -> set:
    nodes = [tree] + [n for n in ast.walk(tree)
                      if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef))]
    return {id(n.body[0].value) for n in nodes
            if n.body and isinstance(n.body[0], ast.Expr)
            and isinstance(n.body[0].value, ast.Constant)}


def _names_module(text: str) -> str | None:
    """The project module a ``"room.module"`` or ``"room.module:attr"`` string names."""
    name = text.split(":")[0]
    if name.count(".") and room(name) in FLOORS and name.replace(".", "").replace("_", "").isalnum():
        return name if _is_module(name) else None
    return None


def hidden_hops():
    """``(path, lineno, source, named_module)`` for strings that reach another room."""
    out = []
    for path in project_files():
        src = _module_name(path)
        tree = _parse(path)
        docs = _docstrings(tree)
        for node in ast.walk(tree):
            if (isinstance(node, ast.Constant) and isinstance(node.value, str)
                    and id(node) not in docs):
                target = _names_module(node.value)
                if target and room(target) != room(src):
                    out.append((path, node.lineno, src, target))
    return out


def dynamic_imports():
    """``(path, lineno, source)`` for every ``import_module``/``__import__`` call."""
    out = []
    for path in project_files():
        for node in ast.walk(_parse(path)):
            if isinstance(node, ast.Call):
                f = node.func
                name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
                if name in DYNAMIC_IMPORTS:
                    out.append((path, node.lineno, _module_name(path), node))
    return out


def _rel(path: Path) -> str:
    return str(path.relative_to(ROOT))


def test_every_package_has_a_floor():
    packages = {p.parent.name for p in ROOT.glob("*/__init__.py")} - {"tests"}
    assert packages <= set(FLOORS), f"packages with no floor: {sorted(packages - set(FLOORS))}"


def test_no_arrow_points_up():
    bad = [f"{_rel(p)}:{ln}: {s} (floor {floor(s)}) imports {t} (floor {floor(t)})"
           for s, t, ln, _, p in edges() if floor(t) > floor(s)]
    assert not bad, "\n".join(bad)


def test_rooms_of_one_floor_do_not_import_each_other():
    bad = [f"{_rel(p)}:{ln}: {s} imports {t}" for s, t, ln, _, p in edges()
           if floor(s) == floor(t) and room(s) != room(t)]
    assert not bad, "\n".join(bad)


def test_imports_inside_functions_stay_in_their_room():
    bad = [f"{_rel(p)}:{ln}: {s} imports {t} inside a function"
           for s, t, ln, inside, p in edges() if inside and room(s) != room(t)]
    assert not bad, "\n".join(bad)


def test_no_string_names_a_module_of_another_room():
    bad = [f"{_rel(p)}:{ln}: {s} names {t} in a string" for p, ln, s, t in hidden_hops()]
    assert not bad, "\n".join(bad)


def _module_strings(path: Path) -> set:
    """Every project module a (non-docstring) string of ``path`` names."""
    tree = _parse(path)
    docs = _docstrings(tree)
    return {m for n in ast.walk(tree)
            if isinstance(n, ast.Constant) and isinstance(n.value, str) and id(n) not in docs
            for m in [_names_module(n.value)] if m}


def _in_own_package(arg) -> bool:
    """Whether ``arg`` is an f-string that starts with ``{__package__}.``."""
    if not (isinstance(arg, ast.JoinedStr) and len(arg.values) >= 2):
        return False
    head, dot = arg.values[0], arg.values[1]
    return (isinstance(head, ast.FormattedValue) and isinstance(head.value, ast.Name)
            and head.value.id == "__package__" and isinstance(dot, ast.Constant)
            and str(dot.value).startswith("."))


def test_dynamic_imports_name_their_own_room():
    """An ``import_module`` of a constant must name its own room; one of a
    computed name may only sit in a file whose module names are all of its own
    room (the course's lesson table, ``lessons.lessonNN_*``, is such a file), or
    be ``f"{__package__}...."``, which is its own package by construction (a
    backend loading the file its light model's registry entry names)."""
    bad = []
    for path, ln, src, call in dynamic_imports():
        arg = call.args[0] if call.args else None
        if _in_own_package(arg):
            continue
        if isinstance(arg, ast.Constant):
            ok = isinstance(arg.value, str) and room(arg.value) == room(src)
        else:
            names = _module_strings(path)
            ok = bool(names) and all(room(m) == room(src) for m in names)
        if not ok:
            bad.append(f"{_rel(path)}:{ln}: {src} imports a module by a name the walk cannot see")
    assert not bad, "\n".join(bad)


def test_the_walk_sees_imports():
    """Guard against a walker that finds nothing and so passes everything: the
    backends' registration and the measurement layer's wiring are arrows it sees."""
    found = {(room(s), t) for s, t, *_ in edges()}
    assert ("cpu_reference", "volgi.registry") in found
    assert ("gpu_warp", "volgi.registry") in found
    assert ("measure", "cpu_reference") in found and ("measure", "gpu_warp") in found
    assert ("volgi_cli", "measure") in found


def test_the_hop_finder_sees_an_entry_string():
    """The string rule would have caught the old registry entries."""
    assert _names_module("gpu_warp.slicer:render_half_angle") == "gpu_warp.slicer"
    assert _names_module("cpu_reference.methods") == "cpu_reference.methods"
    assert _names_module("half_angle") is None and _names_module("a.b c") is None


def test_every_registry_entry_is_served_by_its_family():
    """The callables the backends register serve every entry the registry names."""
    from volgi.registry import METHODS, family_runner
    for name, info in METHODS.items():
        for family, entry in info.entry.items():
            assert entry in family_runner(family).entries, (name, family, entry)


def folder_arrows() -> Counter:
    return Counter((room(s), room(t)) for s, t, *_ in edges() if room(s) != room(t))


if __name__ == "__main__":
    for f in sorted(set(FLOORS.values())):
        print(f"floor {f}: {', '.join(r for r in ROOMS if FLOORS[r] == f)}")
    for (a, b), n in sorted(folder_arrows().items()):
        print(f"{a:14s} -> {b:14s} {n:4d}")
    up = sum(1 for s, t, *_ in edges() if floor(t) > floor(s))
    inside = sum(1 for e in edges() if e[3])
    print(f"arrows up: {up}; hidden hops: {len(hidden_hops())}; "
          f"project imports inside functions (own room): {inside}")
