"""One protocol for the bench's studies, one harness that runs them.

A study (in the manner of asv's benchmarks and pytest-benchmark's fixtures)
declares only what it measures:

- :attr:`Study.name`, the file its results go to (``DIR/<name>.json`` and
  ``.csv``) and the one-line summary;
- :meth:`Study.add_arguments`: its own flags;
- :meth:`Study.cases`: the cases, each with a key unique in the study;
- :meth:`Study.run`: one case -> its rows (dicts);
- :meth:`Study.report` (optional): the table it prints from all its rows.

The harness (:func:`main`) owns everything else, the same for every study:

- the argument parser: ``--out DIR``, ``--no-resume``, ``--only KEY,...``,
  ``--list``, then the study's flags;
- the environment record (:func:`measure.environment.run_record`: command,
  date, host, CPU, commit, library versions, OpenBLAS settings and the devices
  the study names), the same block in every results file under ``environment``;
- timing: each case's wall time (``case_s``, :class:`measure.timing.WallClock`)
  beside whatever the study times inside;
- the store (:class:`bench.store.ResultStore`: journaled, atomic, one writer at
  a time per folder) and resume: a rerun into the same ``--out`` skips cases
  whose rows are there; a case that raises leaves a ``failed`` row with the
  reason and the rest go on (exit status 1).

:func:`load_results` reads a results file of any study, including the files
committed before the harness existed (their ``meta`` or ``environment`` block
and their rows, whatever they were called).
"""
from __future__ import annotations

import argparse
import json
import sys
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Optional

from measure.environment import run_record
from measure.timing import WallClock

from .locking import EXIT_BUSY, BenchBusy
from .store import ResultStore


@dataclass(frozen=True)
class Case:
    """One unit of a study: ``key`` names it in the store (resume skips it
    when its rows are there); ``params`` is what :meth:`Study.run` reads."""

    key: str
    params: dict = field(default_factory=dict)


class Study:
    """Subclass and fill in; see the module docstring."""

    name: str = ""
    summary: str = ""
    #: ``--out`` when none is given
    default_out: str = "out/bench"

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        """Add the study's own flags."""

    def cases(self, args) -> Iterable[Case]:
        raise NotImplementedError

    def run(self, case: Case, args) -> list[dict]:
        raise NotImplementedError

    def devices(self, args) -> dict:
        """Names of the devices it times (``device="NVIDIA H100 80GB HBM3"``)."""
        return {}

    def report(self, rows: list[dict], args) -> Optional[dict]:
        """Print the study's table from all its stored rows; what it returns (a
        summary) is kept in the record as ``meta.report``."""
        return None


def pick_methods(asked: str, known: tuple) -> tuple:
    """The comma-separated ``--methods`` among ``known`` (all of them when
    empty); a name outside them is a one-line error."""
    picked = tuple(m for m in asked.split(",") if m) or tuple(known)
    bad = [m for m in picked if m not in known]
    if bad:
        raise ValueError(f"--methods: {', '.join(bad)} not among {', '.join(known)}")
    return picked


def parse_options(items) -> dict:
    """``["photon_grid:refresh=0.25", ...]`` -> ``{"photon_grid": {"refresh": 0.25}}``
    (numbers as int or float, true/false as bool, else the string)."""
    out: dict = {}
    for item in items or ():
        head, sep, value = item.partition("=")
        method, colon, key = head.partition(":")
        if not (sep and colon and method and key):
            raise ValueError(f"--option: expected METHOD:KEY=VALUE, got {item!r}")
        out.setdefault(method, {})[key] = _value(value)
    return out


def _value(text: str):
    if text.lower() in ("true", "false"):
        return text.lower() == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def module_of(study: Study) -> str:
    """The module that defines ``study`` (``bench.gpu_slicer_bench``), also when it
    runs as ``python -m``."""
    name = type(study).__module__
    if name == "__main__":
        spec = getattr(sys.modules["__main__"], "__spec__", None)
        name = spec.name if spec is not None else name
    return name


def build_parser(study: Study, prog: Optional[str] = None) -> argparse.ArgumentParser:
    """The one parser: the harness's flags, then the study's."""
    p = argparse.ArgumentParser(prog=prog or f"python -m {module_of(study)}",
                                description=study.summary)
    p.add_argument("--out", default=study.default_out,
                   help=f"results folder: <out>/{study.name}.json and .csv "
                        f"(default {study.default_out})")
    p.add_argument("--no-resume", action="store_true",
                   help="run every case again (default: skip cases already in --out); "
                        "with --only, those cases, keeping the others' rows")
    p.add_argument("--only", default="", help="comma-separated case keys to run (default: all)")
    p.add_argument("--list", action="store_true", help="print the case keys and exit")
    study.add_arguments(p)
    return p


HARNESS_FLAGS = ("out", "no_resume", "only", "list", "debug")


def study_args(args) -> dict:
    """The study's own settings (as JSON gives them back: a stored case counts as
    done only under the same)."""
    return json.loads(json.dumps({k: v for k, v in sorted(vars(args).items())
                                  if k not in HARNESS_FLAGS}, default=str))


