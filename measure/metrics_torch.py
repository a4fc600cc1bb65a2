"""The bench's metrics on Torch tensors (CPU or CUDA), reference parts computed once.

:mod:`measure.metrics` is the spec: its metrics call scikit-image and
colour-science on NumPy arrays. This module computes the same numbers in
float64 Torch, so that a bench on a CUDA machine scores a row in milliseconds
on the GPU, and splits every metric into what depends only on the reference
(:class:`TorchReference`: its sRGB display image in CIE L*a*b*, its SSIM
local means and variances, its norm and data range; computed once per scene
and reference) and what the row's image adds (:func:`torch_metrics`).

The formulas follow the libraries operation for operation:

- display image: :func:`volgi.imageio.to_srgb_float` (exposure, clip, sRGB
  encoding), then ``colour.sRGB_to_XYZ`` (sRGB decoding, the sRGB primaries'
  matrix and the identity CAT02 adaptation D65 -> D65, both taken from
  colour-science) and ``colour.XYZ_to_Lab`` (D65 white);
- :func:`delta_e_2000`: ``colour.difference.delta_E_CIE2000`` (Sharma, Wu and
  Dalal 2005, the CIE 2000 formula), hue angles in degrees as colour has them;
- :func:`ssim_reference` / :func:`ssim_from_reference`:
  ``skimage.metrics.structural_similarity`` with its defaults (uniform
  ``win_size`` window, sample covariance, K1 = 0.01, K2 = 0.03), channels
  averaged. skimage filters the whole image and then crops ``(win - 1) / 2``
  pixels off every side before the mean; the cropped pixels' windows lie
  inside the image, so the box means here are taken over valid windows only
  (``avg_pool2d``, stride 1) and need no border rule.

``tests/test_bench_metrics_pace.py`` checks every function against the
library it follows (CIEDE2000 to 1e-4 on random and edge-case Lab values, and
every row metric to 1e-6 relative).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING, Optional

import numpy as np

from . import metrics as bm

if TYPE_CHECKING:   # torch and colour load on first use: a second of every CLI's start-up
    import torch

#: Every metric is computed in this precision (the libraries' float64).
DTYPE = "float64"
#: SSIM constants (skimage's defaults).
SSIM_K1, SSIM_K2 = 0.01, 0.03


@lru_cache(maxsize=1)
def srgb_constants():
    """The (3, 3) linear sRGB -> XYZ matrix (with colour's D65 -> D65 CAT02
    adaptation), the sRGB code value below which decoding is linear and the
    (3,) XYZ of the Lab white, all from colour-science (computed once)."""
    import colour
    cs = colour.models.RGB_COLOURSPACE_sRGB
    white = colour.xyY_to_XYZ(colour.xy_to_xyY(cs.whitepoint))
    cat = colour.adaptation.matrix_chromatic_adaptation_VonKries(white, white, transform="CAT02")
    lab_white = colour.xyY_to_XYZ(colour.xy_to_xyY(
        colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["D65"]))
    decode_at = float(colour.models.eotf_inverse_sRGB(0.0031308))
    return np.asarray(cat @ cs.matrix_RGB_to_XYZ, np.float64), decode_at, np.asarray(lab_white)


@lru_cache(maxsize=None)
def _lab_tensors(device: str):
    """:func:`srgb_constants`' matrix (transposed) and white on ``device``, made
    once: no host copy in a frame's metrics (a CUDA graph cannot capture one)."""
    import torch
    rgb_to_xyz, _, lab_white = srgb_constants()
    return (torch.as_tensor(rgb_to_xyz.T, dtype=torch.float64, device=device),
            torch.as_tensor(lab_white, dtype=torch.float64, device=device))


def as_tensor(image, device) -> torch.Tensor:
    """``image`` as a float64 tensor on ``device`` (a NumPy array is copied)."""
    import torch
    return torch.as_tensor(np.asarray(image), device=device).to(getattr(torch, DTYPE))


