"""The Warp devices a conformance test body runs on (Warp's own tests'
``get_test_devices``): ``cpu`` always, and ``cuda:0`` always listed, so that a
machine without a GPU reports each CUDA case it could not run as a skip with
its reason instead of leaving it out of the count."""
from __future__ import annotations

import pytest

from gpu_warp.device import cuda_available

#: the reason a CUDA case is skipped, shown by ``pytest -rs``
NO_CUDA_REASON = ("no CUDA device on this machine: this cuda:0 case runs where Warp sees a GPU "
                  "(make test there)")
NO_CUDA = pytest.mark.skipif(not cuda_available(), reason=NO_CUDA_REASON)

#: parametrise ``device`` over this
DEVICES = ["cpu", pytest.param("cuda:0", marks=NO_CUDA)]
