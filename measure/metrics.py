"""Error metrics of the bench, and every tolerance and constant they use.

All metrics take ``(image_true, image_test)`` in that order (as
:mod:`skimage.metrics`). Images are ``(H, W, 3)`` linear radiance unless a
metric says sRGB. PSNR and SSIM come from :mod:`skimage.metrics`, CIEDE2000
from :func:`colour.difference.delta_E` with ``method="CIE 2000"``, relative L2
and RMSE from :func:`skimage.metrics.normalized_root_mse` and
:func:`~skimage.metrics.mean_squared_error`; nothing here re-implements them.

The reference's own Monte Carlo noise is reported beside every error
(:func:`noise_rel_l2`, the *noise floor*), so that an error at the level of the
reference's standard error is read as noise, not as a fault of the method:
:func:`at_noise_floor` flags an error within :data:`NOISE_FLOOR_FACTOR` of it
and :func:`noise_debiased` takes the floor out in quadrature.
"""
from __future__ import annotations

import math
import warnings
from typing import Optional, Sequence

import numpy as np

from volgi.imageio import to_srgb_float

# --- constants (the only place they live) ----------------------------------
#: Below this norm an image counts as black (relative errors fall back to RMSE).
TINY = 1e-12
#: Exposure of display images and of the sRGB metrics: this luminance
#: percentile of the reference maps to display white.
EXPOSURE_PERCENTILE = 99.5
#: Exposure when the reference is black.
DEFAULT_EXPOSURE = 1.0
#: Percentile of the per-pixel CIEDE2000 reported beside the mean.
DELTA_E_PERCENTILE = 95.0
#: Largest SSIM window (skimage's default); smaller images use the largest odd
#: window that fits.
SSIM_WIN_SIZE = 7
#: Relative-L2 targets of the time-to-error table.
ERROR_TARGETS = (0.01, 0.05, 0.10, 0.20)
#: An error at most this many times the reference's noise floor is "at the
#: reference's noise floor": against a reference of relative noise f, a perfect
#: image already scores f, and an image of true error f scores about 1.4 f
#: (independent errors add in quadrature), so below ~2 f the bench cannot tell
#: a good method from a perfect one.
NOISE_FLOOR_FACTOR = 2.0
#: Rec. 709 luminance weights (linear sRGB primaries).
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])
#: Metric names in report order, with whether larger is better.
METRIC_NAMES = ("rel_l2", "rmse", "psnr", "ssim", "de_mean", "de_p95")
HIGHER_IS_BETTER = {"psnr": True, "ssim": True}


def _norm(x: np.ndarray) -> float:
    """L2 norm over every element (``sqrt(sum(x^2))``; not ``np.linalg.norm``,
    whose BLAS call costs milliseconds on a busy machine)."""
    return float(np.sqrt(np.sum(np.square(x))))


def _pair(image_true, image_test):
    a = np.asarray(image_true, dtype=np.float64)
    b = np.asarray(image_test, dtype=np.float64)
    if a.shape != b.shape:
        raise ValueError(f"metrics: shapes differ: {a.shape} vs {b.shape}")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise ValueError("metrics: images must be finite")
    return a, b


def rel_l2(image_true, image_test) -> float:
    """Relative L2 error ``||test - true|| / ||true||`` over all pixels and channels.

    It is :func:`skimage.metrics.normalized_root_mse` with its default
    ``normalization="euclidean"``. Returns the absolute L2 norm of the
    difference when ``true`` is black (where the relative error has no value).

    Examples
    --------
    >>> rel_l2(np.ones((2, 2, 3)), np.full((2, 2, 3), 1.1))  # doctest: +ELLIPSIS
    0.1000...
    """
    from skimage.metrics import normalized_root_mse

    a, b = _pair(image_true, image_test)
    if _norm(a) <= TINY:
        return _norm(b - a)
    return float(normalized_root_mse(a, b))


