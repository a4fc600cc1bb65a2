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
# # Lesson 7: Approximate multiple scattering, the blur
#
# The seed's next step: "light is scattered multiple times before it reaches the
# eye". Kniss et al. carry a second quantity in the light buffer, the *indirect*
# light, and approximate its many forward scatterings by a blur: in each light
# pass, every texel of the next slice averages `K` taps of this slice's indirect
# light over a disk of radius `r = ds tan(cone)` (the cone of forward-scattered
# light), then attenuates it. The seed's slide shows the other placement too,
# "sample light buffer multiple times jittered around the original position": blur
# when the eye pass *reads* the light buffer. This project has both
# (`render.blur = "propagate" | "lookup"`).
#
# Two things must hold whatever the pattern: a constant buffer stays constant (a
# blur moves light, it makes none), and `K = 1` is no blur at all.
#
# Your files: `tap_pattern.py` (the taps) and `blur.py` (the radius and the blur).

# %%
import math

import matplotlib.pyplot as plt
import numpy as np

import array_api_compat.numpy as xp
import cpu_reference.light_buffer as light_buffer
import volgi.frame as frame
from lessons import scenes
from lessons.lesson07_blur import blur_from
from lessons.plumbing import student_stages
from lessons.workbook import Workbook, pick
from volgi.render import render

wb = Workbook(7, globals().get("__file__"))
tap_pattern = wb.student("tap_pattern", frame.tap_pattern)
reference_blur = light_buffer.blur_light_buffer   # bound now: the renderer's stage is swapped below
blur_light_buffer = wb.student("blur_light_buffer", lambda I, tu, tv, r, p, rot=0.0:
                               reference_blur(xp, I, tu, tv, r, p, rot, np.asarray))

# %% [markdown]
# ## 1. The taps
#
# Your pattern for K = 8 and 64; the dashed circles split the disk into four rings
# of equal area, so an even pattern puts a quarter of its taps in each.

# %%
fig, axes = plt.subplots(1, 2, figsize=(7, 3.6))
for ax, K in zip(axes, (8, 64)):
    p = np.asarray(tap_pattern(K))
    ax.add_patch(plt.Circle((0, 0), 1, fill=False, color="k"))
    for q in (0.25, 0.5, 0.75):
        ax.add_patch(plt.Circle((0, 0), math.sqrt(q), fill=False, color="grey", ls="--", lw=0.8))
    ax.scatter(p[:, 0], p[:, 1], s=12)
    ax.set_aspect("equal")
    ax.set_xlim(-1.1, 1.1)
    ax.set_ylim(-1.1, 1.1)
    ax.set_title(f"K = {K}", fontsize=9)
wb.figure("tap_pattern.png", fig)

# %% [markdown]
# ## 2. Direct against indirect light on the cloud
#
# `shadowed` carries the direct light only; `multiple` adds the blurred, attenuated
# indirect light (your pattern and blur in the renderer). Their difference is the
# indirect light alone, shown at the same exposure: it fills the cloud's shadowed
# side, where direct light does not reach.

# %%
scene, medium = scenes.builtin("cloud", pixels=pick(24, 128), slices=pick(24, 128),
                               volume=pick(24, 64), light_buffer=pick(24, 128))
stages = {"tap_pattern": tap_pattern, "blur_light_buffer": blur_from(blur_light_buffer)}
direct = render(scene, "shadowed", "numpy", medium=medium).image
with student_stages(**stages):
    both = render(scene, "multiple", "numpy", medium=medium).image
indirect = np.clip(both - direct, 0.0, None) + np.asarray(scene.render.background, np.float32)
wb.panels("direct_vs_indirect.png", [direct, both, indirect],
          ["direct (shadowed)", "direct + indirect (multiple)", "indirect alone"],
          title="cloud, your blur")

# %% [markdown]
# ## 3. Where the blur goes: while the light propagates, or at lookup
#
# Blurring at lookup uses one disk of radius `r sqrt(i)` at slice `i`, whose
# spread matches `i` successive blurs of radius `r`; it is cheaper (no blur per
# light texel and slice) and blurs differently near edges.
#
# At the cloud's own settings the radius is under a texel and the four pictures
# look alike, so here the cone is opened to 50 degrees over fewer, thicker
# slices: a radius of about ten texels. The indirect light alone is shown (the
# blur acts on nothing else), then what the blur changed, `K = 8` minus `K = 1`,
# for each placement, with a colour bar, and one row of pixels through the cloud.

