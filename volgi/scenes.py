"""The built-in scenes: ``volgi/scene_files/*.toml`` (package data), by name.

Each reproduces a figure of the seed slides (see its ``description``).
"""
from __future__ import annotations

import difflib
import os
from pathlib import Path

from .errors import SceneError


def scenes_dir() -> Path:
    """The folder of the built-in scene files (``volgi/scene_files``)."""
    return Path(__file__).resolve().parent / "scene_files"


def builtin_scenes() -> dict[str, Path]:
    """Built-in scene names (file stems) mapped to their TOML files, sorted by name."""
    return {p.stem: p for p in sorted(scenes_dir().glob("*.toml"))}


def scene_path(name_or_path: str | os.PathLike) -> Path:
    """Resolve a built-in scene name (``"cloud"``) or a path to a TOML file.

    Raises
    ------
    SceneError
        Neither a built-in name nor an existing file (with a did-you-mean).
    """
    builtins = builtin_scenes()
    key = str(name_or_path)
    if key in builtins:
        return builtins[key]
    p = Path(name_or_path).expanduser()
    if p.is_file():
        return p
    suffix = Path(key).suffix.lower()
    # a name or a .toml file may be a misspelt built-in; another file name is not
    # (`sphere.vdb` is no `sphere`)
    close = [] if suffix not in ("", ".toml") else difflib.get_close_matches(
        Path(key).stem if suffix == ".toml" else key, list(builtins), n=1, cutoff=0.6)
    hint = f"; did you mean {close[0]!r}?" if close else \
        f"; built-in scenes: {', '.join(builtins)}"
    raise SceneError(f"{key}: not a built-in scene or a scene file{hint}")
