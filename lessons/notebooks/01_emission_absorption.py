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
# # Lesson 1: Emission-absorption
#
# The seed's *physical model of radiative transfer* has an increase term (emission
# `q`, in-scattering `j`) and a decrease term (absorption `kappa` plus
# out-scattering `sigma`: extinction `sigma_t`). Before any light transport,
# volume rendering keeps only emission and absorption: every sample glows with its
# own colour and hides what lies behind it. That model is the skeleton every
# later lesson hangs light on, and it is three small functions:
#
# 1. the **opacity** of one slice of length `ds`: `alpha = 1 - exp(-sigma_t ds)`;
# 2. the **under** operator (slices front to back) and the **over** operator
#    (back to front), on premultiplied colour `c = alpha s`;
# 3. **opacity correction**, for opacities defined at another sampling distance.
#
# Your files: `opacity.py`, `under.py`, `over.py`, `opacity_correction.py`
# (`volgi lesson start 1 DIR` copies them next to this notebook).

# %%
import numpy as np

from cpu_reference import compositing
from cpu_reference.transfer import correct_opacity as reference_correct_opacity
from cpu_reference.transfer import opacity as reference_opacity
from lessons import scenes
from lessons.plumbing import student_stages
from lessons.workbook import Workbook, pick
from volgi.render import render

wb = Workbook(1, globals().get("__file__"))
opacity = wb.student("opacity", reference_opacity)
composite_under = wb.student("composite_under", compositing.composite_under)
composite_over = wb.student("composite_over", compositing.composite_over)

# %% [markdown]
# ## 1. Opacity in float32
#
# A renderer takes hundreds of slices, so each is thin: `tau = sigma_t ds` of 1e-4
# is common, 1e-9 happens in faint haze. In float32, `exp(-tau)` for such a `tau`
# is 1 or one rounding step below it, and `1 - exp(-tau)` keeps only that
# rounding. The reference (`cpu_reference/transfer.py: opacity`) avoids it; write
# yours in `opacity.py` and compare the relative error below (float64 is the truth).

# %%
import matplotlib.pyplot as plt

tau = np.logspace(-12, 1, 400).astype(np.float32)
truth = -np.expm1(-tau.astype(np.float64))
naive = np.float32(1) - np.exp(-tau)
curves = {"naive 1 - exp(-tau)": naive, "reference": reference_opacity(tau, np.float32(1)),
          "yours (dashed)": opacity(tau, np.float32(1))}
fig, ax = plt.subplots(figsize=(6, 3.5))
for label, a in curves.items():
    err = np.abs(np.asarray(a, np.float64) - truth) / truth
    ax.loglog(tau, np.maximum(err, 1e-9), label=label, ls="--" if "yours" in label else "-")
ax.axhline(2.0 ** -23, color="grey", ls="--", lw=1, label="float32 epsilon")
ax.set_xlabel("optical depth tau of one slice")
ax.set_ylabel("relative error of alpha (floor 1e-9)")
ax.legend(fontsize=8)
wb.figure("opacity_float32.png", fig)

# %% [markdown]
# ## 2. Under and over
#
# The eye buffer keeps the colour `C` and the transmittance `T` of what has been
# composited. Front to back, a new slice lies *behind*: it is seen through `T`.
# Back to front, it lies *in front*: it hides part of `C`. Both orders must give
# the same picture of the same stack. Keeping `T` rather than the opacity `A = 1 - T`
# keeps tiny transmittances exact in float32 (`1 - A` cancels below 6e-8).

# %%
rng = np.random.default_rng(0)
alpha = rng.uniform(0, 1, (12, 1, 1)).astype(np.float32)
alpha[3] = 0.0                                            # a transparent slice
c = (alpha * rng.uniform(0, 1, (12, 1, 3))).astype(np.float32)
C, T = np.zeros((1, 3), np.float32), np.ones((1, 1), np.float32)
for i in range(12):
    C, T = composite_under(C, T, c[i].copy(), alpha[i].copy())
Cb, Tb = np.zeros((1, 3), np.float32), np.ones((1, 1), np.float32)
for i in reversed(range(12)):
    Cb, Tb = composite_over(Cb, Tb, c[i].copy(), alpha[i].copy())
