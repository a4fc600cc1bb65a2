"""Bench results on disk: ``results.json`` and ``results.csv``, atomic, resumable.

One row per run (scene x method x backend x settings). Rows are keyed by
:func:`row_key` (scene, method, backend, settings and the scene's hash); a
resumed run loads the file, keeps rows whose status is ``"ok"`` and skips them.
Every write of ``results.json``/``results.csv`` goes to a temporary file in the
output folder and is moved into place with :func:`os.replace`, so an
interrupted run leaves the last complete file behind.

Rewriting both files after every row would cost O(rows^2) over a long run, so
each row is first appended (one JSON line, flushed) to ``results.journal.jsonl``
and the two files are rewritten at most every :data:`WRITE_INTERVAL_S`
seconds and at the end; loading replays the journal over ``results.json``
(a line cut short by a crash is ignored), then the journal is emptied.

One bench at a time: the store holds ``.bench.lock`` in the folder while it
is open (:mod:`bench.locking`; a second bench is refused in one line), and
its writes finish before a SIGINT/SIGTERM is acted on (:func:`~bench.locking.critical`).
"""
from __future__ import annotations

import csv
import io
import json
import math
import os
import time
from pathlib import Path
from typing import Iterable, Optional

from volgi.imageio import write_text_atomic

from .locking import acquire, critical, release

SCHEMA = 1
#: Least time between two rewrites of results.json/csv while rows arrive.
WRITE_INTERVAL_S = 5.0
#: Columns first in the CSV, in this order; every other key follows sorted.
CSV_LEAD = ("scene", "method", "backend", "settings", "role", "status", "reason",
            "time_median", "time_min", "time_max", "time_std", "compile_s", "repeats",
            "ref_name", "ref_rel_l2", "ref_rmse", "ref_psnr", "ref_ssim", "ref_de_mean",
            "ref_de_p95", "ref_noise_rel_l2", "pt_rel_l2", "pt_rmse", "pt_psnr", "pt_ssim",
            "pt_de_mean", "pt_de_p95", "pt_noise_rel_l2", "features", "device",
            "git_commit", "scene_hash", "key")


def settings_str(settings: dict) -> str:
    """Settings as a stable ``k=v;k=v`` string (sorted keys; ``-`` when empty)."""
    if not settings:
        return "-"
    return ";".join(f"{k}={settings[k]}" for k in sorted(settings))


def row_key(scene: str, method: str, backend: str, settings: dict, scene_hash: str) -> str:
    """The resume key of a run."""
    return "|".join((scene, method, backend, settings_str(settings), scene_hash))


