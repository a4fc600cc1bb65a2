"""The lesson checkers accept the reference and reject classic mistakes."""
import numpy as np
import pytest

from cpu_reference.compositing import composite_under
from cpu_reference.transfer import opacity
from lessons import lesson01_compositing as L


def test_checkers_accept_reference():
    L.check_opacity(opacity)
    L.check_composite_under(composite_under)


def test_checkers_reject_classic_mistakes():
    with pytest.raises(AssertionError):   # 1 - exp(-tau) cancels to 0 for thin slices
        L.check_opacity(lambda s, ds: np.float32(1) - np.exp(-s * ds))
    with pytest.raises(AssertionError):   # over instead of under
        L.check_composite_under(lambda C, T, c, a: (c + (1 - a) * C, T * (1 - a)))
