"""The conftest's skip hook (:func:`tests.conftest.warp_cpu_jit_cause`) turns
only Warp's missing CPU compiler into a skip: an ``AttributeError`` raised in
Warp's ``build.py:build_cpu``, directly or as the cause of a wrapping error,
and nothing else, whatever its message says. Expected values: exceptions made
here with the origin they name (code compiled under Warp's file name)."""
from __future__ import annotations

import os

from tests.conftest import warp_cpu_jit_cause

WARP_BUILD = os.path.join(os.sep, "venv", "site-packages", "warp", "_src", "build.py")
SRC = ("def build_cpu():\n"
       "    llvm = None\n"
       "    return llvm.wp_compile_cpp()\n")


def _raised(fn):
    try:
        fn()
    except BaseException as e:  # noqa: BLE001 - the tests' own exceptions
        return e
    raise AssertionError("did not raise")


def _warp_build_cpu():
    ns = {}
    exec(compile(SRC, WARP_BUILD, "exec"), ns)
    ns["build_cpu"]()


def test_warp_build_cpu_attribute_error_is_the_cause():
    cause = warp_cpu_jit_cause(_raised(_warp_build_cpu))
    assert cause is not None and "warp/_src/build.py:build_cpu" in cause
    assert "wp_compile_cpp" in cause          # the skip reason carries the message


def test_wrapped_by_a_renderer_is_the_cause():
    def render():
        try:
            _warp_build_cpu()
        except AttributeError as e:
            raise RuntimeError("pathtrace: kernel build failed") from e
    assert warp_cpu_jit_cause(_raised(render)) is not None


def test_the_message_alone_is_not_the_cause():
    """A real failure that mentions the compiler, from elsewhere, stays a failure."""
    def elsewhere():
        raise AttributeError("'NoneType' object has no attribute 'wp_compile_cpp'")

    def assertion():
        assert False, "wp_compile_cpp"
    assert warp_cpu_jit_cause(_raised(elsewhere)) is None
    assert warp_cpu_jit_cause(_raised(assertion)) is None


def test_another_error_in_build_cpu_is_not_the_cause():
    def bad_flags():
        ns = {}
        exec(compile("def build_cpu():\n    raise ValueError('-mllvm requires one LLVM option')\n",
                     WARP_BUILD, "exec"), ns)
        ns["build_cpu"]()
    assert warp_cpu_jit_cause(_raised(bad_flags)) is None


WARP_CONTEXT = os.path.join(os.sep, "venv", "site-packages", "warp", "_src", "context.py")
REPLAY = ("def _raise_recorded_build_error(build_error):\n"
          "    replay = type(build_error)(*build_error.args)\n"
          "    raise replay from None\n")


def test_warps_replay_is_the_cause_only_without_the_cpu_jit():
    """A later load of a module whose CPU build failed re-raises the recorded
    error from ``context.py`` with its chain cut (seen on the H200, 2026-12-24):
    the cause where the machine has no CPU JIT, a failure where it has one."""
    ns = {}
    exec(compile(REPLAY, WARP_CONTEXT, "exec"), ns)
    first = _raised(_warp_build_cpu)
    replay = _raised(lambda: ns["_raise_recorded_build_error"](first))
    assert warp_cpu_jit_cause(replay, cpu_jit=False) is not None
    assert warp_cpu_jit_cause(replay, cpu_jit=True) is None