def _encode(v):
    """JSON-safe value: non-finite floats become the strings ``inf``, ``-inf``, ``nan``."""
    if isinstance(v, float) and not math.isfinite(v):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
    if isinstance(v, dict):
        return {k: _encode(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_encode(x) for x in v]
    return v


_NONFINITE = {"inf": math.inf, "-inf": -math.inf, "nan": math.nan}
#: Keys whose values are text, never decoded as non-finite numbers.
_TEXT_KEYS = {"scene", "method", "backend", "role", "status", "reason", "key", "ref_name",
              "features", "features_key", "device", "git_commit", "scene_hash", "notes",
              "image", "npy", "settings_str"}


def _decode_row(row: dict) -> dict:
    out = {}
    for k, v in row.items():
        if k not in _TEXT_KEYS and isinstance(v, str) and v in _NONFINITE:
            v = _NONFINITE[v]
        out[k] = v
    return out


class ResultStore:
    """Rows of one bench output folder.

    Parameters
    ----------
    out_dir : str or Path
        Holds ``results.json`` and ``results.csv``.
    resume : bool
        Load the rows already there (default). With False an existing file is
        replaced at the first write.
    owner : str
        What holds the folder (the bench command), for another bench's refusal.
    stem : str
        The files' name: ``<stem>.json``, ``<stem>.csv``, ``<stem>.journal.jsonl``
        (a study of :mod:`bench.study` uses its name, so several share a folder).

    Raises
    ------
    bench.locking.BenchBusy
        Another process holds the folder.
    """

    def __init__(self, out_dir, resume: bool = True, owner: str = "", stem: str = "results"):
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        acquire(self.out_dir, owner)             # before anything is read
        self._open, self._dirty, self._journal_checked = True, False, False
        self.json_path = self.out_dir / f"{stem}.json"
        self.csv_path = self.out_dir / f"{stem}.csv"
        self.journal_path = self.out_dir / f"{stem}.journal.jsonl"
        self.rows: dict[str, dict] = {}
        self.meta: dict = {}
        self._last_write = 0.0
        try:
            self._load(resume)
        except BaseException:
            self.close()
            raise

    def _load(self, resume: bool) -> None:
        """The rows of ``results.json`` with the journal replayed over them."""
        if resume and self.json_path.exists():
            data = json.loads(self.json_path.read_text(encoding="utf-8"))
            self.meta = data.get("meta", {})
            for row in data.get("rows", []):
                row = _decode_row(row)
                self.rows[row["key"]] = row
        if resume and self.journal_path.exists():
            for line in self.journal_path.read_text(encoding="utf-8").splitlines():
                try:
                    row = _decode_row(json.loads(line))
                except json.JSONDecodeError:  # the line a crash cut short
                    continue
                self.rows[row["key"]] = row
        elif not resume and self.journal_path.exists():
            self.journal_path.unlink()

    # --- queries -----------------------------------------------------------
    def done(self, key: str) -> bool:
        """True when ``key`` finished successfully (a resumed run skips it)."""
        row = self.rows.get(key)
        return row is not None and row.get("status") == "ok"

    def get(self, key: str) -> Optional[dict]:
        return self.rows.get(key)

    def ok_rows(self) -> list[dict]:
        return [r for r in self.rows.values() if r.get("status") == "ok"]

    def all_rows(self) -> list[dict]:
        return list(self.rows.values())

    # --- updates -----------------------------------------------------------
    def add(self, row: dict, write: bool = True) -> None:
        """Add or replace a row (by its ``key``): journal it at once, and rewrite
        both files when :data:`WRITE_INTERVAL_S` has passed (``write=False``:
        only keep it in memory until the next :meth:`write`)."""
        if "key" not in row:
            raise KeyError("store: a row needs a 'key'")
        self.rows[row["key"]] = row
        self._dirty = True
        if not write:
            return
        with critical():
            with open(self.journal_path, "a", encoding="utf-8") as f:
                f.write(self._journal_gap() + json.dumps(_encode(row)) + "\n")
                f.flush()
                os.fsync(f.fileno())
            if time.monotonic() - self._last_write >= WRITE_INTERVAL_S:
                self.write()

    def _journal_gap(self) -> str:
        """A newline when the journal ends in a line a crash cut short, so that
        the next row starts a line of its own (checked once per store)."""
        if self._journal_checked:
            return ""
        self._journal_checked = True
        if not self.journal_path.exists() or self.journal_path.stat().st_size == 0:
            return ""
        with open(self.journal_path, "rb") as f:
            f.seek(-1, os.SEEK_END)
            return "" if f.read(1) == b"\n" else "\n"

    def update_meta(self, **meta) -> None:
        self.meta.update(meta)
        self._dirty = True

    def write(self) -> None:
        """Write ``results.json`` and ``results.csv`` atomically."""
        rows = list(self.rows.values())
        doc = {"schema": SCHEMA, "meta": _encode(self.meta), "rows": _encode(rows)}
        with critical():
            write_text_atomic(self.json_path, json.dumps(doc, indent=1, sort_keys=False))
            write_text_atomic(self.csv_path, to_csv(rows))
            if self.journal_path.exists():  # everything in it is in results.json now
                self.journal_path.unlink()
        self._last_write = time.monotonic()
        self._dirty = False
        self._journal_checked = True     # the journal is gone: the next line starts it

    def close(self) -> None:
        """Write what is not on disk yet and let the folder go (idempotent)."""
        if not self._open:
            return
        if self._dirty:
            self.write()
        self._open = False
        release(self.out_dir)


def _csv_cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, dict):
        return settings_str(v) if all(not isinstance(x, (dict, list)) for x in v.values()) \
            else json.dumps(_encode(v), sort_keys=True)
    if isinstance(v, (list, tuple)):
        return json.dumps(_encode(list(v)))
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else _encode(v)
    return str(v)


def to_csv(rows: Iterable[dict]) -> str:
    """Rows as CSV text: :data:`CSV_LEAD` columns first, then the rest sorted.

    Nested values are flattened: ``settings`` as ``k=v;k=v``, ``versions`` as
    ``name=version;...``, other nested values as JSON.
    """
    rows = list(rows)
    keys = set().union(*(r.keys() for r in rows)) if rows else set(CSV_LEAD)
    cols = [c for c in CSV_LEAD if c in keys] + sorted(keys - set(CSV_LEAD))
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in rows:
        w.writerow([_csv_cell(r.get(c)) for c in cols])
    return buf.getvalue()
