"""Scene statistics (groundwork for the error-budget planner, issue 14),
against the homogeneous slab's closed forms: a ray through the slab's two
faces at angle theta from the normal crosses optical thickness tau / cos(theta)
(to the float32 rounding of the stored extinction, 1e-6 relative)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from volgi.closed_forms import slab_scene
from volgi.scene_stats import optical_thickness, scene_stats


@pytest.mark.parametrize("tau, theta0, theta, albedo, g", [
    (1.0, 30.0, 20.0, 0.8, 0.0), (5.0, 0.0, 45.0, 0.99, 0.6), (0.1, 60.0, 0.0, 0.5, -0.3)])
def test_slab_statistics_match_the_closed_forms(tau, theta0, theta, albedo, g):
    scene, medium, mu0, mu, _ = slab_scene(tau=tau, theta0_deg=theta0, theta_deg=theta,
                                           albedo=albedo, g=g)
    st = scene_stats(scene, medium)
    # the median light ray crosses both faces; the view's rays all do
    assert st.tau_light[1] == pytest.approx(tau / mu0, rel=1e-6)
    assert st.tau_view[1] == pytest.approx(tau / mu, rel=1e-6)
    assert st.albedo == pytest.approx(albedo) and st.g == pytest.approx(g)
    assert st.tau_similar == pytest.approx((1 - albedo * g) * tau / mu0, rel=1e-6)
    assert st.tau_scatter == pytest.approx(albedo * (1 - g) * tau / mu0, rel=1e-6)
    assert st.coverage == 1.0


def test_rays_that_miss_have_no_thickness():
    scene, medium, *_ = slab_scene()
    o = np.array([[0.0, 10.0, 0.0], [0.0, 0.0, 0.0]])
    d = np.array([[0.0, 1.0, 0.0], [0.0, 1.0, 0.0]])
    tau = optical_thickness(medium, o, d)
    assert math.isnan(tau[0]) and tau[1] > 0
