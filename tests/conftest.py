"""Shared pytest set-up: headless VTK through OSMesa, small scenes."""
import os

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkOSOpenGLRenderWindow")
os.environ.setdefault("MPLBACKEND", "Agg")

import measure  # noqa: E402,F401  (wires both backends: tests render through volgi.render)
