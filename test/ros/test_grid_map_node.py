"""The stability_monitor node on an elevation map (terrain_source grid_map), as its own process over
real DDS: /joint_states, /imu/data, a grid_map_msgs/GridMap and nav_msgs/Odometry, no
TerrainContact. The inputs are a stretch of the thesis's incline (case07_test1) with its terrain
as a map following the rover (test/grid_map_helpers.py). The node's margins say terrain_source
"grid_map", equal evaluate's on a bag of the same messages (1e-9) and the /terrain bag's results
within the tolerance of test_grid_map_terrain.py; a hole under a wheel shows in /diagnostics.
"""
from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from grid_map_helpers import bag_messages, hints_contact, map_messages, windowed, write_map_bag
from test_node import Driver, Monitor, driver_for, monitors, stamp_of  # noqa: F401 (fixtures)

from rover_stability.model.margins import UNKNOWN
from rover_stability.model.rover_parameters import load_params
from rover_stability.pipeline.config import PipelineConfig
from rover_stability.pipeline.stability_pipeline import StabilityPipeline
from rover_stability.pipeline.stamps import seconds as ns_seconds

pytestmark = pytest.mark.ros

CASE, TEST = 7, 1
WINDOW = ((99.5, 100.5),)
#: The hole under RR from this many seconds into the window.
HOLE_S = 0.75
#: The tolerance of test_grid_map_terrain.py (normal layers): 10 a4 x 4 x 2^-24 x 4 rad.
MARGIN_TOL = 10 * 0.05 * 4 * 2.0 ** -24 * 4 + 1e-9


def rclpy_message(kind: str, ns: int, p: dict[str, Any]) -> Any:
    """An rclpy message of a pipeline message (the payloads of test/grid_map_helpers.py)."""
    from geometry_msgs.msg import Point, Pose, Quaternion, Vector3
    from grid_map_msgs.msg import GridMap
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Imu, JointState
    from std_msgs.msg import Float32MultiArray, MultiArrayDimension

    stamp = stamp_of(ns_seconds(ns))
    stamp.sec, stamp.nanosec = ns // 10**9, ns % 10**9           # exact

    def quat(q: Any) -> Any:
        return Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))

    def vec(v: Any) -> Any:
        return Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))

    if kind == "joint_states":
        msg: Any = JointState(name=list(p["names"]), position=[float(x) for x in p["position"]],
                              velocity=[float(x) for x in p["velocity"]])
    elif kind == "imu":
        msg = Imu(orientation=quat(p["orientation_xyzw"]), angular_velocity=vec(p["angular_velocity_body"]),
                  linear_acceleration=vec(p["linear_acceleration_body"]))
        msg.header.frame_id = "base_link"
    elif kind == "odometry":
        msg = Odometry(child_frame_id="base_link")
        msg.pose.pose = Pose(position=Point(x=float(p["position"][0]), y=float(p["position"][1]),
                                            z=float(p["position"][2])), orientation=quat(p["orientation_xyzw"]))
        msg.header.frame_id = p["frame_id"]
    else:
        msg = GridMap(layers=list(p["layers"]), basic_layers=["elevation"],
                      outer_start_index=p["outer_start_index"], inner_start_index=p["inner_start_index"])
        msg.header.frame_id = p["frame_id"]
        msg.info.resolution, msg.info.length_x, msg.info.length_y = p["resolution"], p["length_x"], p["length_y"]
        msg.info.pose = Pose(position=Point(x=float(p["position_xy"][0]), y=float(p["position_xy"][1])),
                             orientation=quat(p["orientation_xyzw"]))
        for a in p["data"]:
            arr = Float32MultiArray(data=np.asarray(a["data"], np.float32))
            arr.layout.dim = [MultiArrayDimension(label=a["labels"][0], size=a["sizes"][0],
                                                  stride=a["sizes"][0] * a["sizes"][1]),
                              MultiArrayDimension(label=a["labels"][1], size=a["sizes"][1], stride=a["sizes"][1])]
            msg.data.append(arr)
    msg.header.stamp = stamp
    return msg


