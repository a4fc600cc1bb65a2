"""What every method returns."""
from __future__ import annotations

from typing import Any, Callable, Optional

import numpy as np

from .features import Features


class RenderResult:
    """One rendered frame.

    ``image``: ``(H, W, 3)`` float32 linear radiance, finite. ``std_error``:
    per-pixel standard error of ``image`` (Monte Carlo methods) or None.
    ``trace``: per-stage buffers when tracing was asked for. ``info``: backend,
    device, timings in seconds and whatever the method reports.

    A frame rendered on a device may leave its image there: ``image`` is then
    given as ``fetch``, a callable that reads it back, called on the first
    read of :attr:`image` (so a timed frame holds no read-back), and
    ``device_image`` is the device array itself; ``fetch_std_error`` likewise
    for the standard error.
    """

    def __init__(self, image: Optional[np.ndarray] = None, features: Optional[Features] = None,
                 std_error: Optional[np.ndarray] = None, trace: Optional[dict] = None,
                 info: Optional[dict[str, Any]] = None, *,
                 fetch: Optional[Callable[[], np.ndarray]] = None, device_image=None,
                 fetch_std_error: Optional[Callable[[], np.ndarray]] = None):
        if image is None and fetch is None:
            raise ValueError("RenderResult: expected an image or a fetch")
        self._image, self._fetch = image, fetch
        self._std, self._fetch_std = std_error, fetch_std_error
        self.features, self.trace = features, trace
        self.info = {} if info is None else info
        self.device_image = device_image

    @property
    def image(self) -> np.ndarray:
        if self._image is None:
            self._image = self._fetch()
        return self._image

    @image.setter
    def image(self, value: np.ndarray) -> None:
        self._image, self._fetch = value, None

    @property
    def std_error(self) -> Optional[np.ndarray]:
        if self._std is None and self._fetch_std is not None:
            self._std, self._fetch_std = self._fetch_std(), None
        return self._std

    @std_error.setter
    def std_error(self, value) -> None:
        self._std, self._fetch_std = value, None

    @property
    def on_host(self) -> bool:
        """Whether the image has been read back (or was made on the host)."""
        return self._image is not None

    def __repr__(self) -> str:
        where = "host" if self.on_host else "device"
        return f"RenderResult({where} image, features={self.features!r}, info keys={sorted(self.info)})"