# %%
wide = scene.with_render(cone_angle=50.0, slices=pick(16, 32))
direct_wide = render(wide, "shadowed", "numpy", medium=medium).image
setup = frame.setup_slicing(wide, medium, wide.render.slices)
print(f"blur radius: {setup.blur_radius_texels:.2f} texels per slice")
indirect_by = {}
for placement in ("propagate", "lookup"):
    for taps in (1, 8):
        s = wide.with_render(blur=placement, taps=taps)
        with student_stages(**stages):
            img = render(s, "multiple", "numpy", medium=medium).image
        indirect_by[placement, taps] = np.clip(img - direct_wide, 0.0, None)
# linear radiance in false colour, one scale for all four (an sRGB picture of
# light this smooth saturates and hides the differences)
top = max(float(v.mean(axis=-1).max()) for v in indirect_by.values()) or 1.0
fig, axes = plt.subplots(1, 4, figsize=(13, 3.3), layout="constrained")
for ax, ((placement, taps), img) in zip(axes, indirect_by.items()):
    im = ax.imshow(img.mean(axis=-1), cmap="inferno", vmin=0.0, vmax=top)
    ax.set_title(f"indirect, {placement}, K = {taps}", fontsize=9)
    ax.axis("off")
fig.colorbar(im, ax=list(axes), fraction=0.012, pad=0.01, label="indirect radiance")
fig.suptitle(f"cloud, multiple, cone 50 deg, radius {setup.blur_radius_texels:.1f} texels",
             fontsize=9)
wb.figure("blur_placement.png", fig)

fig, axes = plt.subplots(1, 3, figsize=(11, 3.4))
row = direct_wide.shape[0] // 2
for ax, placement in zip(axes[:2], ("propagate", "lookup")):
    change = (indirect_by[placement, 8] - indirect_by[placement, 1]).mean(axis=-1)
    top = float(np.abs(change).max()) or 1.0
    im = ax.imshow(change, cmap="RdBu_r", vmin=-top, vmax=top)
    ax.axhline(row, color="k", lw=0.6, ls=":")
    ax.set_title(f"{placement}: K = 8 minus K = 1", fontsize=9)
    ax.axis("off")
    fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
for (placement, taps), img in indirect_by.items():
    axes[2].plot(img[row].mean(axis=-1), label=f"{placement}, K = {taps}",
                 ls="-" if taps == 8 else "--")
axes[2].set_xlabel("column (the dotted row)")
axes[2].set_ylabel("indirect radiance")
axes[2].legend(fontsize=7)
wb.figure("blur_change.png", fig)
if wb.written("blur_radius_texels"):
    mine = wb.functions["blur_radius_texels"](setup.ds_light, wide.render.cone_angle,
                                              min(setup.light.du, setup.light.dv))
    print(f"blur radius of these slices: yours {mine:.3f} texels, the renderer's "
          f"{setup.blur_radius_texels:.3f}")

# %% [markdown]
# ## 4. Benchmark: yours, the reference, Warp
#
# The same frame rendered with your functions in place, with the reference's, and
# on Warp (its CPU device here, CUDA where there is one), timed by the bench's
# harness: one warm-up call (Warp compiles its kernels then; its time is shown
# apart), then the median of the timed calls. the blur is K lookups per light texel and slice, the costliest stage of `multiple` in NumPy; on Warp each texel's K taps run in one thread.
# (With `VOLGI_LESSON_SMALL=1` Warp is left out: compiling takes longer than the
# tiny render.)

# %%
from lessons import benchmark
from lessons.workbook import small

bench_scene = scene
timings = benchmark.time_renders(bench_scene, medium, "multiple", stages,
                                 repeat=pick(1, 5), warp=not small())
what = (f"the cloud in `multiple`, with your pattern and blur, {bench_scene.camera.width}^2 pixels, "
        f"{bench_scene.render.slices} slices")
print(benchmark.report(timings, what))
wb.figure("benchmark.png", benchmark.figure(timings, what))

# %% [markdown]
# ## 5. Check
#
# Your pattern even in area and centred, `K = 1` the centre alone; the radius; the
# blur keeping a constant buffer constant, plain for `K = 1` and radius 0, as the
# reference on random buffers and rotations; your blur in the renderer, both
# placements.

# %%
outcomes = wb.check()
