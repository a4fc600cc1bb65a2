"""What every method returns."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional

import numpy as np

from .features import Features


@dataclass
class RenderResult:
    """One rendered frame.

    ``image``: ``(H, W, 3)`` float32 linear radiance, finite. ``std_error``:
    per-pixel standard error of ``image`` (Monte Carlo methods) or None.
    ``trace``: per-stage buffers when tracing was asked for. ``info``: backend,
    device, timings in seconds and whatever the method reports.
    """

    image: np.ndarray
    features: Features
    std_error: Optional[np.ndarray] = None
    trace: Optional[dict] = None
    info: dict[str, Any] = field(default_factory=dict)
