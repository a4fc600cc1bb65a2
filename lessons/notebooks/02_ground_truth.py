# ---
# jupyter:
#   jupytext:
#     formats: py:percent,ipynb
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Lesson 2: Ray-marched ground truth
#
# The seed's slides make one approximation after another: light attenuated slice
# by slice, scattering blurred in a buffer. None of them says how wrong it is.
# This project measures every approximation against ground truth: `raymarch_single`
# (exact single scattering, by marching the eye ray and a shadow ray per sample,
# the step refined until the image stops changing) and `pathtrace` (lesson 9).
# Ground truth is only as good as its pieces, and each piece is checked against
# something that does not share its code:
#
# 1. **trilinear sampling**, cell-centred (voxel `[k, j, i]` is a cell whose value
#    sits at its centre), clamped at the border, zero outside the box: against
#    SciPy's `map_coordinates`;
# 2. **transmittance by ray marching**: against closed-form optical depths, with
#    the error's *convergence order* measured;
# 3. **the slab's closed forms** of single scattering (`docs/ALGORITHM.md`, section
#    6): against numerical quadrature, then used to measure `raymarch_single`.
#
# Your files: `trilinear.py`, `transmittance.py`, `slab.py`.

# %%
import matplotlib.pyplot as plt
import numpy as np

import cpu_reference.sampling as sampling
from cpu_reference.phase import hg_eval
from measure.metrics import convergence_order
from lessons import scenes
from lessons.lesson02_ground_truth import PROFILES, STEP_COUNTS
from lessons.workbook import Workbook, pick
from volgi import closed_forms
from volgi.render import render
from volgi.scene import PhaseSpec

wb = Workbook(2, globals().get("__file__"))


def reference_trilinear(grid, box_min, box_max, points):
    """The reference's sampler (grid coordinates, flattened grid) at world points."""
    import array_api_compat.numpy as xp
    lo = np.asarray(box_min, float)
    vox = (np.asarray(box_max, float) - lo) / np.array(grid.shape[::-1])
    g = sampling.world_to_grid(points[:, 0], points[:, 1], points[:, 2], lo, vox)
    return sampling.trilinear(xp, grid.reshape(-1), grid.shape, *g)


trilinear = wb.student("trilinear", reference_trilinear)
slab_reflected = wb.student("slab_reflected", closed_forms.slab_reflected)
slab_transmitted = wb.student("slab_transmitted", closed_forms.slab_transmitted)

# %% [markdown]
# ## 1. Trilinear sampling
#
# A slice through the cloud's density (a coarse 24^3 copy), sampled at 8 times the
# voxel resolution: the voxel each point falls in, then your trilinear sampler.

# %%
scene, medium = scenes.builtin("cloud", volume=24)
grid = medium.sigma_t.astype(np.float64)                                 # (z, y, x)
lo, hi = np.asarray(medium.box_min), np.asarray(medium.box_max)
n = pick(48, 192)
x, y = np.meshgrid(np.linspace(lo[0], hi[0], n), np.linspace(hi[1], lo[1], n))
points = np.stack([x.ravel(), y.ravel(), np.zeros(n * n)], axis=1)      # the z = 0 plane
vox = (hi - lo) / np.array(grid.shape[::-1])
cell = np.clip(((points - lo) / vox).astype(int), 0, np.array(grid.shape[::-1]) - 1)
nearest = grid[cell[:, 2], cell[:, 1], cell[:, 0]].reshape(n, n)
smooth = np.asarray(trilinear(grid, lo, hi, points)).reshape(n, n)
fig, axes = plt.subplots(1, 2, figsize=(8, 4))
for ax, img, title in zip(axes, (nearest, smooth), ("the voxel a point is in", "yours: trilinear")):
    ax.imshow(img, cmap="magma", extent=(lo[0], hi[0], lo[1], hi[1]))
    ax.set_title(title, fontsize=9)
wb.figure("trilinear_slice.png", fig)

# %% [markdown]
# ## 2. Transmittance and its convergence order
#
# On the sinusoid `sigma_t = 2 + 1.5 sin(5 t)`, the relative error of your march
# against `exp(-tau)` with the closed-form `tau`. Sampling each step at its start
# falls along slope -1; at its middle, along slope -2.

