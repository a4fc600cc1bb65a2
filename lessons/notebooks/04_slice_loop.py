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
# # Lesson 4: The slice loop
#
# The seed's *light source attenuation* is three steps per slice: "1. draw slice
# into light buffer, 2. draw slice into image buffer, 3. proceed with next slice".
# The order inside one slice matters more than it looks. This project's spec
# (`docs/ALGORITHM.md`, section 3) takes the eye pass first: the eye sees slice
# `i` lit by the light that reached it, attenuated by slices `< i` only; then the
# light pass attenuates the light by slice `i` for the next one. Do it the other
# way round and every slice is lit through itself.
#
# Sliced single scattering is still biased: a sample in slice `i` misses the half
# of its own slice's attenuation that lies in front of it, so the slicer is a bit
# too bright, by `O(ds)`: doubling the slices halves the error. A homogeneous slab,
# whose single scattering has a closed form, measures the sign and the order.
#
# Your files: `attenuate.py` (the light pass's arithmetic) and `slice_loop.py` (the
# loop, with two light buffers that a light pass reads and writes in turn).

# %%
import matplotlib.pyplot as plt
import numpy as np

from cpu_reference.light_buffer import draw_slice_light_view_direct
from lessons import scenes
from lessons.lesson04_slice_loop import SLICE_COUNTS, render_with_loop, slab_errors
from lessons.plumbing import student_stages
from lessons.workbook import Workbook, pick
from volgi.render import render

wb = Workbook(4, globals().get("__file__"))
attenuate = wb.student("attenuate", draw_slice_light_view_direct)

# %% [markdown]
# ## 1. Your loop in the renderer: `single` beside `shadowed`
#
# `single` lights every sample with the full light (no light pass); `shadowed`
# runs your loop and your `attenuate`: the cloud's far side falls into its own
# shadow. (Until your `slice_loop` is written, the reference's loop runs.)

# %%
loop = wb.functions["slice_loop"] if wb.written("slice_loop") else None
if loop is None:
    print("  slice_loop: not written yet; the renderer's own loop runs")
scene, medium = scenes.builtin("cloud", pixels=pick(24, 96), slices=pick(24, 128),
                               volume=pick(24, 64), light_buffer=pick(24, 96))
images = []
for method in ("single", "shadowed"):
    stages = {"attenuate": attenuate} if method == "shadowed" else {}
    if loop is not None:
        stages["render_half_angle"] = render_with_loop(loop)
    with student_stages(**stages):
        images.append(render(scene, method, "numpy", medium=medium).image)
wb.panels("single_vs_shadowed.png", images, ["single: no shadows", "shadowed: your loop"],
          title="cloud, one light 45 degrees from above")

# %% [markdown]
# ## 2. The bias and its order, on the slab
#
# The relative error of the slab's sliced single scattering against its closed
# form, for 32 to 256 slices, with your functions: it should be positive and fall
# along the slope -1 line. A loop that lights a slice through itself lands below
# zero; a light pass that removes too much never converges.

# %%
errs = slab_errors(loop, attenuate)
fig, ax = plt.subplots(figsize=(6, 3.5))
ax.loglog(SLICE_COUNTS, np.abs(errs), "o-", label="|rendered / closed form - 1|, yours")
ref = np.abs(errs[0]) * SLICE_COUNTS[0] / np.array(SLICE_COUNTS)
ax.loglog(SLICE_COUNTS, ref, "k--", lw=1, label="slope -1 (first order)")
ax.set_xlabel("slices")
ax.set_ylabel("relative error")
ax.legend(fontsize=8)
wb.figure("slab_convergence.png", fig)
print("signed errors:", ", ".join(f"{n}: {e:+.4f}" for n, e in zip(SLICE_COUNTS, errs)))

# %% [markdown]
# ## 3. Benchmark: yours, the reference, Warp
#
# The same frame rendered with your functions in place, with the reference's, and
# on Warp (its CPU device here, CUDA where there is one), timed by the bench's
# harness: one warm-up call (Warp compiles its kernels then; its time is shown
# apart), then the median of the timed calls. your loop drives the reference's passes, so it should cost what the reference's does; Warp keeps both light buffers on the device and launches one kernel per pass.
# (With `VOLGI_LESSON_SMALL=1` Warp is left out: compiling takes longer than the
# tiny render.)

# %%
from lessons import benchmark
from lessons.workbook import small

bench_scene = scene
timings = benchmark.time_renders(bench_scene, medium, "shadowed", dict({"attenuate": attenuate}, **({"render_half_angle": render_with_loop(loop)} if loop else {})),
                                 repeat=pick(1, 5), warp=not small())
what = (f"the cloud in `shadowed`, with your loop and attenuation, {bench_scene.camera.width}^2 pixels, "
        f"{bench_scene.render.slices} slices")
print(benchmark.report(timings, what))
wb.figure("benchmark.png", benchmark.figure(timings, what))

# %% [markdown]
# ## 4. Check
#
# `attenuate` on random, dense, thin, empty and opaque slices; your loop on
# buffers that record what every pass read (eye before light, slice `i` lit by
# slices `< i`, no pass reading what it writes); your loop in the renderer; and
# the slab's sign and order.

# %%
outcomes = wb.check()
