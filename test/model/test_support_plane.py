"""The support plane (terrain_source support_plane): terrain from the joints and the IMU attitude.

Model level: on the thesis's planar scenarios with all four wheels down (GG1 flat: cases 1-4;
GG9 incline: case 7) the support plane's terrain gives the terrain topic's normal forces and
margins to 1e-6; the fixed point holds (the contacts computed with the plane's slope lie on that
plane) on random non-symmetric joint sets and attitudes.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from model_helpers import params, scenario

from rover_stability.model import support_plane as sp
from rover_stability.model.rover_model import RoverModel


@pytest.mark.parametrize("case,test", [(1, 1), (2, 2), (3, 3), (4, 3), (7, 1), (7, 2), (7, 3)])
def test_planar_scenarios_equal_the_terrain_topic(case, test):
    s = scenario(case, test, 1.0)
    inp = s.model_input()
    assert inp.attitude is not None                        # the scenario's IMU attitude
    model = RoverModel(params(), backend="numpy")
    ref = model.evaluate(inp)
    plane = sp.support_plane_terrain(params(), inp.joint_position, inp.attitude)
    mine = model.evaluate(dataclasses.replace(
        inp, ground_height=plane.ground_height, slope_longitudinal=plane.slope_longitudinal,
        slope_lateral=plane.slope_lateral, contact_hint=plane.contact_hint))
    np.testing.assert_allclose(plane.slope_longitudinal, inp.slope_longitudinal, rtol=0, atol=1e-9)
    np.testing.assert_allclose(plane.slope_lateral, inp.slope_lateral, rtol=0, atol=1e-9)
    np.testing.assert_allclose(mine.normal_force, ref.normal_force, rtol=0, atol=1e-6)
    np.testing.assert_allclose(mine.margin, ref.margin, rtol=0, atol=1e-6)
    np.testing.assert_allclose(mine.margin_per_weight, ref.margin_per_weight, rtol=0, atol=1e-6)
    assert np.all(plane.residual < 1e-12)
    if case == 7:                                          # GG9: the 20.7 deg incline, not flat
        assert np.allclose(plane.slope_longitudinal, -math.radians(20.70808185), atol=1e-9)


def test_fixed_point_on_random_states():
    """Random non-symmetric joints and attitudes: the returned slope reproduces itself (the
    contacts at that slope have that plane), the heights are the contacts' plane heights."""
    rng = np.random.default_rng(1313)
    n = 200
    q = np.zeros((n, 12))
    q[:, 0:4] = rng.uniform(-0.4, 0.4, (n, 4))
    q[:, 4:8] = np.array([1, -1, -1, 1]) * math.pi / 4 + rng.uniform(-0.4, 0.4, (n, 4))
    att = np.column_stack([rng.uniform(-0.4, 0.4, n), rng.uniform(-0.4, 0.4, n), rng.uniform(-3, 3, n)])
    plane = sp.support_plane_terrain(params(), q, att)
    assert plane.iterations.max() < 20
    pts = sp.contact_points(params(), q, att, plane.slope_longitudinal)
    np.testing.assert_allclose(pts, plane.contact_points, rtol=0, atol=1e-12)
    _, normal = sp.fit_plane(pts)
    long, lat = sp.plane_angles(normal)
    np.testing.assert_allclose(long, plane.slope_longitudinal[:, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(lat, plane.slope_lateral[:, 0], rtol=0, atol=1e-12)
    # the normal of TerrainContact's convention, Rx(lat) Ry(long) z, is the plane's normal
    n_msg = np.column_stack([np.sin(long), -np.sin(lat) * np.cos(long), np.cos(lat) * np.cos(long)])
    np.testing.assert_allclose(n_msg, normal, rtol=0, atol=1e-12)
    assert np.all(plane.contact_hint == 1)
    # yaw does not matter (the heading frame)
    att2 = att.copy()
    att2[:, 2] = 0.0
    np.testing.assert_allclose(sp.support_plane_terrain(params(), q, att2).slope_longitudinal,
                               plane.slope_longitudinal, rtol=0, atol=1e-14)


def test_plane_fit_by_hand():
    pts = np.array([[[0.3, 0.2, 0.1], [-0.3, 0.2, 0.0], [0.3, -0.2, 0.1], [-0.3, -0.2, 0.0]]])
    coef, normal = sp.fit_plane(pts)
    np.testing.assert_allclose(coef[0], [0.05, 1.0 / 6.0, 0.0], atol=1e-15)
    long, lat = sp.plane_angles(normal)
    assert long[0] == pytest.approx(-math.atan(1.0 / 6.0), abs=1e-15)   # rising to the front: negative
    assert lat[0] == pytest.approx(0.0, abs=1e-15)
    with pytest.raises(sp.SupportPlaneError, match="do not span a plane"):
        sp.fit_plane(np.array([[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 1.0], [3.0, 0.0, 0.0]]]))