# %%
sigma, tau_of = PROFILES["sinusoid sigma_t = 2 + 1.5 sin(5 t)"]
exact_T = np.exp(-tau_of(0.2, 1.7))
fig, ax = plt.subplots(figsize=(6, 3.5))
start = 0.05
if wb.written("transmittance"):
    errors = [abs(wb.functions["transmittance"](sigma, 0.2, 1.7, k) / exact_T - 1)
              for k in STEP_COUNTS]
    ax.loglog(STEP_COUNTS, errors, "o-",
              label=f"yours (order {convergence_order(STEP_COUNTS, errors):.2f})")
    start = errors[0]
else:
    print("  transmittance: not written yet; only the slopes are drawn")
for p, style in ((1, ":"), (2, "--")):
    ax.loglog(STEP_COUNTS, start * (STEP_COUNTS[0] / np.array(STEP_COUNTS)) ** p, "k" + style,
              lw=1, label=f"slope -{p}")
ax.set_xlabel("steps")
ax.set_ylabel("relative error of T")
ax.legend(fontsize=8)
wb.figure("transmittance_convergence.png", fig)

# %% [markdown]
# ## 3. The slab: your closed forms measure the ground truth
#
# `raymarch_single` (Warp, here on its CPU device) marches the reflecting slab at a
# fixed step, halved each time, against your closed form; its error should fall at
# order 2 (the step's light sample sits at the centroid of its weight).

# %%
steps = (0.1, 0.05, 0.025, 0.0125)
scene, medium, mu0, mu, cos_theta = closed_forms.slab_scene(
    1.0, 0.25, 4.0, 30.0, 20.0, 0.8, pixels=pick(4, 8), method="raymarch_single",
    phase=PhaseSpec("hg", g=0.5))
p = float(hg_eval(np.array([cos_theta]), 0.5)[0])
expected = slab_reflected(0.8, 1.0, p, mu0, mu, 1.0)
errs = []
for step in steps:
    img = render(scene, "raymarch_single", "warp-cpu", medium=medium, step=step, max_level=0,
                 min_level=0).image
    errs.append(abs(float(img.mean()) / expected - 1))
print("raymarch_single against your closed form:",
      ", ".join(f"step {s}: {e:.2e}" for s, e in zip(steps, errs)),
      f"-> order {convergence_order(1 / np.array(steps), errs):.2f}")
tau = np.geomspace(1e-2, 30, 60)
fig, ax = plt.subplots(figsize=(6, 3.5))
ax.semilogx(tau, [slab_reflected(0.8, 1.0, p, mu0, mu, t) for t in tau], label="reflected")
ax.semilogx(tau, [slab_transmitted(0.8, 1.0, p, mu0, mu0, t) for t in tau],
            label="transmitted (mu = mu0)")
ax.set_xlabel("optical thickness tau")
ax.set_ylabel("single-scattered radiance / E")
ax.legend(fontsize=8)
wb.figure("slab_closed_forms.png", fig)

# %% [markdown]
# ## 4. Benchmark: yours, the reference, Warp
#
# Your sampler and the reference's on the same points, and the renderer's Warp
# sampler in a kernel of one thread per point (its CPU device here, CUDA where
# there is one), timed by the bench's harness: a warm-up call (Warp compiles
# then), the median of the timed calls. A sampler is the innermost call of a ray
# marcher: `raymarch_single` makes one per step and ray.

# %%
from lessons import benchmark
from lessons.workbook import small

many = np.random.default_rng(0).uniform(lo, hi, (pick(20_000, 1_000_000), 3))
timings = benchmark.time_calls(benchmark.trilinear_calls(trilinear, reference_trilinear, grid, lo,
                                                         hi, many, warp=not small()),
                               repeat=pick(1, 5))
what = f"trilinear sampling of a {grid.shape[0]}^3 grid at {len(many):,} points"
print(benchmark.report(timings, what))
wb.figure("benchmark.png", benchmark.figure(timings, what))

# %% [markdown]
# ## 5. Check
#
# Trilinear against SciPy (centres, faces, the rim, outside, one voxel);
# transmittance exact for constant and linear extinction, order 2 on the
# sinusoid, positive when thick; the closed forms against quadrature, the limit
# `mu = mu0` included.

# %%
outcomes = wb.check()