# --- display image in CIE L*a*b* ---------------------------------------------------
def srgb_lab(image: torch.Tensor, exposure: float) -> torch.Tensor:
    """CIE L*a*b* of the sRGB display image of linear ``image`` (H, W, 3).

    :func:`volgi.imageio.to_srgb_float` then ``colour.XYZ_to_Lab(colour.sRGB_to_XYZ(.))``.
    """
    import torch
    _, srgb_decode_at, _ = srgb_constants()
    to_xyz, white = _lab_tensors(str(image.device))
    lin = torch.nan_to_num(image * float(exposure), nan=0.0, posinf=1.0, neginf=0.0)
    lin = lin.clamp(0.0, 1.0)
    v = torch.where(lin <= 0.0031308, lin * 12.92, 1.055 * lin.pow(1 / 2.4) - 0.055)
    v = v.clamp(0.0, 1.0)  # (H, W, 3) sRGB code values
    rgb = torch.where(v <= srgb_decode_at, v / 12.92, ((v + 0.055) / 1.055).pow(2.4))
    xyz = rgb @ to_xyz
    t = xyz / white
    f = torch.where(t > (24 / 116) ** 3, t.abs().pow(1 / 3) * t.sign(),
                    (841 / 108) * t + 16 / 116)
    fx, fy, fz = f.unbind(-1)
    return torch.stack((116 * fy - 16, 500 * (fx - fy), 200 * (fy - fz)), dim=-1)


