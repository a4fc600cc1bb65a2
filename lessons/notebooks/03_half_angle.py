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
# # Lesson 3: The half vector and the slice planes
#
# The seed's *shadow maps for volume rendering* update an image buffer and a
# shadow buffer slice by slice, and "need proxy geometry that can be rendered from
# two different views". *Half-angle slicing* (Kniss et al.) picks that geometry:
# slices perpendicular to the vector `h` halfway between the view direction `d_v`
# and the light's direction of travel `w_l`. Both the eye ray and the light ray
# then cross every slice at the same angle, half the angle between them, so one
# path length serves both passes.
#
# Two things follow. The light must meet the slices first to last (it is
# propagated slice by slice), so `h` points along the light (`dot(h, w_l) > 0`).
# And the eye's order follows: with the light behind the viewer it meets them
# front to back (under); with the light facing the viewer, halfway between `d_v`
# and `w_l` would be sideways, so `h` is taken halfway between the *inverted*
# view and the light, and the eye goes back to front (over).
#
# Your files: `calc_vectors.py` (the half vector and the order), `slice_planes.py`
# (where the slices go, and the eye's path `ds` between two of them).

# %%
import numpy as np

import volgi.frame as frame
from lessons import scenes
from lessons.figures import half_angle_geometry
from lessons.lesson03_half_angle import planes_from, slice_vectors_from
from lessons.plumbing import student_stages
from lessons.workbook import Workbook, pick
from volgi.render import render

wb = Workbook(3, globals().get("__file__"))
reference_vectors = frame.calc_vectors        # bound now: the renderer's stage is swapped below
calc_vectors = wb.student("calc_vectors", lambda d, w: (lambda v: (v.h, v.front_to_back))(
    reference_vectors(d, w)))
slice_planes = wb.student("slice_planes", frame.slice_planes)

# %% [markdown]
# ## 1. The geometry, drawn from your vectors
#
# Below, the box of a volume, the eye and its view direction (blue), the light's
# travel (gold), your half vector (red) and five of your slices, coloured from the
# first the light meets (yellow) to the last (purple). Left: the light behind the
# viewer. Right: facing it. In both, the light meets yellow first; the eye meets
# yellow first on the left and purple first on the right.

# %%
path = half_angle_geometry(
    wb.out / "half_angle_geometry.png",
    [("light behind the viewer", (0.0, 0.4, 3.2), (0.7, -0.2, -1.0)),
     ("light facing the viewer", (0.0, 0.4, 3.2), (0.7, -0.2, 1.0))],
    calc_vectors, slice_planes, size=pick((700, 340), (1300, 620)))
wb.show(path)

# %% [markdown]
# ## 2. The extremes
#
# The light exactly behind the viewer, exactly facing it, and at 90 degrees: at
# 90 degrees the two formulas meet, and the convention is front to back. A hair
# either side, the order flips but `h` must not jump.

# %%
for name, d_v, w_l in [("parallel", (0, 0, -1), (0, 0, -1)), ("antiparallel", (0, 0, -1), (0, 0, 1)),
                       ("90 degrees", (0, 0, -1), (1, 0, 0)),
                       ("90 + 1e-6", (0, 0, -1), (1, 0, 1e-6)), ("90 - 1e-6", (0, 0, -1), (1, 0, -1e-6))]:
    h, front = calc_vectors(np.array(d_v, float), np.array(w_l, float))
    print(f"{name:13s} h = {np.round(np.asarray(h, float), 7)}  front_to_back = {front}")

# %% [markdown]
# ## 3. Sliced transmittance is exact for any slice count
#
# A slab that *is* the box, seen and lit at the same angle on either side of its
# normal, has that normal for its half vector. Every slice then lies wholly inside
# the slab, and `N` slices, each `tau / N` thick along the normal and crossed at a
# slant (`ds = dh / |dot(h, d_v)|`), give the eye exactly `exp(-tau / mu)`. With
# albedo 0 and a white background, the rendered pixel *is* that transmittance.
# Your `calc_vectors` and `slice_planes` run inside the slicer here.

# %%
rows = []
for n in (1, 2, 7, 64, pick(64, 300)):
    for facing in (False, True):
        scene, medium, expected = scenes.mirrored_slab(n, facing=facing)
        with student_stages(calc_vectors=slice_vectors_from(calc_vectors),
                            slice_planes=planes_from(slice_planes)):
            value = float(render(scene, "shadowed", "numpy", medium=medium).image.mean())
        rows.append((n, "over" if facing else "under", value, expected))
for n, op, value, expected in rows:
    print(f"{n:4d} slices, {op:5s}: T = {value:.7f}, closed form {expected:.7f}, "
          f"relative error {abs(value / expected - 1):.1e}")
if wb.written("slice_ds"):
    # the same identity from your path per slice: N slices of ds each cross tau / mu
    scene, medium, expected = scenes.mirrored_slab(7)
    v = frame.slice_vectors(scene)
    s, dh = slice_planes(v.h, medium.box_min, medium.box_max, 7)
    d_v = -np.asarray(scene.camera.position) / np.linalg.norm(scene.camera.position)
    tau_eye = 7 * float(medium.sigma_t.max()) * wb.functions["slice_ds"](v.h, d_v, dh)
    print(f"7 slices of your ds: exp(-N sigma_t ds) = {np.exp(-tau_eye):.7f}, closed form "
          f"{expected:.7f}")

# %% [markdown]
# ## 4. Check
#
# The half vector and order on 207 pairs (parallel, antiparallel, 90 degrees and a
# hair either side, unnormalised inputs), slice placement on random boxes, `ds`
# for slant crossings either way, and the sliced transmittance above.

# %%
outcomes = wb.check()
