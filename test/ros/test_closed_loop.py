"""Closed loop over real DDS (issue 14 item 3): a plant that follows the governed command feeds the
stability_monitor, whose margin and acceleration limits drive the stability_supervisor.

The plant is the thesis's Conf_0 on flat ground (test_node's Q0) driving straight ahead: its
platform acceleration is the rate of the velocity it follows, its wheels spin at v / a4 (a4 the
wheel radius) and its IMU, level, measures the specific force (a, 0, g). A teleop commands a
5 m/s^2 step to 1 m/s at 50 Hz. Unsupervised (the plant follows the teleop) the physical rover
rears up: a h = 5 x 0.238 > g L / 2 (docs/departures.md), the front wheels lift and the rear
edge's margin reaches 0. Supervised (the plant follows the supervisor's output) margin_min/W stays
at or above level_alarm throughout, and the rover reaches 1 m/s later.

One monitor and one supervisor process serve both runs; the loop runs in lockstep (command ->
governed command -> plant sample -> the monitor's margin), so the plant's acceleration is exactly
the governed command's rate over the plant's step."""
from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from test_node import (
    JOINTS,
    Q0,
    WHEEL_FWD,
    G,
    imu_msg,
    joint_msg,
    stamp_of,
    terrain_msg,
)

from rover_stability.model.rover_parameters import load_params
from rover_stability.ros.node_process import NodeProcess

pytestmark = pytest.mark.ros
DT = 0.02
STEP_ACCEL = 5.0
V_MAX = 1.0
LEVEL_ALARM = 0.02
MONITOR_PARAMS = {"acceleration_envelope": True, "input_reliability": "reliable", "input_depth": 100,
                  "sync_policy": "stamp", "sync_timeout": 0.05, "joint_accel_time_constant": 0.0,
                  "level_alarm": LEVEL_ALARM}
SUPERVISOR_PARAMS = {"release_time": 0.3, "release_ramp": 0.0, "envelope_safety": 0.8, "margin_timeout": 0.3}


class Loop:
    def __init__(self, context: Any) -> None:
        import rclpy
        from geometry_msgs.msg import TwistStamped
        from rclpy.executors import SingleThreadedExecutor
        from sensor_msgs.msg import Imu, JointState

        from rover_stability.ros.qos import STATE_QOS, reliable_qos
        from rover_stability_msgs.msg import (
            StabilityMargin,
            SupervisorState,
            TerrainContact,
        )

        self.node = rclpy.create_node("closed_loop_plant", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        q = reliable_qos(100)
        self.pubs = {"joint_states": self.node.create_publisher(JointState, "/joint_states", q),
                     "imu": self.node.create_publisher(Imu, "/imu/data", q),
                     "terrain": self.node.create_publisher(TerrainContact, "/terrain", q),
                     "cmd": self.node.create_publisher(TwistStamped, "/cmd_vel_in", q)}
        self.governed: dict[int, float] = {}
        self.margins: dict[int, Any] = {}
        self.states: list[Any] = []
        self.subs = [
            self.node.create_subscription(TwistStamped, "/cmd_vel", self._on_governed, q),
            self.node.create_subscription(StabilityMargin, "/stability/margin",
                                          lambda m: self.margins.__setitem__(self._ns(m.header.stamp), m), q),
            self.node.create_subscription(SupervisorState, "/stability_supervisor/state", self.states.append,
                                          STATE_QOS),
        ]
        self.wheel_radius = float(load_params().a[3])
        self.v = 0.0
        self.wheel_angle = np.zeros(4)
        self.t_prev: float | None = None
        self.a = 0.0

    @staticmethod
    def _ns(stamp: Any) -> int:
        return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)

    def _on_governed(self, msg: Any) -> None:
        self.governed[self._ns(msg.header.stamp)] = float(msg.twist.linear.x)

    def spin_until(self, predicate: Any, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.002)
        return True

    def tick(self, v_teleop: float, supervised: bool) -> tuple[float, Any]:
        """One 50 Hz step; returns (the velocity the plant followed, the monitor's margin)."""
        from geometry_msgs.msg import TwistStamped

        t = self.node.get_clock().now().nanoseconds * 1e-9
        stamp = stamp_of(t)                       # the stamp every message of this step carries
        ns = self._ns(stamp)
        cmd = TwistStamped()
        cmd.header.stamp = stamp
        cmd.twist.linear.x = float(v_teleop)
        self.pubs["cmd"].publish(cmd)
        if supervised:
            self.spin_until(lambda: ns in self.governed, 0.3)
            v = self.governed.get(ns, self.v)
        else:
            v = v_teleop
        dt = DT if self.t_prev is None else t - self.t_prev
        a = (v - self.v) / dt
        self.v, self.t_prev, self.a = v, t, a
        omega = WHEEL_FWD * v / self.wheel_radius
        self.wheel_angle += omega * dt
        position = Q0.copy()
        position[8:12] = self.wheel_angle
        velocity = np.zeros(12)
        velocity[8:12] = omega
        self.pubs["terrain"].publish(terrain_msg(t))
        self.pubs["imu"].publish(imu_msg(t, f=(a, 0.0, G)))
        self.pubs["joint_states"].publish(joint_msg(t, position, velocity, JOINTS))
        self.spin_until(lambda: ns in self.margins, 0.5)     # lockstep: the monitor keeps up
        return v, self.margins.get(ns)

    def run(self, profile: Any, seconds: float, supervised: bool) -> list[tuple[float, float, Any, float]]:
        """Steps at 50 Hz (later when the processes lag: lockstep) with the command profile of
        the elapsed time; [(elapsed s, velocity followed, margin, plant acceleration)]."""
        out = []
        start = time.monotonic()
        k = 0
        while time.monotonic() - start < seconds:
            target = start + k * DT
            self.spin_until(lambda target=target: time.monotonic() >= target, 1.0)
            elapsed = time.monotonic() - start
            v, margin = self.tick(profile(elapsed), supervised)
            out.append((elapsed, v, margin, self.a))
            k = max(k + 1, int(elapsed / DT) + 1)
        return out


