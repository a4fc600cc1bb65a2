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
# # Lesson 5: Shadow volume against half-angle slicing
#
# The seed reaches volumetric shadows twice. First the *shadow map for volume
# rendering*: sweep the volume from the light, store the light that reaches every
# slice (a 3-D light-attenuation volume), then sweep it from the eye and read each
# sample's light from that volume. Then *half-angle slicing*: one sweep, with the
# light buffer updated slice by slice as the eye buffer is (lessons 3 and 4).
# Both converge to the same single scattering; they differ in memory (N light
# buffers against two) and in sweeps (two against one).
#
# Your file: `sweep.py`, the light sweep of the shadow volume. The renderer's
# `shadow_volume` method runs it below, and the check compares both methods on the
# slab's closed form.

# %%
import time

import matplotlib.pyplot as plt
import numpy as np

from lessons import scenes
from lessons.lesson05_shadow_volume import SLICE_COUNTS, slab_errors, sweep_from
from lessons.plumbing import student_stages
from lessons.workbook import Workbook, pick
from volgi.render import render

wb = Workbook(5, globals().get("__file__"))
sweep = wb.functions["sweep_shadow_volume"] if wb.written("sweep_shadow_volume") else None
if sweep is None:
    print("  sweep_shadow_volume: not written yet; the renderer's own sweep runs")
stages = {} if sweep is None else {"sweep_light_buffer": sweep_from(sweep)}

# %% [markdown]
# ## 1. The same cloud, both ways
#
# `shadow_volume` (your sweep, then an eye pass of view-aligned slices) beside
# `shadowed` (half-angle slicing). Same slice count, same light-buffer size.

# %%
n_slices, res = pick(24, 128), pick(24, 128)
scene, medium = scenes.builtin("cloud", pixels=pick(24, 128), slices=n_slices,
                               volume=pick(24, 64), light_buffer=res)
images, seconds = [], {}
for method in ("shadow_volume", "shadowed"):
    t0 = time.perf_counter()
    with student_stages(**(stages if method == "shadow_volume" else {})):
        images.append(render(scene, method, "numpy", medium=medium).image)
    seconds[method] = time.perf_counter() - t0
wb.panels("shadow_volume_vs_half_angle.png", images,
          [f"shadow_volume ({seconds['shadow_volume']:.2f} s)",
           f"shadowed, half-angle ({seconds['shadowed']:.2f} s)"],
          title=f"cloud, {n_slices} slices, {res}^2 light buffer")
diff = np.abs(images[0] - images[1]).max() / images[1].max()
print(f"largest difference: {diff:.3f} of the brightest pixel (different slicing, same physics)")

# %% [markdown]
# ## 2. Memory and time
#
# The shadow volume holds one light buffer per slice, `N R^2` texels; half-angle
# slicing ping-pongs two. Times on this machine, one frame each (the first render
# also pays for Python warming up; run the cell twice to compare fairly).

# %%
bytes_per_texel = 4                                       # float32, one channel (achromatic)
memory = {"shadow_volume": n_slices * res * res * bytes_per_texel,
          "shadowed": 2 * res * res * bytes_per_texel}
fig, axes = plt.subplots(1, 2, figsize=(8, 3.2))
axes[0].bar(list(memory), [m / 2 ** 20 for m in memory.values()], color=["tab:orange", "tab:blue"])
axes[0].set_ylabel("light storage [MiB]")
axes[1].bar(list(seconds), list(seconds.values()), color=["tab:orange", "tab:blue"])
axes[1].set_ylabel("one frame [s], NumPy")
for ax in axes:
    ax.tick_params(axis="x", labelsize=8)
wb.figure("memory_and_time.png", fig)
print({k: f"{v / 2 ** 20:.2f} MiB" for k, v in memory.items()})

# %% [markdown]
# ## 3. Agreement on the slab
#
# Both methods against the slab's closed form, 32 to 256 slices: both are too
# bright by `O(ds)` (a sample misses part of its own slice's attenuation), both
# converge at first order.

# %%
fig, ax = plt.subplots(figsize=(6, 3.5))
for method, s in (("shadow_volume", sweep), ("shadowed", None)):
    errs = slab_errors(method, s)
    ax.loglog(SLICE_COUNTS, np.abs(errs), "o-", label=method)
    print(method, ", ".join(f"{n}: {e:+.4f}" for n, e in zip(SLICE_COUNTS, errs)))
ax.set_xlabel("slices")
ax.set_ylabel("relative error against the closed form")
ax.legend(fontsize=8)
wb.figure("slab_agreement.png", fig)

# %% [markdown]
# ## 4. Benchmark: yours, the reference, Warp
#
# The same frame rendered with your functions in place, with the reference's, and
# on Warp (its CPU device here, CUDA where there is one), timed by the bench's
# harness: one warm-up call (Warp compiles its kernels then; its time is shown
# apart), then the median of the timed calls. the sweep is a loop over slices of whole-buffer operations: NumPy vectorises each slice, Warp one thread per texel.
# (With `VOLGI_LESSON_SMALL=1` Warp is left out: compiling takes longer than the
# tiny render.)

# %%
from lessons import benchmark
from lessons.workbook import small

bench_scene = scene
timings = benchmark.time_renders(bench_scene, medium, "shadow_volume", stages,
                                 repeat=pick(1, 5), warp=not small())
what = (f"the cloud in `shadow_volume`, with your sweep, {bench_scene.camera.width}^2 pixels, "
        f"{bench_scene.render.slices} slices")
print(benchmark.report(timings, what))
wb.figure("benchmark.png", benchmark.figure(timings, what))

# %% [markdown]
# ## 5. Check
#
# Your sweep on light passes of known attenuation (plane `k` holds the light
# reaching it), inside the renderer, and on the slab beside half-angle slicing.

# %%
outcomes = wb.check()
