"""``volgi lesson``: list the course, start a lesson, check a student's work.

``volgi_cli/main.py`` calls :func:`add_parser` on its subparsers; ``python -m
lessons.cli ...`` does the same on its own.

Examples
--------
::

    volgi lesson list
    volgi lesson start 1 my_course/lesson01
    volgi lesson check 1 my_course/lesson01     # exit 0: every check passes, 1: one fails

A user error (no such lesson, a missing folder, a file that would be
overwritten) is raised as ValueError/OSError with a one-line message, which
the CLI prints as ``volgi: error: ...`` (exit status 2).
"""
from __future__ import annotations

import argparse
import sys

from .checking import Passed
from .course import LESSONS, lesson, report, run_checks, start


def cmd_list(args) -> int:
    for les in LESSONS.values():
        print(f"{les.number:2d}  {les.title}")
        print(f"    checks: {les.checks}")
        print(f"    files:  {' '.join(les.files)}  (notebook {les.notebook})")
    print("start one with `volgi lesson start N DIR`, check it with `volgi lesson check N DIR`")
    return 0


def cmd_start(args) -> int:
    les = lesson(args.number)
    copied = start(les.number, args.directory)
    print(f"lesson {les.number}: {les.title}")
    print(f"copied {', '.join(p.name for p in copied)} into {args.directory}")
    print(f"next: read {les.notebook} (run it, or open it as a notebook with jupytext), fill in "
          f"the TODOs, then `volgi lesson check {les.number} {args.directory}`")
    return 0


def cmd_check(args) -> int:
    les = lesson(args.number)
    outcomes = run_checks(les.number, args.directory)
    print(report(les.number, outcomes))
    return 0 if all(isinstance(o, Passed) for o in outcomes) else 1


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``lesson`` subcommand (``list``, ``start``, ``check``)."""
    p = subparsers.add_parser(
        "lesson", help="the course: eleven lessons to open, work and check",
        description="Ten lessons on real-time global volume illumination, each a notebook "
                    "with starter files and a checker that runs your functions against the "
                    "reference (and, where they fit, inside the real renderer).")
    sub = p.add_subparsers(dest="lesson_command", metavar="ACTION")
    sub.required = True
    ls = sub.add_parser("list", help="the lessons and what each checks")
    ls.set_defaults(func=cmd_list)
    st = sub.add_parser("start", help="copy a lesson's starter files and notebook into DIR")
    st.add_argument("number", help="lesson number, 1 to 11")
    st.add_argument("directory", help="folder for your work (made if missing)")
    st.set_defaults(func=cmd_start)
    ck = sub.add_parser("check", help="run a lesson's checks on the functions in DIR")
    ck.add_argument("number", help="lesson number, 1 to 11")
    ck.add_argument("directory", help="the folder `start` made")
    ck.set_defaults(func=cmd_check)
    return p


def main(argv=None) -> int:
    """``python -m lessons.cli``: the lesson subcommand on its own."""
    parser = argparse.ArgumentParser(prog="volgi")
    sub = parser.add_subparsers(dest="command", required=True)
    add_parser(sub)
    args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    try:
        return args.func(args)
    except (ValueError, OSError) as e:
        print(f"volgi: error: {str(e).splitlines()[0]}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
