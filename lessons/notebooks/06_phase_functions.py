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
# # Lesson 6: Phase functions
#
# For surfaces the BRDF says how light arriving from one direction leaves in
# another; for volumes the seed gives the *phase function* `p(x, w', w)`: how
# light travelling along `w'` is scattered into `w`. Its argument here is the
# scattering cosine `mu = dot(w_l, -d_v)`, so `g > 0` scatters forward and a
# forward medium glows when lit from behind. The seed's figures show the same wax
# block with Henyey-Greenstein lit from behind, from the front and 45 degrees from
# above, and with HG + Mie.
#
# Three things go wrong in practice, and the checks look for each: HG's
# denominator cancels in float32 as `|g| -> 1` (a GPU has no float64); a phase
# function normalised to `4 pi` instead of 1; a lobe mirrored by a sign. Then the
# path tracer of lesson 9 needs to *sample* directions with density `p`.
#
# Your files: `hg.py`, `mie.py`, `mixture.py`, `sampling.py`.

# %%
import matplotlib.pyplot as plt
import numpy as np

import cpu_reference.phase as phase
from lessons import scenes
from lessons.lesson06_phase_functions import G_EXTREME, equal_probability_bins, phase_with
from lessons.plumbing import student_stages
from lessons.workbook import Workbook, pick
from volgi.camera import camera_frame
from volgi.render import render
from volgi.scene import PhaseSpec

wb = Workbook(6, globals().get("__file__"))
hg = wb.student("hg", phase.hg_eval)
mie_hazy = wb.student("mie_hazy", phase.mie_hazy_eval)
mie_murky = wb.student("mie_murky", phase.mie_murky_eval)
mix = wb.functions["mix"] if wb.written("mix") else None
sample_hg = wb.student("sample_hg", phase.hg_sample_mu)

# %% [markdown]
# ## 1. Float32 at g = 0.9999
#
# The exact forward peak is `(1 + g) / (4 pi (1 - g)^2)`, about 1.6e7 at g = 0.9999.

# %%
mu32 = np.array([1.0, 0.9999, 0.99], np.float32)
with np.errstate(divide="ignore"):                       # the naive form's inf is the point
    naive = (1 - G_EXTREME ** 2) / (4 * np.pi * (1 + G_EXTREME ** 2 - 2 * G_EXTREME * mu32) ** 1.5)
print("mu:                   ", mu32)
print("naive float32:        ", naive)
print("yours, float32:       ", hg(mu32, G_EXTREME))
print("reference in float64: ", phase.hg_eval(mu32.astype(np.float64), G_EXTREME))

# %% [markdown]
# ## 2. The lobes
#
# Each curve integrates to 1 over the sphere; the radius is `log10(4 pi p)`, so the
# unit circle is isotropic scattering. Forward is to the right (`mu = 1`).

# %%
theta = np.linspace(0, 2 * np.pi, 721)
mu = np.cos(theta)
lobes = {"HG g = 0.8": hg(mu, 0.8), "HG g = -0.5": hg(mu, -0.5), "Mie hazy": mie_hazy(mu),
         "Mie murky": mie_murky(mu),
         "0.5 HG 0.8 + 0.5 murky": mix(mu, 0.5, lambda m: hg(m, 0.8), mie_murky) if mix else
         phase.phase_eval(PhaseSpec("mix", weight=0.5, a=PhaseSpec("hg", g=0.8),
                                    b=PhaseSpec("mie_murky")), mu)}
fig = plt.figure(figsize=(5.5, 5))
ax = fig.add_subplot(projection="polar")
for label, p in lobes.items():
    ax.plot(theta, np.log10(4 * np.pi * np.asarray(p)) + 2, label=label)
ax.set_rticks([1, 2, 3])
ax.set_yticklabels(["0.1", "1", "10"])
ax.legend(fontsize=7, loc="lower left")
ax.set_title("4 pi p(mu), log scale", fontsize=9)
wb.figure("phase_functions.png", fig)

