"""The planner's pilot truth: ``pathtrace`` at the pilot size, pooled over chunks.

:class:`TruthPool` traces chunks at seeds of their own until the pool's
noise floor (relative L2 of its standard error) reaches a target; a later,
lower target traces on from what is there. On the CPU a chunk is split over
the cores: a Warp CPU launch runs on one thread and lets go of the
interpreter, so two threads trace 1.7x faster on the 2-core CPU (issue 29).
"""
from __future__ import annotations

import math
import os
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Optional

import numpy as np

from .registry import BACKENDS
from .scene import Scene

TRUTH_FIRST_SPP = 256
TRUTH_MAX_SPP = 16384
TRUTH_MAX_DEPTH = 1024
TRUTH_SEED = 15485863
#: a chunk of at least twice this many samples is split over the workers
TRUTH_SPLIT_SPP = 128
#: the pilot truth's estimator: a candidate that is it (at fewer samples) has the
#: truth's own noise, scaled by the samples (:func:`volgi.pilot_error.transfer_input`)
TRUTH_METHOD = "pathtrace"


def rel_l2(truth: np.ndarray, image: np.ndarray) -> float:
    """``||image - truth|| / ||truth||`` (scikit-image's ``normalized_root_mse``)."""
    t = np.asarray(truth, np.float64)
    d = np.asarray(image, np.float64) - t
    return float(np.sqrt(np.sum(d * d) / max(np.sum(t * t), 1e-300)))


@dataclass
class Truth:
    image: np.ndarray        # (H, W, 3) mean radiance
    std_error: np.ndarray    # (H, W, 3) standard error of the mean
    spp: int
    floor: float             # relative L2 of std_error
    seconds: float
    sample_seconds: float = math.nan     # a frame's seconds per sample: the last chunk traced alone


class TruthPool:
    """Pilot truths per size, pooled over chunks at seeds of their own: a
    later budget that needs a lower floor traces on from what is there. On the
    CPU a chunk's samples are split over ``workers`` threads, each at a seed of
    its own (a CUDA launch already fills its device: one worker)."""

    def __init__(self, renderer, scene: Scene, max_spp: int = TRUTH_MAX_SPP,
                 workers: Optional[int] = None):
        self.renderer, self.scene, self.max_spp = renderer, scene, int(max_spp)
        self.workers = int(workers) if workers is not None else cpu_workers(renderer)
        self.pools: dict = {}
        self.warm = False

    def truth(self, size: tuple, target_floor: float, first_spp: Optional[int] = None) -> Truth:
        """The truth at ``size`` down to ``target_floor`` (``first_spp``: the
        first chunk's samples where none are traced yet)."""
        p = self.pools.setdefault(size, {"sum": 0.0, "var": 0.0, "n": 0, "chunks": 0, "s": 0.0,
                                         "rate": math.nan})
        sc = self.scene.with_camera(width=size[0], height=size[1])
        if not self.warm:      # kernels load, and resident parts build, in an untimed sample
            self._chunk(sc, 1, TRUTH_SEED - 1)
            self.warm = True
        while True:
            if p["n"]:
                img = p["sum"] / p["n"]
                std = np.sqrt(p["var"]) / p["n"]
                floor = rel_l2(img, img + std)
                if floor <= target_floor or p["n"] >= self.max_spp:
                    return Truth(img, std, p["n"], floor, p["s"], p["rate"])
                need = p["n"] * (floor / target_floor) ** 2 * 1.15
                k = int(min(max(need - p["n"], p["first"]), self.max_spp - p["n"]))
            else:
                k = p["first"] = min(first_spp or TRUTH_FIRST_SPP, TRUTH_FIRST_SPP, self.max_spp)
            self._trace(sc, k, p)

    def _chunk(self, sc: Scene, spp: int, seed: int) -> tuple:
        t0 = time.perf_counter()
        r = self.renderer.render(TRUTH_METHOD, scene=sc, spp=spp, max_depth=TRUTH_MAX_DEPTH,
                                 seed=seed)
        return r, time.perf_counter() - t0

    def _trace(self, sc: Scene, k: int, p: dict) -> None:
        """``k`` more samples into the pool ``p``, split into chunks of their own
        seeds, pooled in seed order (the same pool whatever the threads' timing).
        The first chunk runs alone: its rate is a frame's own, which the truth's
        estimator's plans are timed by (threads side by side run 0.84x as fast)."""
        n = max(1, min(self.workers if p["chunks"] else 1, k // TRUTH_SPLIT_SPP))
        parts = [k // n + (i < k % n) for i in range(n)]
        seeds = [TRUTH_SEED + 1009 * (p["chunks"] + i) for i in range(n)]
        t0 = time.perf_counter()
        if n == 1:
            done = [self._chunk(sc, parts[0], seeds[0])]
        else:
            with ThreadPoolExecutor(n) as pool:
                done = list(pool.map(lambda a: self._chunk(sc, *a), zip(parts, seeds)))
        p["s"] += time.perf_counter() - t0
        for spp, (r, dt) in zip(parts, done):
            se = np.zeros_like(r.image) if r.std_error is None else r.std_error
            p["sum"] = p["sum"] + spp * np.asarray(r.image, np.float64)
            p["var"] = p["var"] + (spp * np.asarray(se, np.float64)) ** 2
            p["n"] += spp
            p["chunks"] += 1
        if n == 1:
            p["rate"] = done[0][1] / parts[0]


def cpu_workers(renderer) -> int:
    """Threads for the pilot truth: the CPU's cores on a CPU device, else one."""
    if str(BACKENDS[renderer.backend].device) != "cpu":
        return 1
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
               else (os.cpu_count() or 1))
