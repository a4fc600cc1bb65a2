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
# # Lesson 9: Path tracing and the speed/accuracy trade
#
# The seed's slicers approximate the *volume rendering equation*, in-scattering
# integral and all. A path tracer solves it without approximation, by Monte Carlo:
# follow random paths of light through the medium, score what they carry, average.
# Its pieces (`gpu_warp/pathtrace.py` in Warp): **delta tracking** finds where a
# path collides in a heterogeneous medium, exactly, using a majorant; **ratio
# tracking** estimates a transmittance without bias; **next-event estimation**
# connects every collision to the light (a directional light is a delta: a random
# direction never hits it). Monte Carlo answers are noisy, so they are checked by
# statistics: a z-test of the mean against a closed form, a chi-square test of a
# distribution, and the **white furnace** (a white medium in uniform light must
# return that light, however thick: any loss or gain of energy shows).
#
# Then the trade: the bench times every method and setting against ground truth;
# you read its Pareto front and pick the most accurate setting for a time budget.
#
# Your files: `tracking.py`, `furnace.py`, `budget.py`.

# %%
import json
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import lessons
from measure.metrics import pareto_front as reference_front
from lessons import scenes
from lessons.lesson09_path_tracing import TRACKING_PROFILES
from lessons.workbook import Workbook, pick
from volgi import closed_forms
from volgi.render import render

wb = Workbook(9, globals().get("__file__"))
missing = [f for f in ("delta_tracking", "ratio_tracking", "single_scatter_nee", "furnace_walk")
           if not wb.written(f)]
print("  the Monte Carlo cells run your functions;", "not written yet: " + ", ".join(missing)
      if missing else "all written")
rng = np.random.default_rng(7)
n = pick(20_000, 200_000)


def have(*names):
    """True when the student has written ``names`` and the trackers they use."""
    return wb.written("delta_tracking", *names)


# %% [markdown]
# ## 1. Delta tracking
#
# Collision distances of your delta tracking on the sinusoid `sigma_t = 2 + 1.5
# sin(5 t)` (majorant 3.5), against the exact density `sigma_t(t) exp(-tau(t))`.

# %%
sigma, tau_of, majorant, t_max = TRACKING_PROFILES["sinusoid sigma_t = 2 + 1.5 sin(5 t), majorant 3.5"]
t = np.linspace(0, t_max, 300)
fig, ax = plt.subplots(figsize=(6, 3.5))
ax.plot(t, sigma(t) * np.exp(-tau_of(t)), "k", label="sigma_t exp(-tau), exact")
if have("delta_tracking"):
    d = wb.functions["delta_tracking"](sigma, t_max, majorant, rng, n)
    ax.hist(d[np.isfinite(d)], bins=60, range=(0, t_max), density=False,
            weights=np.full(np.isfinite(d).sum(), 60 / t_max / n), alpha=0.6, label="yours")
    print(f"escaped: {np.mean(~np.isfinite(d)):.4f}, exp(-tau) = {np.exp(-tau_of(t_max)):.4f}")
ax.set_xlabel("distance t")
ax.set_ylabel("collision density")
ax.legend(fontsize=8)
wb.figure("delta_tracking.png", fig)

# %% [markdown]
# ## 2. Next-event estimation on the slab
#
# Your estimator of the slab's reflected single scattering against its closed form
# (lesson 2), for optical thicknesses from 0.05 to 10; error bars are two standard
# errors.

# %%
taus = np.geomspace(0.05, 10, 9)
w, p, mu0, mu = 0.8, 1 / (4 * np.pi), 0.866, 0.94
fig, ax = plt.subplots(figsize=(6, 3.5))
ax.semilogx(taus, [closed_forms.slab_reflected(w, 1.0, p, mu0, mu, t) for t in taus], "k",
            label="closed form")
if have("single_scatter_nee", "ratio_tracking"):
    est = [wb.functions["single_scatter_nee"](tau, w, p, mu0, mu, rng, n // 4,
                                              wb.functions["delta_tracking"],
                                              wb.functions["ratio_tracking"]) for tau in taus]
    ax.errorbar(taus, [e.mean() for e in est], yerr=[2 * e.std() / np.sqrt(e.size) for e in est],
                fmt="o", ms=4, label="yours, next-event estimation")
