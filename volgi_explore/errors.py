"""The CLI's one-line error, for the page."""
from __future__ import annotations

#: Errors a user can cause; the CLI prints them in one line (``volgi_cli.main.main``).
USER_ERRORS = (ValueError, RuntimeError, OSError, FloatingPointError, ImportError)


def error_line(exc: BaseException) -> str:
    """``volgi: error: <first line>``, as ``volgi render`` prints it."""
    text = str(exc)
    msg = text.splitlines()[0] if text else type(exc).__name__
    return f"volgi: error: {msg}"