# %% [markdown]
# ## 3. Sampling, against the evaluation
#
# 200 000 samples of your `sample_hg` for g = 0.8, in bins that each hold 1/40 of
# the *evaluated* probability: a right sampler fills them evenly.

# %%
rng = np.random.default_rng(1)
samples = sample_hg(0.8, rng.random(pick(20_000, 200_000)))
edges = equal_probability_bins(lambda m: phase.hg_eval(m, 0.8), 40)
counts, _ = np.histogram(samples, bins=edges)
fig, ax = plt.subplots(figsize=(6, 3))
ax.bar(np.arange(40), counts / (samples.size / 40), color="tab:blue")
ax.axhline(1, color="k", lw=1)
ax.set_xlabel("bin (equal probability under the evaluation)")
ax.set_ylabel("samples / expected")
wb.figure("sampling_hg.png", fig)

# %% [markdown]
# ## 4. The wax block, lit from behind, from the front, 45 degrees from above
#
# `multiple` on the seed's wax block with HG g = 0.8, your `hg` in the renderer,
# then HG + Mie (your `mix`) lit from behind.

# %%
scene, medium = scenes.builtin("wax_back", pixels=pick(20, 96), slices=pick(20, 96),
                               volume=pick(20, 64), light_buffer=pick(20, 96))
scene, medium = scenes.with_medium(scene, medium, phase=PhaseSpec("hg", g=0.8))
d_v = camera_frame(scene.camera).forward
setups = [("HG, lit from behind", -d_v + np.array([0.25, -0.35, 0.0])),
          ("HG, lit from the front", d_v + np.array([-0.2, -0.4, 0.0])),
          ("HG, lit 45 degrees from above", np.array([1.0, -1.0, 0.0]))]
images, titles = [], []
stages = {"phase_eval_directions": phase_with(hg, mie_hazy, mie_murky, mix)}
for title, direction in setups:
    with student_stages(**stages):
        images.append(render(scenes.with_light(scene, direction), "multiple", "numpy",
                             medium=medium).image)
    titles.append(title)
mixed, _ = scenes.with_medium(scene, medium, phase=PhaseSpec(
    "mix", weight=0.5, a=PhaseSpec("hg", g=0.8), b=PhaseSpec("mie_murky")))
with student_stages(**stages):
    images.append(render(scenes.with_light(mixed, setups[0][1]), "multiple", "numpy",
                         medium=medium).image)
titles.append("HG + Mie murky, from behind")
wb.panels("wax_phase_functions.png", images, titles, title="wax block, multiple scattering")

# %% [markdown]
# ## 5. Benchmark: yours, the reference, Warp
#
# The same frame rendered with your functions in place, with the reference's, and
# on Warp (its CPU device here, CUDA where there is one), timed by the bench's
# harness: one warm-up call (Warp compiles its kernels then; its time is shown
# apart), then the median of the timed calls. the phase function is evaluated once per eye sample and slice: cheap beside the light pass, so yours and the reference's should be close.
# (With `VOLGI_LESSON_SMALL=1` Warp is left out: compiling takes longer than the
# tiny render.)

# %%
from lessons import benchmark
from lessons.workbook import small

bench_scene = scenes.with_light(scene, setups[0][1])
timings = benchmark.time_renders(bench_scene, medium, "multiple", stages,
                                 repeat=pick(1, 5), warp=not small())
what = (f"the wax in `multiple`, lit from behind, with your HG, {bench_scene.camera.width}^2 pixels, "
        f"{bench_scene.render.slices} slices")
print(benchmark.report(timings, what))
wb.figure("benchmark.png", benchmark.figure(timings, what))

# %% [markdown]
# ## 6. Check
#
# HG in float64 and float32 (on an array that refuses float64), its integral and
# mean cosine, the extremes at g = +-0.9999; Mie hazy and murky against their
# closed-form moments; mixtures; sampling by chi-square against the evaluation;
# your HG in the renderer.

# %%
outcomes = wb.check()
