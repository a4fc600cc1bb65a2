import time, numpy as np, torch
from measure.metrics_torch import TorchReference
rng = np.random.default_rng(0)
for n in (256, 512):
    a = rng.random((n, n, 3)).astype(np.float32)
    b = (a + 0.01 * rng.standard_normal(a.shape)).astype(np.float32)
    t = time.perf_counter(); ref = TorchReference.prepare(a, 1.0, None, device="cuda"); torch.cuda.synchronize()
    prep = time.perf_counter() - t
    t = time.perf_counter(); ref.metrics(b, prefix="ref_", shared={}); first = time.perf_counter() - t
    ts = []
    for _ in range(20):
        t = time.perf_counter(); ref.metrics(b, prefix="ref_", shared={}); ts.append(time.perf_counter() - t)
    print(f"{n}^2 torch-cuda metrics: prepare {1e3*prep:.1f} ms, first {1e3*first:.1f} ms, then median {1e3*np.median(ts):.2f} ms")
