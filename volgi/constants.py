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
