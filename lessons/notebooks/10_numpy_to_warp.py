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
# # Lesson 10: From NumPy to Warp
#
# The seed's slicers are real-time because the GPU runs every texel of a pass at
# once. This project has every stage twice: `cpu_reference/` in NumPy, the readable
# spec, and `gpu_warp/` in NVIDIA Warp, one kernel per stage under the same name,
# checked stage by stage against the reference. Here you port one stage yourself:
# lesson 4's light pass, one thread per texel, with the ping-pong buffers a GPU
# needs (a kernel that reads what it writes races). Warp compiles the same kernel
# for its CPU device, where it is checked; on a machine with an NVIDIA GPU it also
# runs on `cuda:0`, and this notebook times all of them.
#
# Your file: `light_kernel.py` (the kernel and its host loop).

# %%
import matplotlib.pyplot as plt
import numpy as np

from gpu_warp.device import available_warp_devices
from lessons import scenes
from lessons.lesson10_warp import (light_pass_inputs, run_sweep, time_light_pass,
                                   time_numpy_light_pass)
from lessons.workbook import Workbook, pick
from volgi.render import render

wb = Workbook(10, globals().get("__file__"))
kernel, sweep = wb.functions.get("light_pass_kernel"), wb.functions.get("light_sweep")
if not wb.written("light_pass_kernel", "light_sweep"):
    print("  light_kernel.py: not written yet; the cells below show the reference alone")
    kernel = None

# %% [markdown]
# ## 1. Your light buffer against the reference's
#
# The cloud's light buffer after the last slice: the reference's (NumPy) and yours
# (Warp, CPU device), and their difference, each with its colour bar (the
# difference's is in units of the light entering the volume, 1).

# %%
scene, medium = scenes.builtin("cloud", pixels=pick(16, 64), slices=pick(16, 128),
                               volume=pick(16, 64), light_buffer=pick(16, 128))
ref = render(scene, "shadowed", "numpy", medium=medium, trace={"light_buffer"}).trace["light_buffer"]
inputs = light_pass_inputs(scene, medium, "cpu")
panels = [ref[-1][..., 0]]
titles = ["reference (NumPy)"]
if kernel is not None:
    yours, problems = run_sweep(kernel, sweep, inputs)
    mine = yours[len(inputs.s) - 1].reshape(inputs.res, inputs.res)
    panels += [mine, np.abs(mine - ref[-1][..., 0])]
    titles += ["yours (Warp, cpu)", "|difference|"]
    print("problems:", problems or "none", "; largest difference:",
          f"{np.abs(mine - ref[-1][..., 0]).max():.2g}")
fig, axes = plt.subplots(1, len(panels), figsize=(3.4 * len(panels), 3.4), squeeze=False)
for ax, img, title in zip(axes[0], panels, titles):
    diff = title == "|difference|"
    im = ax.imshow(img, cmap="magma" if diff else "inferno", vmin=0,
                   vmax=max(float(img.max()), 1e-12) if diff else 1)
    ax.set_title(title, fontsize=9)
    ax.axis("off")
    fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04,
                 format="%.1e" if diff else None)    # light reaching the texel, or its error
wb.figure("light_buffer_warp.png", fig)

# %% [markdown]
# ## 2. NumPy against Warp, CPU and CUDA
#
# One frame's light passes (all slices), median of three after a warm-up that
# compiles the kernel. On this course's laptops only the CPU device exists; on a
# GPU machine `cuda:0` joins in.

# %%
if kernel is not None:
    seconds = {"NumPy (reference)": time_numpy_light_pass(scene, medium)}
    for device in available_warp_devices():
        seconds[f"Warp, {device} (yours)"] = time_light_pass(kernel, sweep, scene, medium, device)
    fig, ax = plt.subplots(figsize=(6, 3))
    ax.barh(list(seconds), [1e3 * s for s in seconds.values()], color="tab:blue")
    ax.set_xlabel(f"ms per frame ({len(inputs.s)} light passes, {inputs.res}^2 texels)")
    wb.figure("light_pass_timing.png", fig)
    for k, v in seconds.items():
        print(f"{k:28s} {1e3 * v:9.2f} ms")

# %% [markdown]
# ## 3. Check
#
# Your kernel and loop against the reference's light buffer after every slice
# (light behind the viewer and facing it), with the tolerance derived from the
# float32 reference's own distance from float64; ping-pong enforced.

# %%
outcomes = wb.check()