ax.set_xlabel("optical thickness tau")
ax.set_ylabel("reflected radiance / E")
ax.legend(fontsize=8)
wb.figure("nee_slab.png", fig)

# %% [markdown]
# ## 3. The white furnace
#
# Paths into a white (albedo 1) ball of optical diameter about 6 under ambient
# radiance 0.7: every estimate must average to 0.7.

# %%
if have("furnace_walk"):
    for albedo in (1.0, 0.9, 0.0):
        L = wb.functions["furnace_walk"](lambda x: np.full(x.shape[0], 3.0), 3.0, albedo, 0.7, rng,
                                         n // 10, wb.functions["delta_tracking"])
        print(f"albedo {albedo}: mean {L.mean():.5f} +- {L.std() / np.sqrt(L.size):.5f}")

# %% [markdown]
# ## 4. The real path tracer against the slicer
#
# The project's Warp path tracer (here on Warp's CPU device) renders the wax block
# with every order of scattering; `multiple` approximates the same picture in a
# fraction of the time.

# %%
scene, medium = scenes.builtin("wax_back", pixels=pick(16, 64), slices=pick(16, 96),
                               volume=pick(16, 48), light_buffer=pick(16, 96))
t0 = time.perf_counter()
truth = render(scene.with_render(spp=pick(4, 64)), "pathtrace", "warp-cpu", medium=medium).image
t_pt = time.perf_counter() - t0
t0 = time.perf_counter()
approx = render(scene, "multiple", "numpy", medium=medium).image
t_mu = time.perf_counter() - t0
wb.panels("pathtrace_vs_multiple.png", [truth, approx],
          [f"pathtrace, {pick(4, 64)} spp ({t_pt:.1f} s)", f"multiple ({t_mu:.2f} s)"],
          title="wax block")

# %% [markdown]
# ## 5. The trade, from the bench's results
#
# `bench/results/cpu_full` holds a full CPU run of the bench. For the cloud, every
# method and setting: time per frame against relative L2 error against the path
# tracer. Your Pareto front, and your choice for a budget of one second.

# %%
# the bench sits beside the course in the source tree; read its file, import none of it
path = Path(lessons.__file__).parents[1] / "bench" / "results" / "cpu_full" / "results.json"
pareto_front = wb.student("pareto_front", reference_front)
choose = wb.student("choose_setting", lambda t, e, b: None)
if path.is_file():
    rows = [r for r in json.loads(path.read_text())["rows"] if r["scene"] == "cloud"
            and r.get("status") == "ok" and r.get("role") in ("mode", "peer")]
    times = np.array([r["time_median"] for r in rows], float)
    errors = np.array([r.get("pt_rel_l2") or np.nan for r in rows], float)
    front = sorted(pareto_front(times, errors), key=lambda i: times[i])
    best = choose(times, errors, 1.0)
    fig, ax = plt.subplots(figsize=(6.5, 4))
    ax.scatter(times, errors, s=14, c="grey", label="runs")
    ax.step(times[front], errors[front], where="post", color="k", label="your Pareto front")
    if best is not None:
        r = rows[best]
        ax.scatter([times[best]], [errors[best]], s=90, facecolors="none", edgecolors="r",
                   label=f"1 s budget: {r['method']} / {r['backend']} {r.get('settings_str', '')}")
    ax.axvline(1.0, color="r", ls=":", lw=1)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("median time per frame [s]")
    ax.set_ylabel("relative L2 against pathtrace")
    ax.legend(fontsize=7)
    wb.figure("pareto_cloud.png", fig)
else:
    print(f"  {path} is not here (an installed copy without bench results): skipped")

# %% [markdown]
# ## 6. Check
#
# Delta tracking (escape fraction by z-test, distances by chi-square), ratio
# tracking (z-test), next-event estimation on the slab (z-test against the closed
# form), the white furnace (albedo 1 and 0), and the Pareto front and budget choice
# against brute force.

# %%
outcomes = wb.check()
