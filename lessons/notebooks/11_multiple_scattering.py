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
# # Lesson 11: Multiple scattering in 3-D: the diffusion source
#
# Lesson 7 approximated multiple scattering by blurring the light buffer. The
# `diffusion` method (`docs/ALGORITHM.md` section 4b) solves for it in 3-D:
# `-div(D grad phi) + sigma_a phi = q0` on a coarse grid, for the fluence `phi` of
# light scattered at least once. Everything starts from the source `q0`, the sun
# light scattered **once** per unit volume: `sigma_s E T_sun`, with `T_sun` from
# the shadow optical depth.
#
# On a grid, `sigma_s T_sun` at a cell's centre is only first order: a cell of
# optical thickness 5 would scatter far more light than reaches it. The renderer
# instead cuts every cell into *strata* along the light. A stratum of chord `c`
# receives `T_front = exp(-tau_front)`, passes `exp(-sigma_t c)` of it, and
# scatters the fraction `albedo` of what it loses, spread over its chord.
#
# Your file: `source.py`, `stratum_source(sigma_t, albedo, tau_front, chord)`. The
# renderer's `diffusion` method calls it for every stratum below.

# %%
import matplotlib.pyplot as plt
import numpy as np

from cpu_reference.diffusion import stratum_source as reference_source
from lessons import scenes
from lessons.lesson11_multiple_scattering import slab_strata
from lessons.plumbing import student_stages
from lessons.workbook import Workbook, pick
from volgi.render import render

wb = Workbook(11, globals().get("__file__"))
source = wb.student("stratum_source", reference_source)
stages = {"stratum_source": wb.functions["stratum_source"]} \
    if wb.written("stratum_source") else {}

# %% [markdown]
# ## 1. The slab: the source decays as exp(-sigma_t z)
#
# A homogeneous slab, `sigma_t = 2`, cut into strata of three thicknesses. The
# exact source of a stratum `[z0, z1]` is `albedo (exp(-sigma z0) - exp(-sigma z1)) / c`;
# the centre-point guess `albedo sigma exp(-sigma z_mid)` is drawn beside it.

# %%
fig, ax = plt.subplots(figsize=(6.4, 3.6))
z_fine = np.linspace(0.0, 3.0, 300)
ax.plot(z_fine, 0.8 * 2.0 * np.exp(-2.0 * z_fine), "k-", lw=1, label="0.8 * 2 exp(-2 z)")
for chord, colour in ((0.1, "tab:blue"), (0.5, "tab:orange"), (1.5, "tab:red")):
    n = int(round(3.0 / chord))
    sig, alb, tau, exact = slab_strata(2.0, 0.8, chord, n)
    yours = np.asarray(source(sig, alb, tau, chord))[:, 0]
    midpoint = (alb * sig * np.exp(-tau - 0.5 * sig * chord))[:, 0]
    edges = chord * np.arange(n + 1)
    ax.stairs(yours, edges, color=colour, label=f"yours, strata of {chord:g}")
    ax.plot(edges[:-1] + 0.5 * chord, midpoint, "x", color=colour)
    print(f"chord {chord:g}: largest relative error against the closed form "
          f"{np.max(np.abs(yours / exact[:, 0] - 1)):.2g}")
ax.set_xlabel("depth along the light z")
ax.set_ylabel("source q0 (x: centre point)")
ax.legend(fontsize=8)
wb.figure("slab_source.png", fig)

# %% [markdown]
# ## 2. Energy: strata of any thickness add up
#
# Along a row through the slab, `sum q c` must be `albedo (1 - T)` of the row:
# the light the beam loses, times the albedo. Yours against the centre-point
# guess, as the strata thicken.

# %%
chords = np.geomspace(0.01, 3.0, pick(8, 24))
err_yours, err_mid = [], []
for chord in chords:
    n = max(int(round(3.0 / chord)), 1)
    sig, alb, tau, _ = slab_strata(2.0, 0.8, chord, n)
    want = alb[0] * -np.expm1(-sig[0] * chord * n)
    err_yours.append(abs((np.asarray(source(sig, alb, tau, chord)) * chord).sum(0)[0] / want[0] - 1))
    mid = alb * sig * np.exp(-tau - 0.5 * sig * chord)
    err_mid.append(abs((mid * chord).sum(0)[0] / want[0] - 1))
fig, ax = plt.subplots(figsize=(6.4, 3.4))
ax.loglog(chords, np.maximum(err_yours, 1e-17), "o-", label="yours")
ax.loglog(chords, err_mid, "x-", label="centre point")
ax.set_xlabel("stratum chord (slab of sigma_t = 2, depth 3)")
ax.set_ylabel("relative error of the scattered energy")
ax.legend(fontsize=8)
wb.figure("energy.png", fig)

# %% [markdown]
# ## 3. Inside the renderer
#
# `shadowed` is the single scattering alone; `diffusion` adds the light scattered
# twice and more, solved from your source. The path tracer, the ground truth,
# follows every order (at full size only; with `VOLGI_LESSON_SMALL=1` it is left out).

# %%
from lessons.workbook import small
from skimage.metrics import normalized_root_mse

scene, medium = scenes.lopsided("diffusion", n=pick(12, 24), pixels=pick(16, 64),
                                slices=pick(16, 64), scale=pick(3.0, 6.0))
single = render(scene, "shadowed", "numpy", medium=medium).image
with student_stages(**stages):
    multi = render(scene, "diffusion", "numpy", medium=medium).image
images, titles = [single, multi], ["shadowed (single)", "diffusion, your source"]
if not small():
    truth = render(scene.with_render(spp=64), "pathtrace", "warp-cpu", medium=medium).image
    images.append(truth)
    titles.append("pathtrace, 64 spp")
    for name, img in (("shadowed", single), ("diffusion", multi)):
        print(f"{name}: relative L2 against pathtrace {normalized_root_mse(truth, img):.3f}")
wb.panels("diffusion_render.png", images, titles, title="lopsided scene")

# %% [markdown]
# ## 4. Benchmark: yours, the reference, Warp
#
# The `diffusion` frame with your source in place, with the reference's, and on
# Warp, timed by the bench's harness (one warm-up call, then the median). The
# source is one vectorised expression: the solve dominates.

# %%
from lessons import benchmark

timings = benchmark.time_renders(scene, medium, "diffusion", stages, repeat=pick(1, 3),
                                 warp=not small())
what = f"the lopsided scene by diffusion, {scene.camera.width}^2 pixels"
print(benchmark.report(timings, what))
wb.figure("benchmark.png", benchmark.figure(timings, what))

# %% [markdown]
# ## 5. Check
#
# Your source on the slab (closed form, any thickness, no medium), its energy
# along rows of random extinction, against delta tracking's first collisions
# (the path tracer's free-flight sampler), and inside `diffusion`.

# %%
outcomes = wb.check()
