"""One bench per output folder, and a clean stop on SIGINT and SIGTERM.

Two benches writing one folder would each rewrite ``results.json`` with the
rows it knows, losing the other's. :func:`acquire` takes an exclusive,
non-blocking ``flock`` on ``<out>/.bench.lock`` (the store takes it when it
opens the folder); a second bench is refused with one line that names the
holder (:class:`BenchBusy`). The kernel drops the lock when its process ends,
however it ends (``kill -9`` included), so a stale lock file never blocks.
Within one process the lock is counted, so a resumed :class:`~bench.runner.Bench`
or a second :class:`~bench.store.ResultStore` on the same folder is fine.

While :func:`stop_on_signals` is active (``volgi bench``), SIGINT and SIGTERM
raise :class:`BenchInterrupted` in the main thread, so the bench unwinds,
writes its store and exits with ``128 + signal``. Inside :func:`critical` (the
store's file writes) the signal waits until the block ends, so no write is
cut half-way. Everything already stored is resumed by the next run
(:mod:`bench.store`: the journal, atomic files).
"""
from __future__ import annotations

import contextlib
import os
import signal
import socket
import threading
import time
from pathlib import Path

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None
    import msvcrt

LOCK_NAME = ".bench.lock"
#: exit status of a bench refused because its folder is in use (EX_TEMPFAIL)
EXIT_BUSY = 75
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class BenchBusy(RuntimeError):
    """Another bench holds the output folder (one line: folder and holder)."""


class BenchInterrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived while the bench ran; ``signum`` says which."""

    def __init__(self, signum: int):
        self.signum = int(signum)
        self.name = signal.Signals(signum).name
        super().__init__(self.name)


# --- the folder lock ----------------------------------------------------------

_HELD: dict[str, list] = {}          # lock path -> [fd, count] held by this process
_HELD_GUARD = threading.Lock()


def _try_lock(fd: int) -> bool:
    try:
        if fcntl is not None:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        else:  # pragma: no cover - Windows
            msvcrt.locking(fd, msvcrt.LK_NBLCK, 1)
    except OSError:
        return False
    return True


def acquire(out_dir, command: str = "") -> Path:
    """Hold ``out_dir`` for this process (counted); raises :class:`BenchBusy`
    when another process holds it."""
    path = Path(out_dir) / LOCK_NAME
    key = os.path.realpath(path)
    with _HELD_GUARD:
        if key in _HELD:
            _HELD[key][1] += 1
            return path
        fd = os.open(key, os.O_RDWR | os.O_CREAT, 0o644)
        if not _try_lock(fd):
            holder = os.read(fd, 4096).decode("utf-8", "replace").strip() or "unknown"
            os.close(fd)
            raise BenchBusy(f"{out_dir} is in use by another bench ({holder}); wait for it "
                            "to end or pass another --out")
        who = (f"pid {os.getpid()} on {socket.gethostname()} since "
               f"{time.strftime('%Y-%m-%dT%H:%M:%S')}" + (f": {command}" if command else ""))
        os.ftruncate(fd, 0)
        os.write(fd, (who.replace("\n", " ") + "\n").encode())
        _HELD[key] = [fd, 1]
    return path


def release(out_dir) -> None:
    """Undo one :func:`acquire`; the last one unlocks (the file stays, empty)."""
    key = os.path.realpath(Path(out_dir) / LOCK_NAME)
    with _HELD_GUARD:
        held = _HELD.get(key)
        if held is None:
            return
        held[1] -= 1
        if held[1] == 0:
            del _HELD[key]
            os.ftruncate(held[0], 0)
            os.close(held[0])          # closing drops the flock


# --- signals ------------------------------------------------------------------

_STATE = {"depth": 0, "pending": None}   # main thread only


def _on_signal(signum, frame) -> None:
    if _STATE["depth"] > 0:
        _STATE["pending"] = signum
        return
    raise BenchInterrupted(signum)


@contextlib.contextmanager
def stop_on_signals(signals=STOP_SIGNALS):
    """SIGINT and SIGTERM raise :class:`BenchInterrupted` while the block runs
    (main thread only; a signal the process ignores stays ignored)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {}
    for s in signals:
        handler = signal.getsignal(s)
        if handler is not signal.SIG_IGN:
            old[s] = handler
            signal.signal(s, _on_signal)
    try:
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)


@contextlib.contextmanager
def critical():
    """Hold back SIGINT and SIGTERM (as :func:`stop_on_signals` handles them)
    until the block ends: its file writes are not cut half-way."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _STATE["depth"] += 1
    try:
        yield
    finally:
        _STATE["depth"] -= 1
    if _STATE["depth"] == 0 and _STATE["pending"] is not None:
        signum, _STATE["pending"] = _STATE["pending"], None
        raise BenchInterrupted(signum)
