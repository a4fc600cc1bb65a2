"""Value checks of the scene validator, driven by the schema's :class:`Key`.

:class:`Checker` turns a raw TOML value into a normalised one or raises a
one-line :class:`SceneError` ``file: key: expected ..., got ...``. The type,
range and limit of a key come from its :class:`volgi.scene_schema.Key`
(:meth:`Checker.check`); the section parsers in :mod:`volgi.scene_io` add the
rules that tie keys together.
"""
from __future__ import annotations

import difflib
import math
from pathlib import Path
from typing import Any, Optional, Sequence

from .errors import SceneError
from .scene_schema import KEYS, SIMPLE_KINDS, Key, default_of, range_words


def show(value: Any) -> str:
    """Compact TOML-like rendering of a value for error messages."""
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(show(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {show(v)}" for k, v in value.items()) + "}"
    return repr(value)


def did_you_mean(word: str, options: Sequence[str]) -> str:
    """``; did you mean 'x'?`` for a close option, else the list of options."""
    close = difflib.get_close_matches(word, list(options), n=1, cutoff=0.6)
    if not close:  # 'multiple_scattering' -> 'multiple'
        close = [o for o in options if len(o) >= 3 and (word.startswith(o) or o.startswith(word))]
    if close:
        return f"; did you mean {close[0]!r}?"
    return f"; expected one of {', '.join(options)}"


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


class Checker:
    """Builds one-line errors for a scene file: ``file: key: message``.

    ``where`` names the file (``<scene>`` for a dict without one); ``root`` is
    the folder relative volume paths are resolved against.
    """

    def __init__(self, path: Optional[Path], root: Optional[Path] = None):
        self.path = path
        self.where = str(path) if path is not None else "<scene>"
        self.root = root if root is not None else (path.parent if path is not None
                                                   else Path.cwd())

    def error(self, key: str, message: str) -> SceneError:
        return SceneError(f"{self.where}: {key}: {message}")

    def fail(self, key: str, expected: str, value: Any) -> SceneError:
        hint = ""
        if isinstance(value, float) and value.is_integer() and "integer" in expected:
            hint = f" (a float in TOML; write {int(value)})" if abs(value) < 1e16 else \
                " (a float in TOML)"
        return self.error(key, f"expected {expected}, got {show(value)}{hint}")

    # ---- structure -------------------------------------------------------
    def table(self, value: Any, key: str) -> dict:
        if not isinstance(value, dict):
            raise self.fail(key, "a table", value)
        return value

    def known(self, table: dict, allowed: Sequence[str], prefix: str, what: str = "key") -> None:
        for k in table:
            if k not in allowed:
                raise self.error(f"{prefix}{k}", f"unknown {what}{did_you_mean(str(k), allowed)}")

    # ---- the schema's kinds ---------------------------------------------
    def check(self, k: Key, value: Any, key: Optional[str] = None) -> Any:
        """``value`` checked against ``k``'s kind, range and limit (one of
        :data:`volgi.scene_schema.SIMPLE_KINDS`); ``key`` overrides the name
        in messages (``transfer.labels.3.albedo`` for ``<label>``)."""
        key = key or k.key
        if k.kind == "string":
            return self.string(value, key)
        if k.kind == "choice":
            return self.choice(value, key, k.choices)
        if k.kind == "integer":
            return self.integer(value, key, k.lo, k.limit, k.why)
        if k.kind == "number":
            return self.number(value, key, k.lo, k.hi, k.lo_open, k.hi_open, k.limit, k.why,
                               noun="degrees" if k.unit == "degrees" else "a number")
        if k.kind == "rgb":
            return self.numbers(value, key, 3, k.lo, k.hi, k.lo_open, k.limit, scalar_ok=True)
        if k.kind == "vec3":
            return self.numbers(value, key, 3, k.lo, k.hi, k.lo_open, k.limit)
        if k.kind == "direction":
            v = self.numbers(value, key, 3)
            if not any(v):
                raise self.fail(key, "a non-zero vector", value)
            return v
        raise TypeError(f"{k.key}: kind {k.kind!r} is checked by its section parser, "
                        f"not one of {SIMPLE_KINDS}")

    def get(self, table: dict, key: str) -> Any:
        """``table[name]`` checked by the schema's ``key`` (dotted), or the
        key's default (unchecked) when the table does not give it."""
        name = key.rpartition(".")[2]
        return self.check(KEYS[key], table[name]) if name in table else default_of(key)

    # ---- scalars ---------------------------------------------------------
    def number(self, value: Any, key: str, lo: Optional[float] = None,
               hi: Optional[float] = None, lo_open: bool = False, hi_open: bool = False,
               limit: Optional[float] = None, why: str = "", noun: str = "a number") -> float:
        ok = _is_number(value)
        if ok:
            x = float(value)
            ok = math.isfinite(x)
            if ok and lo is not None:
                ok = x > lo if lo_open else x >= lo
            if ok and hi is not None:
                ok = x < hi if hi_open else x <= hi
            if ok and limit is not None:
                ok = abs(x) <= limit
        if not ok:
            reason = f" ({why})" if why and limit is not None else ""
            raise self.fail(key, noun + range_words(lo, hi, lo_open, hi_open, limit) + reason,
                            value)
        return float(value)

    def integer(self, value: Any, key: str, lo: Optional[int] = None,
                limit: Optional[int] = None, why: str = "") -> int:
        ok = isinstance(value, int) and not isinstance(value, bool)
        ok = ok and (lo is None or value >= lo) and (limit is None or value <= limit)
        if not ok:
            reason = f" ({why})" if why and limit is not None else ""
            raise self.fail(key, "an integer" + range_words(lo, None, False, False, limit)
                            + reason, value)
        return int(value)

    def string(self, value: Any, key: str) -> str:
        if not isinstance(value, str):
            raise self.fail(key, "a string", value)
        return value

    def choice(self, value: Any, key: str, options: Sequence[str]) -> str:
        if not isinstance(value, str) or value not in options:
            hint = (did_you_mean(value, options) if isinstance(value, str)
                    else f"; expected one of {', '.join(options)}")
            raise self.error(key, f"unknown value {show(value)}{hint}")
        return value

    # ---- vectors ---------------------------------------------------------
    def numbers(self, value: Any, key: str, n: int, lo: Optional[float] = None,
                hi: Optional[float] = None, lo_open: bool = False,
                limit: Optional[float] = None, scalar_ok: bool = False) -> tuple[float, ...]:
        """``n`` finite numbers in a range (a scalar is broadcast when ``scalar_ok``)."""
        expected = f"{n} numbers" + range_words(lo, hi, lo_open, False, limit)
        if scalar_ok and not isinstance(value, (list, tuple)):
            expected += " (or one number)"
        if scalar_ok and _is_number(value):
            value_list = [value] * n
        elif isinstance(value, (list, tuple)) and len(value) == n:
            value_list = list(value)
        else:
            raise self.fail(key, expected, value)
        try:
            return tuple(self.number(v, key, lo, hi, lo_open, False, limit) for v in value_list)
        except SceneError:
            raise self.fail(key, expected, value) from None
