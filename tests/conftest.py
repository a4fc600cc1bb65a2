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


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """Without the CPU JIT, a CUDA test that builds its reference on Warp's CPU
    device is skipped, saying so, instead of failing in warp-clang's absence."""
    outcome = yield
    rep = outcome.get_result()
    if WARP_CPU_JIT or call.excinfo is None or rep.when != "call":
        return
    if "wp_compile_cpp" in str(call.excinfo.value) or "wp_compile_cpp" in str(rep.longrepr):
        rep.outcome = "skipped"
        rep.longrepr = (str(item.path), item.location[1] or 0,
                        "Skipped: Warp's CPU JIT (warp-clang) is not on this machine")
