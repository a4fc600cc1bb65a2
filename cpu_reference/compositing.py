"""Compositing of the eye buffer (``docs/ALGORITHM.md`` section 3).

Colours are premultiplied: a slice contributes ``c = alpha * s``. The eye
buffer holds accumulated colour ``C`` and, per pixel, the transmittance
``T = 1 - A`` left behind the accumulated opacity ``A`` (one value, or one per
channel when extinction is chromatic). Storing ``T`` rather than ``A`` keeps
tiny transmittances exact in float32: ``1 - A`` cancels to 0 below ~6e-8,
``T`` as a product of ``(1 - alpha)`` factors goes down to denormals.

- under (front to back): ``C += (1 - A) c``, ``A += (1 - A) alpha``, i.e.
  ``C += T c``, ``T *= 1 - alpha``;
- over (back to front): ``C = c + (1 - alpha) C``, and ``T *= 1 - alpha`` (the
  opacity of the stack, ``A = alpha + (1 - alpha) A``, in the same form).
"""
from __future__ import annotations


def composite_under(C, T, c, alpha):
    """Front to back; returns the new ``(C, T)``."""
    return C + T * c, T * (1.0 - alpha)


def composite_over(C, T, c, alpha):
    """Back to front; returns the new ``(C, T)``."""
    keep = 1.0 - alpha
    return c + keep * C, T * keep


def composite_result(C, T, background):
    """Composite the eye buffer over the background: ``C + (1 - A) bg = C + T bg``."""
    return C + T * background
