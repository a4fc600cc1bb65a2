"""The course: eleven lessons on real-time global volume illumination.

Each lesson is a notebook (``lessons/notebooks/NN_*.py``, percent cells that
run as a script and open in Jupyter through jupytext), starter files for its
exercises (``lessons/starters/lessonNN/``), and a checker module
(``lessons/lessonNN_*.py``) whose checks run the student's functions against
the reference, closed forms and independent libraries, and, where a step
fits, inside the real renderer. Start and check from a shell::

    volgi lesson list
    volgi lesson start 1 my_course/lesson01
    volgi lesson check 1 my_course/lesson01

or from Python::

    >>> from lessons.course import run_checks, report
    >>> print(report(1, run_checks(1, "my_course/lesson01")))   # doctest: +SKIP

``lessons/README.md`` lists the lessons. The worked answers are kept with the
test suite, not in this package; a check refuses code that is not the
student's own (:mod:`lessons.provenance`).
"""

import measure  # noqa: F401  (wires both backends for the lessons' renders)