def step_profile(t: float) -> float:
    return min(V_MAX, STEP_ACCEL * t)


def test_closed_loop_conf0_step(tmp_path: Path, rclpy_context: Any) -> None:
    from rover_stability_msgs.msg import StabilityMargin as SM
    from rover_stability_msgs.msg import SupervisorState as SS

    params_file = tmp_path / "monitor.yaml"
    params_file.write_text(yaml.safe_dump({"stability_monitor": {"ros__parameters": MONITOR_PARAMS}}))
    monitor = NodeProcess(params_file, log_path=tmp_path / "monitor.log").start()
    supervisor = NodeProcess(None, SUPERVISOR_PARAMS, log_path=tmp_path / "supervisor.log",
                             module="rover_stability.ros.supervisor_node").start()
    loop = Loop(rclpy_context)
    try:
        def connected() -> bool:
            return (all(p.get_subscription_count() >= 1 for p in loop.pubs.values())
                    and all(s.get_publisher_count() >= 1 for s in loop.subs))
        assert loop.spin_until(connected, 60.0), f"endpoints\n{monitor.log_tail()}\n{supervisor.log_tail()}"

        # at rest until the monitor is OK and the supervisor passes
        rest = loop.run(lambda t: 0.0, 1.0, supervised=True)
        assert rest[-1][2] is not None and rest[-1][2].level == SM.OK, monitor.log_tail()
        assert loop.spin_until(lambda: bool(loop.states) and loop.states[-1].action == SS.PASS, 2.0)

        # unsupervised: the plant follows the teleop's 5 m/s^2 step and tips (rears up)
        free = loop.run(step_profile, 0.6, supervised=False)
        margins = [m for _, _, m, _ in free if m is not None]
        assert len(margins) >= 0.9 * len(free)
        worst = min(margins, key=lambda m: m.margin_min_per_weight)
        assert worst.margin_min_per_weight <= 1e-9 and worst.min_edge_name == "rear"
        assert worst.level == SM.ALARM
        t_free = next(t for t, v, _, _ in free if v >= V_MAX - 1e-9)

        # back to rest (braking at 1 m/s^2), until the supervisor passes again
        v0 = loop.v
        loop.run(lambda t: max(0.0, v0 - 1.0 * t), v0 / 1.0 + 0.2, supervised=False)
        loop.run(lambda t: 0.0, 0.5, supervised=True)
        assert loop.spin_until(lambda: loop.states[-1].action == SS.PASS, 3.0), loop.states[-1]

        # supervised: the same step through the supervisor
        n_states = len(loop.states)
        governed = loop.run(step_profile, 1.2, supervised=True)
        margins = [m for _, _, m, _ in governed if m is not None]
        assert len(margins) == len(governed)              # every step's margin (lockstep)
        lowest = min(m.margin_min_per_weight for m in margins)
        assert lowest >= LEVEL_ALARM, f"supervised margin_min/W fell to {lowest}"
        assert all(m.level != SM.ALARM for m in margins)
        t_gov = next(t for t, v, _, _ in governed if v >= V_MAX - 1e-9)
        assert t_gov > t_free + 0.05
        assert any(s.action == SS.LIMIT and s.limiting_edge == "rear" for s in loop.states[n_states:])
        accel = np.array([a for _, _, _, a in governed])      # the plant's, over its own steps
        assert accel.max() <= 0.8 * 4.0 * 1.02               # envelope_safety x ax_max (4.0 on Conf_0 flat)
        assert monitor.alive() and supervisor.alive()
    finally:
        loop.executor.shutdown()
        loop.node.destroy_node()
        supervisor.close()
        monitor.close()
    print(f"closed loop: unsupervised min margin/W {worst.margin_min_per_weight:.4f} m, 1 m/s at {t_free:.2f} s; "
          f"supervised min {lowest:.4f} m, 1 m/s at {t_gov:.2f} s, peak {accel.max():.2f} m/s^2")