def rel_l2_from_sums(d2: float, t2: float) -> float:
    """:func:`rel_l2` from ``sum (test - true)^2`` and ``sum true^2`` (summed
    where the images are, e.g. on a device), with its rule for a black truth."""
    if math.sqrt(max(t2, 0.0)) <= TINY:
        return math.sqrt(max(d2, 0.0))
    return math.sqrt(max(d2, 0.0) / t2)


def rmse(image_true, image_test) -> float:
    """Root-mean-square error on linear radiance
    (``sqrt`` of :func:`skimage.metrics.mean_squared_error`)."""
    from skimage.metrics import mean_squared_error

    a, b = _pair(image_true, image_test)
    return float(np.sqrt(mean_squared_error(a, b)))


def data_range(image_true) -> float:
    """The PSNR/SSIM data range of a linear HDR image: its maximum (1 if black)."""
    m = float(np.max(image_true)) if np.size(image_true) else 0.0
    return m if m > TINY else 1.0


def psnr(image_true, image_test) -> float:
    """Peak signal-to-noise ratio in dB (:func:`skimage.metrics.peak_signal_noise_ratio`).

    The peak is :func:`data_range` of the reference. Identical images give
    ``inf`` (without skimage's divide-by-zero warning).
    """
    from skimage.metrics import peak_signal_noise_ratio

    a, b = _pair(image_true, image_test)
    if np.array_equal(a, b):
        return math.inf
    return float(peak_signal_noise_ratio(a, b, data_range=data_range(a)))


def ssim(image_true, image_test) -> float:
    """Structural similarity (:func:`skimage.metrics.structural_similarity`).

    Computed on linear radiance over the colour channels, with the data range of
    the reference. Images smaller than the default 7-pixel window use the
    largest odd window that fits (a 1- or 2-pixel image compares exactly:
    1.0 if equal, else NaN-free 0).
    """
    from skimage.metrics import structural_similarity

    a, b = _pair(image_true, image_test)
    side = min(a.shape[0], a.shape[1])
    win = min(SSIM_WIN_SIZE, side if side % 2 else side - 1)
    if win < 3:
        return 1.0 if np.array_equal(a, b) else 0.0
    return float(structural_similarity(a, b, data_range=data_range(a), channel_axis=-1,
                                       win_size=win))


def exposure_for(image_true) -> float:
    """Display exposure that maps the :data:`EXPOSURE_PERCENTILE` luminance to 1."""
    lum = np.asarray(image_true, dtype=np.float64)[..., :3] @ LUMINANCE
    p = float(np.percentile(lum, EXPOSURE_PERCENTILE)) if lum.size else 0.0
    return 1.0 / p if p > TINY else DEFAULT_EXPOSURE


