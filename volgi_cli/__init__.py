"""The application layer: the ``volgi`` command line (:mod:`volgi_cli.main`).

It is the top floor: it imports the core (:mod:`volgi`), the measurement layer
(:mod:`measure`), the bench and the lessons, and nothing imports it. The
console script ``volgi`` is :func:`volgi_cli.main.main`.
"""
