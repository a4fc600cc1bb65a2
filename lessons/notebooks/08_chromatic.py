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
# # Lesson 8: Chromatic attenuation and surface shading
#
# Two of the seed's variants. **Chromatic attenuation**: the photograph of a real
# wax block beside renders with "volumetric scattering + chromatic attenuation",
# "bright blue reflective colour" and "direct attenuation only". Extinction stays
# achromatic, so the block's shape and shadows stay grey; the *indirect* light,
# scattered deep inside, is attenuated per channel, by the part of the extinction
# the albedo absorbs (chromatic absorption) or by a chosen transport colour.
# **Surface shading**: "surface shading on the leaves only", Blinn-Phong at sharp
# boundaries (strong density gradients), mixed by the gradient's strength with the
# volume light everywhere else.
#
# Your files: `indirect.py` and `surface.py`.

# %%
import numpy as np

from lessons import scenes
from lessons.lesson08_chromatic import blend_from, indirect_from
from lessons.plumbing import student_stages
from lessons.workbook import Workbook, pick
from volgi.render import render

wb = Workbook(8, globals().get("__file__"))
# until an exercise is written, the renderer's own stage runs in its place
stages = {"indirect_extinction": indirect_from(wb.functions["indirect_extinction"])} \
    if wb.written("indirect_extinction") else {}
blend = {"surface_shading": blend_from(wb.functions["surface_blend"])} \
    if wb.written("surface_blend") else {}
for name in ("indirect_extinction", "surface_blend"):
    if not wb.written(name):
        print(f"  {name}: not written yet; the renderer's own stage runs")
size = dict(pixels=pick(20, 112), slices=pick(20, 112), volume=pick(20, 64),
            light_buffer=pick(20, 112))

# %% [markdown]
# ## 1. The blue wax block
#
# One block, bright blue reflective colour, lit from behind. Left: direct light
# attenuated only (`shadowed`). Then `multiple` with your indirect extinction in
# both parametrisations: absorption follows the albedo (blue survives deepest, the
# block glows blue); a transport colour can tint the deep light independently of
# the surface colour.

# %%
scene, medium = scenes.builtin("wax_back", **size)
blue = (0.35, 0.6, 0.95)
scene, medium = scenes.with_medium(scene, medium, albedo=blue, indirect="absorption")
images = [render(scene, "shadowed", "numpy", medium=medium).image]
with student_stages(**stages):
    images.append(render(scene, "multiple", "numpy", medium=medium).image)
    tinted, _ = scenes.with_medium(scene, medium, indirect="transport",
                                   transport_colour=(0.9, 0.75, 0.5))
    images.append(render(tinted, "multiple", "numpy", medium=medium).image)
wb.panels("blue_wax.png", images, ["direct attenuation only", "chromatic absorption (yours)",
                                   "transport colour (0.9, 0.75, 0.5)"],
          title="wax block, bright blue reflective colour, lit from behind")

# %% [markdown]
# ## 2. The seed's wax scenes
#
# `wax_back` (chromatic absorption) and `wax_front` (transport colour) as the
# project ships them, with your function.

# %%
images = []
for name in ("wax_back", "wax_front"):
    s, m = scenes.builtin(name, **size)
    with student_stages(**stages):
        images.append(render(s, "multiple", "numpy", medium=m).image)
wb.panels("wax_scenes.png", images, ["wax_back: chromatic absorption", "wax_front: transport colour"])

# %% [markdown]
# ## 3. Surface shading on the leaves only
#
# Thin dense leaves in a faint haze. With surface shading 0 they are lit as volume
# only; at 1 your blend gives their surfaces Blinn-Phong light (a highlight where
# they face the light), while the haze, whose gradient is zero, keeps its volume
# light.

# %%
images, titles = [], []
for weight in (0.0, 0.5, 1.0):
    s, m = scenes.leaves(pixels=pick(24, 128), slices=pick(24, 128), n=pick(24, 64),
                         surface_shading=weight)
    with student_stages(**(blend if weight else {})):
        images.append(render(s, "shadowed", "numpy", medium=m).image)
    titles.append(f"surface shading {weight}")
wb.panels("leaves.png", images, titles, title="leaves, shadowed")

# %% [markdown]
# ## 4. Check
#
# Both parametrisations on random samples (white albedo and white transport
# colour attenuate nothing); the blend's limits (no gradient, weight 0, a strong
# gradient at weight 1) and its clamp; the wax and the leaves in the renderer.

# %%
outcomes = wb.check()
