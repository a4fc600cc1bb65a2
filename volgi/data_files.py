"""The package's shipped data files (``volgi/data/``), or a caller's file in their place."""
from __future__ import annotations

from importlib import resources


def data_text(name: str, path=None) -> str:
    """The text of ``volgi/data/<name>``, or of ``path`` when given; a missing
    file raises ``FileNotFoundError`` for the caller to name in one line."""
    if path is None:
        return resources.files("volgi").joinpath("data", name).read_text()
    with open(path, encoding="utf-8") as f:
        return f.read()
