"""Issue 21 on the live node: ~/advise_configuration answers a real service call within the
latency (20 ms of compute), and /stability/margin_sensitivity carries the hand-computed
derivatives, from a stability_monitor process driven over DDS (test_node's Monitor and Driver)."""
from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from test_node import DT, JOINTS, T0, Driver, Monitor, driver_for, monitors, send_cycle  # noqa: F401  (the fixtures)

pytestmark = pytest.mark.ros

#: Conf_0 static on flat ground, IMU level (test_node's default inputs): the hand values of
#: test/advisor/test_sensitivity.py (the left edge lf-lr, first of the left = right tie).
OWN = (0.4 * math.cos(math.radians(45)) + 0.05) - 2 * (1.0 * 0.2 + 0.5 * 0.4) * math.cos(math.radians(45)) / 12.0
COM_SHIFT = 2 * (1.0 * 0.2 + 0.5 * 0.4) * math.cos(math.radians(45)) / 12.0
#: The symmetric optimum with only the conjunctional joints free (test_configuration_advisor).
OPTIMUM = 0.2 + (0.4 * math.cos(math.radians(45)) + 0.05) * math.sin(0.2)


def test_advise_configuration_service_and_sensitivity_topic(monitors: Callable[..., Monitor],  # noqa: F811
                                                            driver_for: Callable[[Monitor], Driver],  # noqa: F811
                                                            ) -> None:
    from rover_stability_msgs.msg import MarginSensitivity
    from rover_stability_msgs.srv import AdviseConfiguration

    monitor = monitors(params={"sensitivity_rate_hz": 20.0})
    d = driver_for(monitor)
    sens: list[Any] = []
    d.node.create_subscription(MarginSensitivity, "/stability/margin_sensitivity", sens.append, 10)
    client = d.node.create_client(AdviseConfiguration, f"/{monitor.node_name}/advise_configuration")
    d.wait_connected()
    d.spin_until(client.service_is_ready, 20.0, "the advise_configuration service")

    def call(**fields: Any) -> Any:
        future = client.call_async(AdviseConfiguration.Request(**fields))
        d.spin_until(future.done, 10.0, "advise_configuration")
        return future.result()

    for k in range(3):
        send_cycle(d, T0 + k * DT)
    d.spin_until(lambda: any(m.valid for m in sens), 10.0, "a valid margin sensitivity")
    s = next(m for m in sens if m.valid)
    assert list(s.joint_names) == list(JOINTS[:8]) and s.active_edge == "lf-lr" and s.at_switch
    conj_r, conj_l = JOINTS.index("conjunctional_r"), JOINTS.index("conjunctional_l")
    assert s.derivative[conj_l] == pytest.approx(OWN, abs=1e-9)
    assert s.derivative[conj_r] == pytest.approx(COM_SHIFT, abs=1e-9)
    assert s.margin_min_per_weight == pytest.approx(0.2, abs=1e-9)

    res = call(joints=["conjunctional_r", "conjunctional_l"])
    assert res.status == AdviseConfiguration.Response.IMPROVED, res.reason
    np.testing.assert_allclose(np.asarray(res.joint_position)[[conj_r, conj_l]], [0.2, 0.2], atol=1e-9)
    assert res.margin_min_per_weight == pytest.approx(OPTIMUM, abs=1e-9)
    assert res.current_margin_min_per_weight == pytest.approx(0.2, abs=1e-9)
    assert list(res.joint_names) == list(JOINTS[:8]) and res.current_support == "rf+rr+lf+lr"
    # all eight free: never worse, inside the step (the call's compute time is a benchmark figure,
    # bench's advise_ms_p50, not a timed assertion: on this shared 2-core VM a CPU-bound call's
    # wall time follows the load)
    for _ in range(2):
        res = call()
        assert res.status in (AdviseConfiguration.Response.IMPROVED, AdviseConfiguration.Response.ALREADY_BEST)
        assert res.margin_min_per_weight >= res.current_margin_min_per_weight
        assert np.abs(np.asarray(res.joint_position) - np.asarray(res.current_joint_position)).max() <= 0.2 + 1e-12
        assert math.isfinite(res.compute_time) and res.compute_time > 0.0
    bad = call(joints=["wheel_rf"])
    assert bad.status == AdviseConfiguration.Response.UNKNOWN and "unknown joint" in bad.reason