def _case_rows(study: Study, case: Case, args) -> list[dict]:
    """The case's rows, each keyed and marked ok, with the harness's wall time."""
    rows, seconds = WallClock()(lambda: study.run(case, args))
    head = {"case": case.key, "args": study_args(args)}
    out = [{**head, **row, "key": f"{case.key}#{i}", "status": "ok", "case_s": seconds}
           for i, row in enumerate(rows)]
    return out or [{**head, "key": f"{case.key}#0", "status": "ok", "case_s": seconds}]


def _failed_row(case: Case, exc: BaseException, args) -> dict:
    reason = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
    if args.debug:
        traceback.print_exc()
    print(f"{case.key}: failed: {reason}", file=sys.stderr)
    return {"case": case.key, "args": study_args(args), "key": f"{case.key}#failed",
            "status": "failed", "reason": reason}


def _drop_case(store: ResultStore, case: Case) -> None:
    """Forget a case's stored rows (another run's settings, or its failure)."""
    for key in [k for k, r in store.rows.items() if r.get("case") == case.key]:
        del store.rows[key]


def run_cases(study: Study, args, argv: list[str]) -> int:
    """Run the study's cases into its store; returns the exit status."""
    cases = list(study.cases(args))
    only = [k for k in args.only.split(",") if k]
    unknown = sorted(set(only) - {c.key for c in cases})
    if unknown:
        raise ValueError(f"--only: no case {', '.join(unknown)} in {study.name}")
    cases = [c for c in cases if not only or c.key in only]
    module = module_of(study)
    # --no-resume with --only reruns the named cases and keeps the others' rows
    store = ResultStore(args.out, resume=not args.no_resume or bool(only), owner=module,
                        stem=study.name)
    failed = 0
    try:
        store.update_meta(study=study.name, summary=study.summary,
                          environment=run_record(module, argv, **study.devices(args)))
        mine = study_args(args)
        done = set() if args.no_resume else \
            {r["case"] for r in store.ok_rows() if r.get("args") == mine}
        for case in cases:
            if case.key in done:
                continue
            _drop_case(store, case)
            try:
                rows = _case_rows(study, case, args)
            except Exception as exc:   # one case's failure does not lose the others
                rows, failed = [_failed_row(case, exc, args)], failed + 1
            for row in rows:
                store.add(row)
        summary = study.report([r for r in store.ok_rows() if r.get("args") == mine], args)
        if summary is not None:
            store.update_meta(report=summary)
        store.write()
    finally:
        store.close()
    print(f"{study.name}: {len(cases)} cases, {failed} failed -> {store.json_path}")
    return 1 if failed else 0


def main(study: Study, argv=None) -> int:
    """``python -m bench.<study>``: parse, run the cases, store, report."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(study)
    parser.add_argument("--debug", action="store_true", help="print tracebacks of failed cases")
    args = parser.parse_args(argv)
    try:
        if args.list:
            print("\n".join(c.key for c in study.cases(args)))
            return 0
        return run_cases(study, args, argv)
    except BenchBusy as exc:
        print(f"{study.name}: {exc}", file=sys.stderr)
        return EXIT_BUSY
    except (ValueError, OSError) as exc:
        if args.debug:
            raise
        print(f"{study.name}: error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2


# --- reading results ---------------------------------------------------------

#: the environment fields of a ``volgi bench`` record written before the harness
ENVIRONMENT_FIELDS = ("command", "git_commit", "versions", "cpu")
#: where a file written before the harness kept its rows
LEGACY_ROWS = ("rows", "runs", "results")


def _legacy_rows(doc: dict) -> list:
    for k in LEGACY_ROWS:
        if k in doc:
            rows = doc[k]
            if isinstance(rows, dict):     # keyed by run name: the name becomes a column
                rows = [{"run": n, **(v if isinstance(v, dict) else {"value": v})}
                        for n, v in rows.items()]
            return list(rows)
    if isinstance(doc.get("scenes"), dict):  # per scene: a reference and rows (rival.json)
        out = []
        for name, d in doc["scenes"].items():
            out.append({"scene": name, "kind": "reference", **(d.get("reference") or {})})
            out += [{"scene": name, "kind": "render", **r} for r in d.get("rows", [])]
        return out
    return []


def load_results(path) -> dict:
    """``{"environment": {...}, "rows": [...], "meta": {...}}`` of a results file:
    the harness's (``meta.environment``) or one written before it, whose
    environment was ``meta``, ``environment`` or the file's own top-level
    fields (command, versions, device, ...) and whose rows were ``rows``,
    ``runs`` or per-scene ``scenes``."""
    doc = json.loads(Path(path).read_text(encoding="utf-8"))
    meta = doc.get("meta") if isinstance(doc.get("meta"), dict) else {}
    env = (meta.get("environment") or doc.get("environment") or (meta if "command" in meta else {})
           or {k: meta[k] for k in ENVIRONMENT_FIELDS if k in meta})   # volgi bench's, before
    if not env:
        env = {k: v for k, v in doc.items()
               if k not in LEGACY_ROWS + ("scenes", "meta", "schema")}
    return {"environment": env, "rows": _legacy_rows(doc), "meta": meta}
