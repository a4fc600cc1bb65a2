"""``volgi explore``: a local web page that moves the light and compares a
method with the truth, live.

An application-layer package beside the CLI: it imports the core
(:mod:`volgi`), the backends through :func:`volgi.render.render`, and the
measurement code (:mod:`measure.metrics`, :mod:`bench.contact`,
:mod:`bench.report_html`); nothing below imports it.

- :mod:`.settings`: one page's controls, checked, turned into a scene;
- :mod:`.accumulate`: samples of a path tracer merged batch by batch;
- :mod:`.truth`: the converged path tracer, in a background process, cached;
- :mod:`.engine`: the render worker (latest setting wins, stale ones dropped);
- :mod:`.display`: images, error maps and numbers for the page;
- :mod:`.app`: the Starlette app; :mod:`.cli`: the ``explore`` subcommand.
"""
