"""Files a reader can hold: no file over 500 lines, no function over 80.

A Warp kernel that must be spelled out in one body (Warp inlines ``wp.func``
calls, but a kernel's control flow over slices cannot be split across
launches without changing what it computes) is listed in
:data:`LONG_KERNELS` with the reason.

``python -m tests.test_code_size`` prints every file and function over the limits.
"""
from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = ("volgi", "cpu_reference", "gpu_warp", "bench", "lessons", "tests", "volgi_explore")
MAX_FILE_LINES = 500
MAX_FUNCTION_LINES = 80

# "path:function" -> why it is one body
_PATH_LOOP = ("the path loop carries throughput, position, direction and RNG state from "
              "stage to stage, and Warp functions hand state back only by value")
LONG_KERNELS: dict[str, str] = {
    "gpu_warp/pathtrace_kernel.py:make_pathtrace_kernel": _PATH_LOOP,
    "gpu_warp/pathtrace_kernel.py:pathtrace_kernel": _PATH_LOOP,
}


def python_files():
    for folder in FOLDERS:
        yield from sorted((ROOT / folder).rglob("*.py"))


def long_files():
    for p in python_files():
        n = len(p.read_text(encoding="utf-8").splitlines())
        if n > MAX_FILE_LINES:
            yield str(p.relative_to(ROOT)), n


def long_functions():
    for p in python_files():
        tree = ast.parse(p.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION_LINES:
                    yield f"{p.relative_to(ROOT)}:{node.name}", n


def test_no_file_over_the_limit():
    bad = [f"{p}: {n} lines" for p, n in long_files()]
    assert not bad, "\n".join(bad)


def test_no_function_over_the_limit():
    bad = [f"{k}: {n} lines" for k, n in long_functions() if k not in LONG_KERNELS]
    assert not bad, "\n".join(bad)


def test_the_exceptions_are_still_needed():
    found = {k for k, _ in long_functions()}
    stale = sorted(set(LONG_KERNELS) - found)
    assert not stale, f"listed as long but not (any more): {stale}"


def test_the_counter_counts():
    """This very module has functions; the counter must see their lengths."""
    tree = ast.parse(Path(__file__).read_text(encoding="utf-8"))
    assert any(isinstance(n, ast.FunctionDef) and n.end_lineno > n.lineno for n in ast.walk(tree))


if __name__ == "__main__":
    for p, n in long_files():
        print(f"file     {p}: {n}")
    for k, n in long_functions():
        print(f"function {k}: {n}")
