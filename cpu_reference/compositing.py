"""Compositing of the eye buffer (``docs/ALGORITHM.md`` section 3).

Colours are premultiplied: a slice contributes ``c = alpha * s``. The eye
buffer holds accumulated colour ``C`` and opacity ``A`` per pixel (opacity per
channel when extinction is chromatic).
"""
from __future__ import annotations


def composite_under(C, A, c, alpha):
    """Front to back: ``C += (1 - A) c``, ``A += (1 - A) alpha``. Returns new ``(C, A)``."""
    T = 1.0 - A
    return C + T * c, A + T * alpha


def composite_over(C, A, c, alpha):
    """Back to front: ``C = c + (1 - alpha) C``, ``A = alpha + (1 - alpha) A``."""
    keep = 1.0 - alpha
    return c + keep * C, alpha + keep * A


def composite_result(C, A, background):
    """Composite the eye buffer over the background: ``C + (1 - A) * bg``."""
    return C + (1.0 - A) * background
