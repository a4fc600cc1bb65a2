"""Course exercises with checkers.

Each lesson is one module: motivation (its docstring), the reference it
builds on, an exercise (a function for the student to write), and ``check``,
which compares a student's function with the reference on random and extreme
inputs and raises ``AssertionError`` naming the first failing case.

    >>> from lessons import lesson01_compositing as L
    >>> L.check(my_composite_under)   # doctest: +SKIP
"""
