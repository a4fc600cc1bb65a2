"""Native libraries' start-up lines, filtered at the file descriptor.

Warp's native library probes for a CUDA driver when it initialises and, on a
machine without one, writes ``Warp CUDA warning: Could not find or load the
NVIDIA CUDA driver...`` to the process's stderr on every run, below Python's
``sys.stderr`` (so :mod:`warnings` and :mod:`contextlib` cannot catch it).
:func:`dropping_native_lines` redirects file descriptor 2 for the duration of
a call and writes back every line but the ones named.
"""
from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from typing import Iterator

#: lines a backend's device probe prints natively on a machine without a CUDA
#: driver: noise where the CPU is the only device (a request for a CUDA backend
#: says in its own one-line error that none is found)
NO_CUDA_DRIVER_LINES = ("Could not find or load the NVIDIA CUDA driver",)


@contextlib.contextmanager
def dropping_native_lines(patterns=NO_CUDA_DRIVER_LINES) -> Iterator[None]:
    """Run the body with stderr (file descriptor 2) captured, then write the
    captured lines back to ``sys.stderr``, less those containing one of
    ``patterns``. Without a real stderr (no file descriptor) the body runs as is.

    Keep the body short: what it writes to stderr (a progress bar included)
    appears only when it ends.
    """
    try:
        fd = sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):
        yield
        return
    sys.stderr.flush()
    saved = os.dup(fd)
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), fd)
        try:
            yield
        finally:
            try:
                sys.stderr.flush()
            finally:
                os.dup2(saved, fd)
                os.close(saved)
            tmp.seek(0)
            kept = [line for line in tmp.read().decode("utf-8", "replace").splitlines(True)
                    if not any(p in line for p in patterns)]
            if kept:
                sys.stderr.write("".join(kept))
                sys.stderr.flush()
