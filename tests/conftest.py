"""Shared pytest set-up: headless VTK through OSMesa, small scenes."""
import os

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkOSOpenGLRenderWindow")
os.environ.setdefault("MPLBACKEND", "Agg")

import measure  # noqa: E402,F401  (wires both backends: tests render through volgi.render)

import pytest  # noqa: E402


def _warp_cpu_jit() -> bool:
    """Whether Warp can compile for its CPU device (the GPU machine's staged
    Warp leaves out warp-clang, which a call may not carry)."""
    try:
        import warp as wp
        return bool(wp.is_cpu_available())
    except Exception:  # noqa: BLE001 - no Warp at all: its tests fail on their own
        return True


WARP_CPU_JIT = _warp_cpu_jit()


def _innermost_frame(tb):
    while tb.tb_next is not None:
        tb = tb.tb_next
    return tb.tb_frame.f_code


def warp_cpu_jit_cause(exc: BaseException, cpu_jit: bool | None = None):
    """Where a failure is Warp's missing CPU compiler, the cause in one line,
    else None. The match is on the exception's type and origin, not on its
    message: an ``AttributeError`` raised in Warp's own ``build.py:build_cpu``
    (``runtime.llvm`` is None without warp-clang), here or anywhere down the
    exception's ``__cause__`` / ``__context__`` chain (a renderer that wraps it),
    or, on a machine without the CPU JIT (``cpu_jit``, default
    :data:`WARP_CPU_JIT`), Warp's replay of that recorded build failure to a
    later kernel load (``context.py:_raise_recorded_build_error``, ``from None``)."""
    cpu_jit = WARP_CPU_JIT if cpu_jit is None else cpu_jit
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        tb = exc.__traceback__
        if isinstance(exc, AttributeError) and tb is not None:
            code = _innermost_frame(tb)
            parts = os.path.normpath(code.co_filename).split(os.sep)
            if code.co_name == "build_cpu" and parts[-1] == "build.py" and "warp" in parts:
                return (f"{type(exc).__name__} in {'/'.join(parts[-3:])}:{code.co_name}: "
                        f"{exc}")
            if (code.co_name == "_raise_recorded_build_error" and "warp" in parts
                    and not cpu_jit):       # Warp replays that failure, its chain cut
                return (f"{type(exc).__name__} replayed by {'/'.join(parts[-3:])}:"
                        f"{code.co_name}: {exc}")
        exc = exc.__cause__ or exc.__context__
    return None


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """Without the CPU JIT, a CUDA test that builds its reference on Warp's CPU
    device (in the test or in a fixture's setup) is skipped, saying so and why
    (the exception and where Warp raised it), instead of failing in warp-clang's absence. Any other failure, one
    whose message merely mentions the compiler included, stays a failure."""
    outcome = yield
    rep = outcome.get_result()
    if WARP_CPU_JIT or call.excinfo is None or rep.when not in ("setup", "call"):
        return
    cause = warp_cpu_jit_cause(call.excinfo.value)
    if cause is not None:
        rep.outcome = "skipped"
        rep.longrepr = (str(item.path), item.location[1] or 0,
                        f"Skipped: Warp's CPU JIT (warp-clang) is not on this machine ({cause})")
