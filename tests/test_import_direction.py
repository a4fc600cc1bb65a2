"""The layers point one way: core <- backends <- API <- bench, lessons <- CLI.

Walks every module's imports with :mod:`ast` (no import is executed) and fails
on an arrow from a lower layer to a higher one, on an import between the two
backends, and on a project import placed inside a function (the usual way to
hide a cycle). Third-party imports inside functions are fine: they keep heavy
optional libraries (matplotlib, mitsuba, pyvista, torch) off the start-up path.

``python -m tests.test_import_direction`` prints the arrows per folder pair.
"""
from __future__ import annotations

import ast
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("volgi", "cpu_reference", "gpu_warp", "bench", "lessons", "volgi_explore")

# layer of a module; a module may import only from its own layer or below
API_MODULES = {"volgi.render", "volgi.pilot"}
TOP_MODULES = {"volgi.cli", "volgi.cli_plan"}


def layer(module: str) -> int:
    if module in TOP_MODULES or module.split(".")[0] == "volgi_explore":
        return 4
    top = module.split(".")[0]
    if top in ("bench", "lessons"):
        return 3
    if module in API_MODULES:
        return 2
    if top in ("cpu_reference", "gpu_warp"):
        return 1
    return 0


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


def imports(path: Path):
    """Yield ``(target_module, lineno, inside_function)`` for project imports."""
    module = _module_name(path)
    tree = ast.parse(path.read_text(encoding="utf-8"))
    funcs = [n for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))]
    inner = {id(n) for f in funcs for n in ast.walk(f) if n is not f}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            target = _resolve(module, path.name == "__init__.py", node)
            names = [target]
            # "from pkg import sub" may name a submodule
            names += [f"{target}.{a.name}" for a in node.names
                      if (ROOT / Path(*target.split("."), a.name)).with_suffix(".py").exists()
                      or (ROOT / Path(*target.split("."), a.name)).is_dir()]
        else:
            continue
        for name in names:
            if name.split(".")[0] in PACKAGES:
                yield name, node.lineno, id(node) in inner


def project_files():
    for pkg in PACKAGES:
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


def _rel(path: Path) -> str:
    return str(path.relative_to(ROOT))


def test_no_arrow_points_up():
    bad = [f"{_rel(p)}:{ln}: {s} (layer {layer(s)}) imports {t} (layer {layer(t)})"
           for s, t, ln, _, p in edges() if layer(t) > layer(s)]
    assert not bad, "\n".join(bad)


def test_backends_do_not_import_each_other():
    bad = [f"{_rel(p)}:{ln}: {s} imports {t}" for s, t, ln, _, p in edges()
           if layer(s) == 1 and layer(t) == 1 and s.split(".")[0] != t.split(".")[0]]
    assert not bad, "\n".join(bad)


def test_no_project_import_inside_a_function():
    bad = [f"{_rel(p)}:{ln}: {s} imports {t} inside a function"
           for s, t, ln, inside, p in edges() if inside]
    assert not bad, "\n".join(bad)


def test_the_walk_sees_imports():
    """Guard against a walker that finds nothing and so passes everything."""
    found = {(s.split(".")[0], t.split(".")[0]) for s, t, *_ in edges()}
    assert ("cpu_reference", "volgi") in found and ("bench", "volgi") in found


def folder_arrows() -> Counter:
    return Counter((s.split(".")[0], t.split(".")[0]) for s, t, *_ in edges()
                   if s.split(".")[0] != t.split(".")[0])


if __name__ == "__main__":
    for (a, b), n in sorted(folder_arrows().items()):
        print(f"{a:14s} -> {b:14s} {n:4d}")
    inside = sum(1 for e in edges() if e[3])
    print(f"project imports inside functions: {inside}")
