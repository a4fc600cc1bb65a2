"""Constants of the lighting model that both backends must agree on."""
from __future__ import annotations

import math

#: phase value of the indirect (isotropically re-scattered) light: keeps it in radiance units
P_INDIRECT = 1.0 / (4.0 * math.pi)
#: Blinn-Phong exponent and specular weight of the surface shading on the leaves
SHININESS = 32.0
SPECULAR = 0.3
#: the golden angle, pi (3 - sqrt 5): tap spirals and per-slice pattern rotation
GOLDEN_ANGLE = math.pi * (3.0 - math.sqrt(5.0))
#: a midpoint march over a chord of ``length`` takes ``ceil(length / step -
#: STEP_SLACK)`` steps: a chord that is a whole number of steps (cell-centred
#: points and voxel-sized steps make them often) rounds to 1.0000001 steps in
#: float32 and 1.0 in float64, and one extra step moved the diffusion source
#: by 100% at density 1000 (tests/test_properties.py found it)
STEP_SLACK = 1e-3
#: the fewest cells the 3-D methods' grids give an axis the medium resolves
#: (fewer where it has fewer voxels there): a slab 0.4 thick in a 3-wide box got
#: 2 diffusion cells (3 photon cells) across at 16 along its long sides, the
#: multiply scattered light falls e-fold and more within a cell there, and the
#: exit cell's mean made the light through the slab 2x (1.65x) too bright
#: (held-out slab lit from behind: diffusion 0.99 -> 0.15, photon_grid 0.68 -> 0.21)
MIN_AXIS_CELLS = 8
