"""The errors a user can cause, each printed by the CLI as one line.

Kept in a module of their own, below everything else in the core, so that the
scene validator and the volume loaders can both raise them without importing
each other.
"""
from __future__ import annotations


class SceneError(ValueError):
    """A scene file (or its volume) is invalid; the message is one line naming
    the file, the key and what was expected."""


class MethodError(ValueError):
    """A method or backend that cannot be used as asked."""
