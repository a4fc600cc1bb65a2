"""Worked answers to the course's exercises, one folder per lesson, the same
file names as the starters. They live with the test suite (not in the
``lessons`` package, not shipped), where a student's folder cannot import
them; a check refuses any function whose code comes from here
(``lessons.provenance``). The tests run every lesson's checks on them."""
from pathlib import Path

from lessons.course import lesson

ROOT = Path(__file__).resolve().parent


def solutions_dir(number) -> Path:
    """The worked answers of lesson ``number``."""
    return ROOT / lesson(number).folder