def _drive(mon: Monitor, d: Driver, messages: list[tuple[str, int, dict[str, Any]]]) -> tuple[list[Any], Any]:
    """Publish the messages step by step; (the margins, the first diagnostics after the last cycle)."""
    from geometry_msgs.msg import Point  # noqa: F401 - rclpy message modules loaded before the loop
    from grid_map_msgs.msg import GridMap
    from nav_msgs.msg import Odometry
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
    d.pubs["grid_map"] = d.node.create_publisher(GridMap, mon.topic("elevation_map"), qos)
    d.pubs["odometry"] = d.node.create_publisher(Odometry, mon.topic("odom"), qos)
    d.pubs.pop("terrain")
    mon.wait_for_log("active")
    d.wait_connected()
    n = sum(k == "joint_states" for k, _, _ in messages)
    # per step: the joint state FIRST, so the stamp sync must hold it for the map and the odometry
    steps: dict[int, list[tuple[str, Any]]] = {}
    for kind, ns, p in messages:
        steps.setdefault(ns, []).append((kind, rclpy_message(kind, ns, p)))
    for ns in sorted(steps):
        for kind, msg in sorted(steps[ns], key=lambda km: km[0] != "joint_states"):
            d.publish(kind, msg)
        d.spin_for(0.01)
    d.spin_until(lambda: len(d.margins()) >= n, 30.0, f"{n} margins")
    # the first diagnostics published after the last cycle (before the probe's UNKNOWN cycle)
    seen = len(d.received["diagnostics"])
    d.spin_until(lambda: len(d.received["diagnostics"]) > seen, 5.0, "diagnostics after the last cycle")
    diagnostics = d.received["diagnostics"][seen]
    d.flush()
    return d.margins(), diagnostics


def test_node_on_an_elevation_map_equals_evaluate_and_the_terrain_topic(
        monitors: Callable[..., Monitor], driver_for: Callable[[Monitor], Driver],  # noqa: F811
        tmp_path: Path) -> None:
    """One node: the incline's stretch, then (from HOLE_S on) a hole under the RR wheel."""
    from rover_stability.bag.typestore import typestore
    from rover_stability.tools.evaluate import run_bag

    bag_msgs = windowed(bag_messages(CASE, TEST), WINDOW)
    t0 = min(ns for _, ns, _ in bag_msgs)
    hole_from = t0 + round(HOLE_S * 1e9)
    messages = [m for m in map_messages(bag_msgs, CASE, TEST, res=0.04, hole=1, hole_from_ns=hole_from)
                if m[0] != "terrain"]
    mon = monitors(params={"terrain_source": "grid_map", "sync_timeout": 1.0})
    d = driver_for(mon)
    margins, diagnostics = _drive(mon, d, messages)
    n = sum(k == "joint_states" for k, _, _ in messages)
    assert len(margins) == n
    known = [m for m in margins if m.level != UNKNOWN]
    assert len(known) == n - 1 and all(m.terrain_source == "grid_map" for m in known)

    # evaluate on a bag of the same messages
    bag = tmp_path / "map_bag"
    write_map_bag(bag, messages, typestore())
    ev = run_bag(bag, overrides={"terrain_source": "grid_map", "joint_accel_time_constant": 0.0})
    got = {m.header.stamp.sec * 10**9 + m.header.stamp.nanosec: m for m in margins}
    assert len(ev.cycles) == n
    for c in ev.cycles:
        m = got[c.stamp_ns]
        assert (m.level, m.reason, m.terrain_source) == (c.level, c.reason, c.terrain_source)
        if c.output is not None:
            np.testing.assert_allclose(m.margin, c.output.margin[0], rtol=0, atol=1e-9)
            assert m.margin_min == pytest.approx(float(c.output.margin_min[0]), abs=1e-9)
        assert c.terrain_notes == (() if c.stamp_ns < hole_from or c.output is None else
                                   ("grid map has no elevation (NaN) under wheel RR: support plane used",))

    # before the hole: the /terrain bag's results (the same joint states and IMU with TerrainContact)
    topic = StabilityPipeline(load_params(), PipelineConfig(terrain_source="topic", joint_accel_time_constant=0.0)
                              ).run_messages(hints_contact(bag_msgs))
    compared = 0
    for e in topic:
        if e.stamp_ns >= hole_from:
            continue
        m = got[e.stamp_ns]
        assert m.level == e.level
        if e.output is not None:
            weight = float(e.output.margin_min[0] / e.output.margin_min_per_weight[0])       # N
            np.testing.assert_allclose(m.margin, e.output.margin[0], rtol=0, atol=MARGIN_TOL * weight)
            compared += 1
    assert compared >= 10

    # the hole in /diagnostics (its latest cycle is one over the hole)
    values = {kv.key: kv.value for s in diagnostics.status for kv in s.values}
    assert values["terrain source"] == "grid_map"
    assert values["terrain fallback"] == "grid map has no elevation (NaN) under wheel RR: support plane used"
    assert int(values["grid_map received"]) == n and int(values["odometry received"]) == n
