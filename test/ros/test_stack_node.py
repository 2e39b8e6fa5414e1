"""A live stability_monitor fed only /joint_states and /imu/data (no /terrain: the default
terrain_source auto uses the support plane) publishes the terrain-fed margins on flat and
inclined ground, says so in StabilityMargin.terrain_source, and draws /stability/markers."""
from __future__ import annotations

import math

import numpy as np
import pytest
from test_node import JOINTS, Q0, G, driver_for, imu_msg, joint_msg, monitors  # noqa: F401 (fixtures)

pytestmark = pytest.mark.ros




@pytest.mark.parametrize("pitch", [0.0, -0.2], ids=["flat", "incline"])
def test_live_node_without_terrain_publishes_the_terrain_fed_margins(monitors, driver_for,  # noqa: F811
                                                                   pitch: float) -> None:
    """Conf_0 at rest, on flat ground and on a 0.2 rad incline (front up: pitch -0.2): the IMU
    says so (orientation and the specific force of gravity in the tilted body), no /terrain is
    published. The margins equal RoverModel.evaluate with the terrain a terrain topic would give
    (every wheel on a plane of slope `pitch`: the legs are symmetric, so the plane is parallel to
    the platform), to 1e-6."""
    from rover_stability.model.rover_model import ModelInput, RoverModel
    from rover_stability.model.rover_parameters import load_params

    mon = monitors(params={"terrain_source": "auto"})
    d = driver_for(mon)
    mon.wait_for_log("active")
    d.spin_until(lambda: all(s.get_publisher_count() >= 1 for s in d.subs[:4])
                 and d.pubs["joint_states"].get_subscription_count() >= 1
                 and d.pubs["imu"].get_subscription_count() >= 1, 30.0, "the monitor's endpoints")
    d.spin_for(1.0)
    q = (0.0, math.sin(pitch / 2), 0.0, math.cos(pitch / 2))
    f = (-G * math.sin(pitch), 0.0, G * math.cos(pitch))      # R^T (0, 0, g) for R = Ry(pitch)
    n = 6
    for k in range(n):
        t = 1000.0 + 0.02 * k
        d.publish("joint_states", joint_msg(t))
        d.publish("imu", imu_msg(t, q=q, f=f))
        d.spin_for(0.015)
    d.spin_until(lambda: len(d.margins()) >= n, 20.0, f"{n} margins")
    z = np.zeros((1, 4))
    expected = RoverModel(load_params()).evaluate(ModelInput(
        Q0[None], np.zeros((1, 12)), np.zeros((1, 12)), z, np.full((1, 4), pitch), z, np.ones((1, 4), np.uint8),
        attitude=np.array([[0.0, pitch, 0.0]]), angular_velocity=np.zeros((1, 3)),
        angular_acceleration=np.zeros((1, 3)), linear_acceleration=np.zeros((1, 3))))
    margins = d.margins()
    assert margins[0].level == 3 and margins[0].reason.startswith("estimating")
    for m in margins[1:]:
        assert m.level == 0, m.reason
        assert m.terrain_source == "support_plane"
        np.testing.assert_allclose(m.margin, expected.margin[0], rtol=0, atol=1e-6)
        np.testing.assert_allclose(m.margin_per_weight, expected.margin_per_weight[0], rtol=0, atol=1e-6)
    nf = d.received["stability/normal_forces"]
    assert len(nf) == n - 1
    for msg in nf:
        np.testing.assert_allclose(msg.normal_force, expected.normal_force[0], rtol=0, atol=1e-6)
    # /stability/markers at 10 Hz: DELETEALL first, then the documented namespaces, in frame_id
    d.spin_until(lambda: any(len(a.markers) > 2 for a in d.received["stability/markers"]), 5.0, "markers")
    arr = next(a for a in reversed(d.received["stability/markers"]) if len(a.markers) > 2)
    assert arr.markers[0].action == 3 and all(m.header.frame_id == "base_stabilized" for m in arr.markers)
    assert {m.ns for m in arr.markers[1:]} == {"support_polygon", "contacts", "normal_forces", "centre_of_mass",
                                              "universal_force", "level"}
    arrows = {m.id: m for m in arr.markers if m.ns == "normal_forces"}
    for w in range(4):
        p0, p1 = arrows[w].points
        length = math.dist((p0.x, p0.y, p0.z), (p1.x, p1.y, p1.z))
        assert length == pytest.approx(0.01 * expected.normal_force[0, w], abs=1e-6)
    if pitch != 0.0:       # the incline changes the loads: the check is not the flat one again
        assert abs(expected.normal_force[0, 0] - expected.normal_force[0, 1]) > 0.5
    assert len(JOINTS) == 12