print("under, front to back:", C.ravel(), T.ravel())
print("over, back to front: ", Cb.ravel(), Tb.ravel())

# %% [markdown]
# ## 3. Your operators in the renderer
#
# The slicer (`cpu_reference/slicer.py: draw_slice`) composites with *under* when
# the light is behind the viewer and with *over* when it faces the viewer (lesson 3
# says why). Below, the cloud is rendered in `emission_absorption` with your three
# functions in place of the reference's: each sample shows its local colour only.

# %%
scene, medium = scenes.builtin("cloud", pixels=pick(24, 96), slices=pick(24, 96),
                               volume=pick(24, 64))
images, titles = [], []
for side, direction, operator in (
        ("light behind the viewer: under", (0.2, -0.3, -1.0), {"composite_under": composite_under}),
        ("light facing the viewer: over", (0.2, -0.3, 1.0), {"composite_over": composite_over})):
    lit = scenes.with_light(scene, direction)
    with student_stages(opacity=opacity, **operator):
        images.append(render(lit, "emission_absorption", "numpy", medium=medium).image)
    titles.append(side)
wb.panels("emission_absorption.png", images, titles, title="cloud, emission-absorption")

# %% [markdown]
# ## 4. Opacity correction
#
# A transfer function often stores an opacity `alpha0` per sample spacing `ds0`.
# Sampled at `ds = ds0 / k`, the same stretch of medium is crossed by `k` slices;
# with `alpha0` each, it turns `k` times too opaque. Corrected opacities keep the
# transmittance of the stretch whatever `k` is.

# %%
correct_opacity = wb.student("correct_opacity", reference_correct_opacity)
alpha0, ds0 = np.float32(0.3), 0.1
ks = np.arange(1, 33)
uncorrected = [(1 - alpha0) ** k for k in ks]
corrected = [float((1 - correct_opacity(np.array([alpha0]), ds0 / k, ds0)[0]) ** k) for k in ks]
fig, ax = plt.subplots(figsize=(6, 3.5))
ax.semilogy(ks, uncorrected, "o-", ms=3, label="alpha0 at every slice")
ax.semilogy(ks, corrected, "s-", ms=3, label="corrected (yours)")
ax.axhline(1 - alpha0, color="grey", ls="--", lw=1, label="transmittance of ds0")
ax.set_xlabel("slices per ds0")
ax.set_ylabel("transmittance of one ds0")
ax.legend(fontsize=8)
wb.figure("opacity_correction.png", fig)

# %% [markdown]
# ## 5. Benchmark: yours, the reference, Warp
#
# The same frame rendered with your functions in place, with the reference's, and
# on Warp (its CPU device here, CUDA where there is one), timed by the bench's
# harness: one warm-up call (Warp compiles its kernels then; its time is shown
# apart), then the median of the timed calls. your opacity and under are called once per slice on every pixel the slice covers: NumPy vectorises them over pixels, Warp runs the whole slice loop as compiled kernels.
# (With `VOLGI_LESSON_SMALL=1` Warp is left out: compiling takes longer than the
# tiny render.)

# %%
from lessons import benchmark
from lessons.workbook import small

bench_scene = scenes.with_light(scene, (0.2, -0.3, -1.0))
timings = benchmark.time_renders(bench_scene, medium, "emission_absorption", {"opacity": opacity, "composite_under": composite_under},
                                 repeat=pick(1, 5), warp=not small())
what = (f"the cloud in `emission_absorption`, light behind the viewer, {bench_scene.camera.width}^2 pixels, "
        f"{bench_scene.render.slices} slices")
print(benchmark.report(timings, what))
wb.figure("benchmark.png", benchmark.figure(timings, what))

# %% [markdown]
# ## 6. Check
#
# `volgi lesson check 1 DIR` runs the same checks from a shell: opacity of thin,
# thick, empty and opaque slices in float32; under and over slice by slice with
# alpha 0 and 1, chromatic transmittance and in-place code; under front to back
# against over back to front; opacity correction; your operators in the renderer.

# %%
outcomes = wb.check()