def delta_e_2000(image_true, image_test, exposure: float = 1.0) -> np.ndarray:
    """Per-pixel CIEDE2000 between the sRGB display images.

    Both images are scaled by ``exposure``, clipped and sRGB-encoded
    (:func:`volgi.imageio.to_srgb_float`), decoded to CIE XYZ (D65) and to
    CIE L*a*b*, and compared with ``colour.difference.delta_E(method="CIE 2000")``.

    Returns
    -------
    ndarray, shape (H, W)
    """
    import colour

    a, b = _pair(image_true, image_test)
    lab = [colour.XYZ_to_Lab(colour.sRGB_to_XYZ(to_srgb_float(x, exposure)))
           for x in (a, b)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        de = colour.difference.delta_E(lab[0], lab[1], method="CIE 2000")
    return np.nan_to_num(np.asarray(de, dtype=np.float64), nan=0.0)


def noise_rel_l2(image_true, std_error) -> Optional[float]:
    """Relative L2 of a reference's per-pixel standard error: ``||std|| / ||ref||``.

    It is the relative error the reference itself carries; None when it is
    deterministic (``std_error`` is None).
    """
    if std_error is None:
        return None
    ref = np.asarray(image_true, dtype=np.float64)
    std = np.nan_to_num(np.asarray(std_error, dtype=np.float64))
    if std.shape != ref.shape:
        std = np.broadcast_to(std, ref.shape) if std.ndim < ref.ndim else std
    den = _norm(ref)
    num = _norm(std)
    return num / den if den > TINY else num


def at_noise_floor(error: Optional[float], floor: Optional[float],
                   factor: float = NOISE_FLOOR_FACTOR) -> Optional[bool]:
    """Whether ``error`` is within ``factor`` times the reference's noise
    ``floor`` (None when either is unknown; a deterministic reference has none).

    Examples
    --------
    >>> at_noise_floor(0.09, 0.05), at_noise_floor(0.2, 0.05), at_noise_floor(0.2, None)
    (True, False, None)
    """
    if not isinstance(error, (int, float)) or not isinstance(floor, (int, float)) \
            or not math.isfinite(error) or floor <= 0:
        return None
    return bool(error <= factor * floor)


def noise_debiased(error: Optional[float], floor: Optional[float]) -> Optional[float]:
    """The relative L2 against the noise-free truth, estimated: ``sqrt(max(e^2 - f^2, 0))``.

    Notes
    -----
    With reference ``r = t + n`` (truth ``t``, zero-mean noise ``n`` of
    per-pixel standard error ``s``, independent of the test image ``x``),
    ``E ||x - r||^2 = ||x - t||^2 + ||s||^2``; divided by ``||r||^2`` this is
    ``e^2 = e_true^2 + f^2`` with ``f`` the :func:`noise_rel_l2` floor. An
    estimate, not a measurement: near the floor it is dominated by the noise of
    ``e`` itself (0 means "not resolved", not "exact").

    Examples
    --------
    >>> round(noise_debiased(0.05, 0.03), 6)
    0.04
    """
    if not isinstance(error, (int, float)) or not math.isfinite(error):
        return None
    if not isinstance(floor, (int, float)) or floor <= 0:
        return float(error)
    return float(math.sqrt(max(error * error - floor * floor, 0.0)))


def all_metrics(image_true, image_test, *, exposure: Optional[float] = None,
                std_error=None, prefix: str = "") -> dict:
    """Every bench metric of ``image_test`` against ``image_true``.

    Parameters
    ----------
    image_true, image_test : ndarray, shape (H, W, 3)
        Linear radiance.
    exposure : float, optional
        Exposure of the sRGB metrics; :func:`exposure_for` of the reference.
    std_error : ndarray, optional
        The reference's per-pixel standard error (reported as ``noise_rel_l2``).
    prefix : str
        Prepended to every key (``"ref_"``, ``"pt_"``).

    Returns
    -------
    dict
        ``rel_l2``, ``rmse``, ``psnr``, ``ssim``, ``de_mean``, ``de_p95``,
        ``noise_rel_l2``.
    """
    if exposure is None:
        exposure = exposure_for(image_true)
    de = delta_e_2000(image_true, image_test, exposure)
    out = {
        "rel_l2": rel_l2(image_true, image_test),
        "rmse": rmse(image_true, image_test),
        "psnr": psnr(image_true, image_test),
        "ssim": ssim(image_true, image_test),
        "de_mean": float(de.mean()) if de.size else 0.0,
        "de_p95": float(np.percentile(de, DELTA_E_PERCENTILE)) if de.size else 0.0,
        "noise_rel_l2": noise_rel_l2(image_true, std_error),
    }
    return {prefix + k: v for k, v in out.items()}


class Reference:
    """A reference image with the parts of every metric that depend only on it.

    :func:`all_metrics` against one reference for many test images repeats
    the reference's share of the work each time: its CIE L*a*b* display image
    (the larger half of CIEDE2000) and its SSIM local means and variances
    (two of skimage's five filters). :meth:`prepare` computes them once;
    :meth:`metrics` gives what :func:`all_metrics` gives, with the same
    library calls for the rest (``tests/test_bench_metrics_pace.py`` checks
    the two agree to 1e-12 relative).

    Examples
    --------
    >>> ref = Reference.prepare(np.ones((8, 8, 3)))
    >>> round(ref.metrics(np.full((8, 8, 3), 1.1))["rel_l2"], 6)
    0.1
    """

    def __init__(self, image_true, exposure: Optional[float] = None, std_error=None):
        import colour

        a = np.asarray(image_true, dtype=np.float64)  # (H, W, 3) linear radiance
        if not np.all(np.isfinite(a)):
            raise ValueError("metrics: images must be finite")
        self.a = a
        self.exposure = exposure_for(a) if exposure is None else float(exposure)
        self.data_range = data_range(a)
        self.lab = colour.XYZ_to_Lab(colour.sRGB_to_XYZ(to_srgb_float(a, self.exposure)))
        self.noise_rel_l2 = noise_rel_l2(a, std_error)
        side = min(a.shape[0], a.shape[1])
        self.win = min(SSIM_WIN_SIZE, side if side % 2 else side - 1)
        self._ssim = _ssim_reference(a, self.win) if self.win >= 3 else None

    @classmethod
    def prepare(cls, image_true, exposure: Optional[float] = None,
                std_error=None) -> "Reference":
        return cls(image_true, exposure, std_error)

    def metrics(self, image_test, prefix: str = "", shared: Optional[dict] = None) -> dict:
        """:func:`all_metrics` of ``image_test`` against this reference.

        ``shared``: a dict kept across the references one test image is scored
        against, holding the test image's own parts (its float64 copy, its
        L*a*b* at this exposure, its SSIM terms at this window), so that the
        second reference of a scene does not compute them again.
        """
        import colour
        from skimage.metrics import mean_squared_error, normalized_root_mse

        shared = {} if shared is None else shared
        a = self.a
        b = shared.get("b64")
        if b is None:
            b = shared["b64"] = np.asarray(image_test, dtype=np.float64)
            if not np.all(np.isfinite(b)):
                raise ValueError("metrics: images must be finite")
        if a.shape != b.shape:
            raise ValueError(f"metrics: shapes differ: {a.shape} vs {b.shape}")
        lab = shared.get(("lab", self.exposure))
        if lab is None:
            lab = shared[("lab", self.exposure)] = \
                colour.XYZ_to_Lab(colour.sRGB_to_XYZ(to_srgb_float(b, self.exposure)))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            de = colour.difference.delta_E(self.lab, lab, method="CIE 2000")
        de = np.nan_to_num(np.asarray(de, dtype=np.float64), nan=0.0)
        mse = float(mean_squared_error(a, b))
        same = mse == 0.0
        out = {
            "rel_l2": _norm(b - a) if _norm(a) <= TINY else float(normalized_root_mse(a, b)),
            "rmse": float(np.sqrt(mse)),
            "psnr": math.inf if same else float(10 * np.log10((self.data_range ** 2) / mse)),
            "ssim": (1.0 if same else 0.0) if self._ssim is None
            else _ssim_against(self._ssim, b, self.data_range, shared),
            "de_mean": float(de.mean()) if de.size else 0.0,
            "de_p95": float(np.percentile(de, DELTA_E_PERCENTILE)) if de.size else 0.0,
            "noise_rel_l2": self.noise_rel_l2,
        }
        return {prefix + k: v for k, v in out.items()}


def _ssim_reference(a: np.ndarray, win: int) -> dict:
    """skimage's SSIM terms of the reference alone: per channel, the local mean
    ``ux`` and sample variance ``vx`` (uniform ``win`` window), cropped by
    ``(win - 1) / 2`` as skimage crops before its mean."""
    pad = (win - 1) // 2
    cov_norm = win * win / (win * win - 1)
    crop = (slice(pad, a.shape[0] - pad), slice(pad, a.shape[1] - pad))
    chans = [_ssim_reference_channel(a, ch, win, crop, cov_norm) for ch in range(a.shape[2])]
    return {"win": win, "crop": crop, "cov_norm": cov_norm, "channels": chans}


def _ssim_reference_channel(a: np.ndarray, ch: int, win: int, crop, cov_norm: float):
    """Channel ``ch`` of ``a``, its local mean and sample variance (cropped)."""
    from scipy.ndimage import uniform_filter

    x = np.ascontiguousarray(a[..., ch])
    ux = uniform_filter(x, size=win)
    vx = cov_norm * (uniform_filter(x * x, size=win) - ux * ux)
    return x, ux[crop], vx[crop]


def _ssim_against(ref: dict, b: np.ndarray, data_range_: float, shared: dict) -> float:
    """Mean SSIM of ``b`` against :func:`_ssim_reference`'s terms, as
    :func:`skimage.metrics.structural_similarity` (K1 = 0.01, K2 = 0.03,
    ``channel_axis=-1``) computes it; ``b``'s own terms are kept in ``shared``."""
    from scipy.ndimage import uniform_filter

    win, crop, cov_norm = ref["win"], ref["crop"], ref["cov_norm"]
    C1, C2 = (0.01 * data_range_) ** 2, (0.03 * data_range_) ** 2
    own = shared.get(("ssim", win))
    if own is None:
        own = shared[("ssim", win)] = [_ssim_reference_channel(b, ch, win, crop, cov_norm)
                                       for ch in range(b.shape[2])]
    mssim = np.empty(len(ref["channels"]))
    for ch, (x, ux, vx) in enumerate(ref["channels"]):
        y, uy, vy = own[ch]
        vxy = cov_norm * (uniform_filter(x * y, size=win)[crop] - ux * uy)
        S = ((2 * ux * uy + C1) * (2 * vxy + C2)) / ((ux ** 2 + uy ** 2 + C1) * (vx + vy + C2))
        mssim[ch] = S.mean(dtype=np.float64)
    return float(mssim.mean())


def pareto_front(times: Sequence[float], errors: Sequence[float]) -> list[int]:
    """Indices of the points no other point beats in both time and error.

    A point is dominated when another is at most as slow and at most as wrong
    and strictly better in one. Points with a non-finite coordinate never enter.

    Returns
    -------
    list of int
        Indices into the inputs, sorted by time (then error).

    Examples
    --------
    >>> pareto_front([1, 2, 3, 2], [3, 1, 0.5, 2])
    [0, 1, 2]
    """
    t = np.asarray(times, dtype=np.float64)
    e = np.asarray(errors, dtype=np.float64)
    ok = np.flatnonzero(np.isfinite(t) & np.isfinite(e))
    order = sorted(ok, key=lambda i: (t[i], e[i]))
    front, best = [], math.inf
    for i in order:
        if e[i] < best:
            front.append(int(i))
            best = e[i]
    return front


def convergence_order(n: Sequence[float], errors: Sequence[float]) -> float:
    """Order ``p`` of ``err ~ c * n**-p``: minus the least-squares slope of
    log(err) against log(n).

    Non-positive or non-finite points are left out; NaN when fewer than two
    distinct ``n`` remain.

    Examples
    --------
    >>> round(convergence_order([8, 16, 32], [1 / 64, 1 / 256, 1 / 1024]), 6)
    2.0
    """
    n = np.asarray(n, dtype=np.float64)
    e = np.asarray(errors, dtype=np.float64)
    ok = np.isfinite(n) & np.isfinite(e) & (n > 0) & (e > 0)
    if np.unique(n[ok]).size < 2:
        return math.nan
    slope = np.polyfit(np.log(n[ok]), np.log(e[ok]), 1)[0]
    return float(-slope)


def pathtrace_time_to_error(target: float, noise_rel_l2: Optional[float], spp: int,
                            seconds: float) -> Optional[float]:
    """Seconds the path tracer needs to reach relative L2 ``target``.

    Its relative error falls as ``c / sqrt(spp)``; with ``noise_rel_l2`` measured
    at ``spp`` samples in ``seconds``, the samples needed are
    ``spp * (noise_rel_l2 / target)**2`` at ``seconds / spp`` each.
    """
    if noise_rel_l2 is None or not spp or not seconds or target <= 0:
        return None
    spp_needed = spp * (noise_rel_l2 / target) ** 2
    return float(seconds / spp * spp_needed)