def _hue_degrees(b: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
    """Hue angle in [0, 360) degrees, 0 where ``a = b = 0``."""
    import torch
    h = torch.remainder(torch.rad2deg(torch.atan2(b, a)), 360.0)
    return torch.where((b == 0) & (a == 0), torch.zeros_like(h), h)


def delta_e_2000(lab_1: torch.Tensor, lab_2: torch.Tensor) -> torch.Tensor:
    """CIEDE2000 colour difference of two L*a*b* tensors (..., 3), k_L = k_C = k_H = 1.

    The CIE 2000 formula as ``colour.difference.delta_E_CIE2000`` writes it
    (Sharma, Wu and Dalal 2005: G from the mean chroma, a' = (1 + G) a, hue
    differences wrapped to [-180, 180], the mean hue by the four cases of
    eq. (14), T, the rotation term R_T).

    Examples
    --------
    >>> import torch
    >>> lab_1 = torch.tensor([48.99183622, -0.10561667, 400.65619925], dtype=torch.float64)
    >>> lab_2 = torch.tensor([50.65907324, -0.11671910, 402.82235718], dtype=torch.float64)
    >>> round(float(delta_e_2000(lab_1, lab_2)), 6)  # colour's docstring: 1.6709303...
    1.67093
    """
    import torch
    L_1, a_1, b_1 = lab_1.unbind(-1)
    L_2, a_2, b_2 = lab_2.unbind(-1)
    C_bar_ab = (torch.hypot(a_1, b_1) + torch.hypot(a_2, b_2)) / 2
    C_bar_ab_7 = C_bar_ab ** 7
    G = 0.5 * (1 - torch.sqrt(C_bar_ab_7 / (C_bar_ab_7 + 25 ** 7)))
    a_p_1, a_p_2 = (1 + G) * a_1, (1 + G) * a_2
    C_p_1, C_p_2 = torch.hypot(a_p_1, b_1), torch.hypot(a_p_2, b_2)
    h_p_1, h_p_2 = _hue_degrees(b_1, a_p_1), _hue_degrees(b_2, a_p_2)

    delta_L_p = L_2 - L_1
    delta_C_p = C_p_2 - C_p_1
    dh = h_p_2 - h_p_1
    C_p_1_m_2 = C_p_1 * C_p_2
    zero = torch.zeros_like(dh)
    # np.select's first true case wins: build the choice from the last case up
    delta_h_p = torch.where(dh < -180, dh + 360, zero)
    delta_h_p = torch.where(dh > 180, dh - 360, delta_h_p)
    delta_h_p = torch.where(dh.abs() <= 180, dh, delta_h_p)
    delta_h_p = torch.where(C_p_1_m_2 == 0, zero, delta_h_p)
    delta_H_p = 2 * torch.sqrt(C_p_1_m_2) * torch.sin(torch.deg2rad(delta_h_p / 2))

    L_bar_p = (L_1 + L_2) / 2
    C_bar_p = (C_p_1 + C_p_2) / 2
    a_h = (h_p_1 - h_p_2).abs()
    h_sum = h_p_1 + h_p_2
    h_bar_p = torch.where((a_h > 180) & (h_sum >= 360), (h_sum - 360) / 2, zero)
    h_bar_p = torch.where((a_h > 180) & (h_sum < 360), (h_sum + 360) / 2, h_bar_p)
    h_bar_p = torch.where(a_h <= 180, h_sum / 2, h_bar_p)
    h_bar_p = torch.where(C_p_1_m_2 == 0, h_sum, h_bar_p)

    T = (1 - 0.17 * torch.cos(torch.deg2rad(h_bar_p - 30))
         + 0.24 * torch.cos(torch.deg2rad(2 * h_bar_p))
         + 0.32 * torch.cos(torch.deg2rad(3 * h_bar_p + 6))
         - 0.20 * torch.cos(torch.deg2rad(4 * h_bar_p - 63)))
    delta_theta = 30 * torch.exp(-(((h_bar_p - 275) / 25) ** 2))
    C_bar_p_7 = C_bar_p ** 7
    R_C = 2 * torch.sqrt(C_bar_p_7 / (C_bar_p_7 + 25 ** 7))
    L_bar_p_2 = (L_bar_p - 50) ** 2
    S_L = 1 + (0.015 * L_bar_p_2) / torch.sqrt(20 + L_bar_p_2)
    S_C = 1 + 0.045 * C_bar_p
    S_H = 1 + 0.015 * C_bar_p * T
    R_T = -torch.sin(torch.deg2rad(2 * delta_theta)) * R_C
    dL, dC, dH = delta_L_p / S_L, delta_C_p / S_C, delta_H_p / S_H
    return torch.sqrt(dL ** 2 + dC ** 2 + dH ** 2 + R_T * dC * dH)


# --- SSIM ----------------------------------------------------------------------------
def ssim_window(shape) -> int:
    """The SSIM window :func:`measure.metrics.ssim` uses for an image of ``shape``."""
    side = min(shape[0], shape[1])
    return min(bm.SSIM_WIN_SIZE, side if side % 2 else side - 1)


def _box_mean(x: torch.Tensor, win: int) -> torch.Tensor:
    """Mean over every ``win`` x ``win`` window inside (1, 3, H, W) ``x``."""
    import torch.nn.functional as F
    return F.avg_pool2d(x, win, stride=1)


def ssim_reference(image: torch.Tensor, win: int) -> dict:
    """The parts of SSIM that depend only on the reference (H, W, 3): the image
    as (1, 3, H, W), its local means ``ux`` and sample variances ``vx``."""
    x = image.permute(2, 0, 1).unsqueeze(0).contiguous()
    cov_norm = win * win / (win * win - 1)
    ux = _box_mean(x, win)
    vx = cov_norm * (_box_mean(x * x, win) - ux * ux)
    return {"x": x, "ux": ux, "vx": vx, "cov_norm": cov_norm, "win": win}


def ssim_from_reference(ref: dict, own: dict, data_range: float) -> torch.Tensor:
    """Mean SSIM of a test image against a reference, both given by their
    :func:`ssim_reference` terms."""
    win, ux, vx = ref["win"], ref["ux"], ref["vx"]
    y, uy, vy = own["x"], own["ux"], own["vx"]
    vxy = ref["cov_norm"] * (_box_mean(ref["x"] * y, win) - ux * uy)
    C1, C2 = (SSIM_K1 * data_range) ** 2, (SSIM_K2 * data_range) ** 2
    S = ((2 * ux * uy + C1) * (2 * vxy + C2)) / ((ux ** 2 + uy ** 2 + C1) * (vx + vy + C2))
    return S.mean(dim=(0, 2, 3)).mean()  # per channel, then over channels (as skimage)


# --- a reference, prepared once ------------------------------------------------------
@dataclass
class TorchReference:
    """One reference image with every part of the metrics that depends only on it.

    Build it with :meth:`prepare`; :func:`torch_metrics` scores a row against it.
    """

    a: torch.Tensor  # (H, W, 3) float64 linear radiance
    shape: tuple
    exposure: float
    data_range: float
    norm: float  # sqrt(sum(a^2))
    mean_sq: float  # mean(a^2), the relative L2's denominator squared
    lab: torch.Tensor  # (H, W, 3) CIE L*a*b* of the display image
    ssim: Optional[dict]  # None when the image is smaller than a 3-pixel window
    noise_rel_l2: Optional[float]

    def metrics(self, image_test, prefix: str = "", shared: Optional[dict] = None) -> dict:
        """:func:`torch_metrics` against this reference; on a CUDA device, where
        :func:`graphs_enabled`, as one replay of a CUDA graph (:class:`GraphedMetrics`)."""
        if self.a.device.type == "cuda" and graphs_enabled():
            if self.__dict__.get("_graph") is None:
                self.__dict__["_graph"] = GraphedMetrics(self)
            return self.__dict__["_graph"](image_test, prefix)
        return torch_metrics(self, image_test, prefix, shared)

    @classmethod
    def prepare(cls, image_true, exposure: Optional[float] = None, std_error=None,
                device="cpu") -> "TorchReference":
        """Everything of ``image_true`` (H, W, 3) the metrics need, on ``device``."""
        import torch
        a_np = np.asarray(image_true, dtype=np.float64)
        if not np.all(np.isfinite(a_np)):
            raise ValueError("metrics: images must be finite")
        a = as_tensor(a_np, device)
        win = ssim_window(a_np.shape)
        exposure = bm.exposure_for(a_np) if exposure is None else exposure
        return cls(a=a, shape=a_np.shape, exposure=float(exposure),
                   data_range=bm.data_range(a_np), norm=float(torch.sqrt(torch.sum(a * a))),
                   mean_sq=float(torch.mean(a * a)), lab=srgb_lab(a, exposure),
                   ssim=ssim_reference(a, win) if win >= 3 else None,
                   noise_rel_l2=bm.noise_rel_l2(a_np, std_error))


def metric_parts(ref: TorchReference, b, shared: Optional[dict] = None):
    """The numbers :func:`torch_metrics` reads back, as one tensor: the sum of
    squared differences, the mean and 95th percentile of CIEDE2000, SSIM (where
    the reference has its terms) and the count of non-finite pixels of ``b``.
    ``shared`` keeps the test image's own parts (its L*a*b*, its SSIM terms)
    across the references it is scored against."""
    import torch
    shared = {} if shared is None else shared
    lab = shared.get(("lab", ref.exposure))
    if lab is None:
        lab = shared[("lab", ref.exposure)] = srgb_lab(b, ref.exposure)
    d = b - ref.a
    de = torch.nan_to_num(delta_e_2000(ref.lab, lab), nan=0.0).flatten()
    parts = [torch.sum(d * d), de.mean(), torch.quantile(de, bm.DELTA_E_PERCENTILE / 100)]
    if ref.ssim is not None:
        own = shared.get(("ssim", ref.ssim["win"]))
        if own is None:
            own = shared[("ssim", ref.ssim["win"])] = ssim_reference(b, ref.ssim["win"])
        parts.append(ssim_from_reference(ref.ssim, own, ref.data_range))
    parts.append((~torch.isfinite(b)).sum().to(b.dtype))
    return torch.stack(parts)


def metrics_from_parts(ref: TorchReference, vals: list, numel: int, prefix: str) -> dict:
    """:func:`torch_metrics`'s dict from :func:`metric_parts`' numbers."""
    if vals[-1] > 0:
        raise ValueError("metrics: images must be finite")
    sq, de_mean, de_p95 = vals[:3]
    mse = sq / numel
    out = {
        "rel_l2": math.sqrt(sq) if ref.norm <= bm.TINY else math.sqrt(mse) / math.sqrt(ref.mean_sq),
        "rmse": math.sqrt(mse),
        "psnr": math.inf if sq == 0 else 10 * math.log10(ref.data_range ** 2 / mse),
        "ssim": vals[3] if ref.ssim is not None else (1.0 if sq == 0 else 0.0),
        "de_mean": de_mean,
        "de_p95": de_p95,
        "noise_rel_l2": ref.noise_rel_l2,
    }
    return {prefix + k: v for k, v in out.items()}


def torch_metrics(ref: TorchReference, image_test, prefix: str = "",
                  shared: Optional[dict] = None) -> dict:
    """:func:`measure.metrics.all_metrics` of ``image_test`` against a prepared reference.

    Returns the same keys (with ``prefix``) and, to 1e-6 relative or better,
    the same values. ``shared`` keeps the test image's own parts (the tensor,
    its L*a*b*, its SSIM terms) across the references it is scored against.
    """
    shared = {} if shared is None else shared
    b = shared.get("tensor")
    if b is None:
        b = shared["tensor"] = as_tensor(image_test, ref.a.device)
    if tuple(b.shape) != tuple(ref.shape):
        raise ValueError(f"metrics: shapes differ: {ref.shape} vs {tuple(b.shape)}")
    vals = metric_parts(ref, b, shared).cpu().tolist()  # one transfer for every number
    return metrics_from_parts(ref, vals, b.numel(), prefix)


# --- the same on a CUDA graph ----------------------------------------------------
#: ``VOLGI_METRICS_GRAPH=1`` scores through CUDA graphs; off by default: on an
#: H100 (2026-12-25, bench/results/h100/metrics_graph_2026-12-25/) the graphed
#: bench's metrics bucket was 4.4-4.6 s against 2.0 s eager, in runs that were not
#: like for like (resumed folders), and its replays' own time 2.0 s: not shown faster
GRAPH_ENV = "VOLGI_METRICS_GRAPH"


def graphs_enabled() -> bool:
    import os
    return os.environ.get(GRAPH_ENV, "0") == "1"


class GraphedMetrics:
    """:func:`metric_parts` of one reference captured as a CUDA graph: a row is
    its image copied into the graph's input, one replay and one read-back. Eager,
    a row's ~130 small Torch operations cost milliseconds of host time each
    (1.1 s of CIEDE2000's own time in a five-scene bench on an H200); replayed,
    the same kernels run, so the numbers are the eager ones, bit for bit. Each
    graph has its own memory pool, freed with its reference (a pool shared with
    a graph already freed fails Torch's allocator)."""

    def __init__(self, ref: TorchReference):
        import torch
        self.ref = ref
        self.inp = torch.zeros(ref.shape, dtype=ref.a.dtype, device=ref.a.device)
        side = torch.cuda.Stream(device=ref.a.device)
        side.wait_stream(torch.cuda.current_stream(ref.a.device))
        with torch.cuda.stream(side):       # warm-up: cuBLAS handles, sort workspaces
            for _ in range(2):
                metric_parts(ref, self.inp)
        torch.cuda.current_stream(ref.a.device).wait_stream(side)
        self.graph = torch.cuda.CUDAGraph()
        with torch.cuda.graph(self.graph, capture_error_mode="thread_local"):
            self.out = metric_parts(ref, self.inp)

    def __call__(self, image_test, prefix: str = "") -> dict:
        import torch
        src = torch.as_tensor(np.asarray(image_test)) if not torch.is_tensor(image_test) \
            else image_test
        if tuple(src.shape) != tuple(self.ref.shape):
            raise ValueError(f"metrics: shapes differ: {self.ref.shape} vs {tuple(src.shape)}")
        self.inp.copy_(src)
        self.graph.replay()
        return metrics_from_parts(self.ref, self.out.cpu().tolist(), self.inp.numel(), prefix)
