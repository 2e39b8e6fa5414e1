"""The ``stability_monitor`` node as its own process (console script .venv/bin/stability_monitor),
driven over real DDS by rclpy publishers in this test, on the test's own ROS domain.

Each node gets a unique node name and topic prefix (remapped on its command line), because
another test session may share the domain. Expected values come from RoverModel.evaluate on
ModelInputs built here by hand (the accelerations of known velocity ramps, the IMU's known
orientation and specific force), not from the node's pipeline.
"""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from conftest import unique_name

pytestmark = pytest.mark.ros

BIN = Path(sys.executable).parent / "stability_monitor"
REPO = Path(__file__).resolve().parents[2]
G = 3.63
Q0 = np.zeros(12)
Q0[4:8] = [math.pi / 4, -math.pi / 4, -math.pi / 4, math.pi / 4]
WHEEL_FWD = np.array([-1.0, -1.0, 1.0, 1.0])
JOINTS = ("differential_r", "differential_l", "conjunctional_r", "conjunctional_l", "shoulder_rf",
          "shoulder_rr", "shoulder_lf", "shoulder_lr", "wheel_rf", "wheel_rr", "wheel_lf", "wheel_lr")
T0 = 1000.0
DT = 0.02
#: Stamps (s) of the handshake probes, long before any test input.
PROBE_T0 = 100.0

#: Parameters of the test nodes: replay-style (reliable inputs, stamp sync), raw differences.
TEST_PARAMS: dict[str, Any] = {
    "input_reliability": "reliable", "input_depth": 1000, "output_depth": 1000,
    "sync_policy": "stamp", "sync_timeout": 0.1, "joint_accel_time_constant": 0.0,
    "warning_throttle": 0.5, "diagnostics_period": 0.5,
}
INPUTS = ("joint_states", "imu/data", "terrain", "elevation_map", "odom")
OUTPUTS = ("stability/normal_forces", "stability/universal_moment", "stability/critical_moments",
           "stability/margin", "stability/joint_torques", "stability/criteria", "diagnostics",
           "stability/markers")


# --- the node process -------------------------------------------------------------------------------
class Monitor:
    """One stability_monitor process with a unique node name and topic prefix."""

    def __init__(self, tmp_path: Path, env: dict[str, str], params: dict[str, Any] | None = None,
                 params_file: Path | None = None, node_name: str | None = None) -> None:
        tag = unique_name("rsm")
        self.prefix = f"/{tag}"
        self.node_name = node_name or f"{tag}_monitor"
        if params_file is None:
            params_file = tmp_path / f"params_{tag}.yaml"
            params_file.write_text(yaml.safe_dump({"/**": {"ros__parameters": {**TEST_PARAMS, **(params or {})}}}))
        self.log_path = tmp_path / f"monitor_{tag}.log"
        remaps = [f"-r /{t}:={self.topic(t)}" for t in INPUTS + OUTPUTS]
        cmd = [str(BIN), "--ros-args", "--params-file", str(params_file), "-r", f"__node:={self.node_name}"]
        for r in remaps:
            cmd += r.split(" ", 1)
        self._log = self.log_path.open("w")
        self.process = subprocess.Popen(cmd, env=env, stdin=subprocess.DEVNULL, stdout=self._log,
                                        stderr=subprocess.STDOUT, text=True)

    def topic(self, name: str) -> str:
        return f"{self.prefix}/{name}"

    def log(self) -> str:
        return self.log_path.read_text()

    def wait_for_log(self, text: str, timeout: float = 20.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in self.log():
                return
            if self.process.poll() is not None:
                pytest.fail(f"stability_monitor exited {self.process.returncode}:\n{self.log()}")
            time.sleep(0.02)
        pytest.fail(f"stability_monitor did not log {text!r} within {timeout} s:\n{self.log()}")

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout=5)
        self._log.close()


@pytest.fixture
def monitors(tmp_path: Path, ros_env: dict[str, str]) -> Iterator[Callable[..., Monitor]]:
    started: list[Monitor] = []

    def start(**kwargs: Any) -> Monitor:
        m = Monitor(tmp_path, ros_env, **kwargs)
        started.append(m)
        return m

    yield start
    for m in started:
        m.stop()


# --- the test's side of the graph -------------------------------------------------------------------
class Driver:
    """Publishers of the inputs and collectors of every output of one monitor."""

    def __init__(self, context: Any, monitor: Monitor) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import Imu, JointState
        from visualization_msgs.msg import MarkerArray

        from rover_stability_msgs.msg import (
            CriticalMoments,
            NormalForces,
            StabilityCriteria,
            StabilityMargin,
            TerrainContact,
            UniversalMoment,
        )

        self.monitor = monitor
        self.node = rclpy.create_node(unique_name("rsm_driver"), context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
        self.pubs = {"joint_states": self.node.create_publisher(JointState, monitor.topic("joint_states"), qos),
                     "imu": self.node.create_publisher(Imu, monitor.topic("imu/data"), qos),
                     "terrain": self.node.create_publisher(TerrainContact, monitor.topic("terrain"), qos)}
        self.received: dict[str, list[Any]] = {}
        types = {"stability/normal_forces": NormalForces, "stability/universal_moment": UniversalMoment,
                 "stability/critical_moments": CriticalMoments, "stability/margin": StabilityMargin,
                 "stability/joint_torques": JointState, "stability/criteria": StabilityCriteria,
                 "diagnostics": DiagnosticArray, "stability/markers": MarkerArray}
        self.subs = []
        for name, cls in types.items():
            self.received[name] = []
            self.subs.append(self.node.create_subscription(
                cls, monitor.topic(name), lambda msg, name=name: self._keep(name, msg), qos))
        self.sent: list[tuple[str, Any]] = []
        self.probe_stamps: list[Any] = []     # the handshake's probes: their answers are not kept

    def _keep(self, name: str, msg: Any) -> None:
        if name == "stability/margin" and msg.header.stamp in self.probe_stamps:
            self.probe_answered = True
            return
        self.received[name].append(msg)

    def spin_until(self, predicate: Callable[[], bool], timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                pytest.fail(f"timed out waiting for {what}\n--- monitor log\n{self.monitor.log()}")
            if self.monitor.process.poll() is not None:
                pytest.fail(f"stability_monitor exited {self.monitor.process.returncode}:\n{self.monitor.log()}")
            self.executor.spin_once(timeout_sec=0.01)

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)

    def wait_connected(self) -> None:
        self.spin_until(lambda: all(p.get_subscription_count() >= 1 for p in self.pubs.values())
                        and all(s.get_publisher_count() >= 1 for s in self.subs), 30.0, "the monitor's endpoints")
        # the monitor's side of each match can lag ours: wait for its answer to the probe
        self.flush()

    def flush(self) -> None:
        """Send the handshake's probe (ros/handshake.py) and wait for its answer: the monitor
        publishes in order on one reliable writer, so every margin it published before has then
        arrived (a count asserted after this cannot be short of a late message). The probe's
        answer is not kept; as an UNKNOWN cycle it restarts the level monitor, so flush at the end."""
        from rover_stability.ros.handshake import probe_message

        stamp = stamp_of(PROBE_T0 - len(self.probe_stamps))
        self.probe_stamps.append(stamp)
        self.probe_answered = False
        probe = probe_message(stamp.sec * 10**9 + stamp.nanosec)
        deadline = time.monotonic() + 10.0
        while not self.probe_answered:                # resent: best effort may lose one
            if time.monotonic() > deadline:
                pytest.fail(f"no answer to the probe\n--- monitor log\n{self.monitor.log()}")
            self.pubs["joint_states"].publish(probe)
            self.spin_for(0.2)

    def parameter_client(self, node_name: str) -> Callable[..., list[Any]]:
        """`set_params(**values)` -> the SetParameters results of node `node_name` (real service call)."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        client = self.node.create_client(SetParameters, f"/{node_name}/set_parameters")
        self.spin_until(client.service_is_ready, 20.0, "the set_parameters service")

        def set_params(**values: Any) -> list[Any]:
            req = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg()
                                                    for k, v in values.items()])
            future = client.call_async(req)
            self.spin_until(future.done, 10.0, "set_parameters")
            return future.result().results

        return set_params

    def publish(self, kind: str, msg: Any) -> None:
        self.pubs[kind].publish(msg)
        self.sent.append((kind, msg))

    def margins(self) -> list[Any]:
        return self.received["stability/margin"]

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


@pytest.fixture
def driver_for(rclpy_context: Any) -> Iterator[Callable[[Monitor], Driver]]:
    drivers: list[Driver] = []

    def make(monitor: Monitor) -> Driver:
        d = Driver(rclpy_context, monitor)
        drivers.append(d)
        return d

    yield make
    for d in drivers:
        d.close()


# --- messages -----------------------------------------------------------------------------------------
def stamp_of(t: float) -> Any:
    from builtin_interfaces.msg import Time
    ns = round(t * 1e9)
    return Time(sec=ns // 10**9, nanosec=ns % 10**9)


def seconds(stamp: Any) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def joint_msg(t: float, position: Any = Q0, velocity: Any = None, names: Any = JOINTS) -> Any:
    from sensor_msgs.msg import JointState
    msg = JointState(name=list(names), position=[float(x) for x in position],
                     velocity=[float(x) for x in (np.zeros(len(names)) if velocity is None else velocity)])
    msg.header.stamp = stamp_of(t)
    return msg


def imu_msg(t: float, q: Any = (0.0, 0.0, 0.0, 1.0), f: Any = (0.0, 0.0, G), cov0: float = 0.0) -> Any:
    from geometry_msgs.msg import Quaternion, Vector3
    from sensor_msgs.msg import Imu
    msg = Imu(orientation=Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])),
              linear_acceleration=Vector3(x=float(f[0]), y=float(f[1]), z=float(f[2])))
    msg.orientation_covariance[0] = cov0
    msg.header.stamp = stamp_of(t)
    return msg


def terrain_msg(t: float, ground_height: Any = (0.0,) * 4) -> Any:
    from rover_stability_msgs.msg import TerrainContact
    msg = TerrainContact(ground_height=np.array(ground_height, float))
    msg.header.stamp = stamp_of(t)
    return msg


def send_cycle(d: Driver, t: float, joint: Any = None, imu: Any = None, terrain: bool = True) -> None:
    """One input cycle; the joint state goes FIRST, so the stamp sync must hold it for the IMU."""
    d.publish("joint_states", joint if joint is not None else joint_msg(t))
    if terrain:
        d.publish("terrain", terrain_msg(t))
    if imu is not False:
        d.publish("imu", imu if imu is not None else imu_msg(t))
    d.spin_for(0.015)


def by_stamp(msgs: list[Any]) -> dict[float, Any]:
    return {seconds(m.header.stamp): m for m in msgs}


# --- tests ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("implementation", [{}, {"model_backend": "numpy", "executor": "single_threaded"}],
                         ids=["default", "numpy_single_threaded"])
def test_outputs_equal_the_model(monitors: Callable[..., Monitor], driver_for: Callable[[Monitor], Driver],
                                 implementation: dict[str, str]) -> None:
    """A static rover (10.89 N per wheel), an accelerating one and a rolled one: every published
    value equals RoverModel.evaluate on the same inputs (1e-9), the peer criteria equal
    criteria.criteria of that output and the time to tip (the reference TimeToTip) on its margin series, one margin
    per joint state, and the same results as StabilityPipeline.run_messages on the same messages."""
    from rover_stability.criteria.peer_criteria import criteria, support_from_hint
    from rover_stability.criteria.reference.time_to_tip import TimeToTip
    from rover_stability.model.margins import OK, UNKNOWN, LevelConfig
    from rover_stability.model.rover_model import ModelInput, RoverModel
    from rover_stability.model.rover_parameters import load_params
    from rover_stability.pipeline.config import PipelineConfig
    from rover_stability.pipeline.payloads import pipeline_message
    from rover_stability.pipeline.stability_pipeline import StabilityPipeline, sort_messages

    # the rolled rover stands on flat ground (terrain heights 0): its left contacts are 0.04 m up,
    # which the default contact_height_tolerance (0.02 m) would take off the ground; this test
    # compares node and model on the same four-wheel inputs, so it allows 0.05 m
    # (test_rest_pose.py tests the geometry rule)
    mon = monitors(params={**implementation, "contact_height_tolerance": 0.05})
    d = driver_for(mon)
    mon.wait_for_log("active")
    backend = implementation.get("model_backend", "numba")
    mon.wait_for_log(f"model ready: backend {backend}")
    executor = {"single_threaded": "SingleThreadedExecutor"}.get(implementation.get("executor", ""), "EventsExecutor")
    mon.wait_for_log(f"spinning with {executor}")
    d.wait_connected()

    n, a_fwd, roll = 36, 1.0, 0.1
    a_wheel = WHEEL_FWD * a_fwd / 0.05
    R = np.array([[1, 0, 0], [0, math.cos(roll), -math.sin(roll)], [0, math.sin(roll), math.cos(roll)]])
    vel = np.zeros((n, 12))
    acc = np.zeros((n, 12))
    lin = np.zeros((n, 3))
    att = np.zeros((n, 3))
    stamps = [T0 + k * DT for k in range(n)]
    for k in range(n):
        if 10 <= k < 22:                                   # ramp: 20 rad/s^2 at the wheels
            vel[k, 8:12] = a_wheel * (k - 10) * DT
            acc[k, 8:12] = a_wheel if k > 10 else 0.0
            lin[k] = [a_fwd, 0.0, 0.0]
        elif k >= 22:                                      # constant speed, rolled by 0.1 rad
            vel[k, 8:12] = a_wheel * 11 * DT
            att[k] = [roll, 0.0, 0.0]
        q = (0.0, 0.0, 0.0, 1.0) if k < 22 else (math.sin(roll / 2), 0.0, 0.0, math.cos(roll / 2))
        f = R.T @ (lin[k] + [0.0, 0.0, G]) if k >= 22 else lin[k] + [0.0, 0.0, G]
        send_cycle(d, stamps[k], joint_msg(stamps[k], velocity=vel[k]), imu_msg(stamps[k], q=q, f=f))
    d.spin_until(lambda: len(d.margins()) >= n and len(d.received["stability/joint_torques"]) >= n - 1
                 and len(d.received["stability/criteria"]) >= n - 1, 20.0, f"{n} margins")
    # the first diagnostics published after the last cycle: its latest cycle is the rolled one
    seen = len(d.received["diagnostics"])
    d.spin_until(lambda: len(d.received["diagnostics"]) > seen, 5.0, "diagnostics after the last cycle")
    after_last = d.received["diagnostics"][seen]
    d.flush()

    margins = d.margins()
    assert len(margins) == n, "exactly one margin per joint state"
    assert [m.header.stamp for m in margins] == [stamp_of(t) for t in stamps]
    assert all(m.header.frame_id == "base_stabilized" for m in margins)
    assert margins[0].level == UNKNOWN and margins[0].reason.startswith("estimating joint accelerations")
    assert all(math.isnan(x) for x in margins[0].margin) and math.isnan(margins[0].time_to_tip)
    for m in margins:
        assert (m.criterion, m.convention) == ("thesis_moment", "physical")

    # the model on inputs built by hand (cycles 1..n-1)
    z = np.zeros((n - 1, 4))
    inp = ModelInput(
        joint_position=np.tile(Q0, (n - 1, 1)),
        joint_velocity=vel[1:],
        joint_acceleration=acc[1:],
        ground_height=z,
        slope_longitudinal=z,
        slope_lateral=z,
        contact_hint=np.zeros((n - 1, 4), np.uint8),
        attitude=att[1:],
        angular_velocity=np.zeros((n - 1, 3)),
        angular_acceleration=np.zeros((n - 1, 3)),
        linear_acceleration=lin[1:],
    )
    params = load_params()
    model = RoverModel(params)
    out = model.evaluate(inp)
    seconds_ = np.array([seconds(stamp_of(t)) for t in stamps[1:]])
    levels = model.levels(seconds_, out, LevelConfig())
    nf = by_stamp(d.received["stability/normal_forces"])
    um = by_stamp(d.received["stability/universal_moment"])
    cm = by_stamp(d.received["stability/critical_moments"])
    jt = by_stamp(d.received["stability/joint_torques"])
    cr = by_stamp(d.received["stability/criteria"])
    for topic in (
        "stability/normal_forces",
        "stability/universal_moment",
        "stability/critical_moments",
        "stability/joint_torques",
        "stability/criteria",
    ):
        assert len(d.received[topic]) == n - 1, topic  # not for the UNKNOWN first cycle
    peers = criteria(out, support_from_hint(inp.contact_hint))
    ttt = TimeToTip().run(seconds_, out.margin_min_per_weight)
    assert np.isinf(ttt).any() and np.isfinite(ttt).any()  # +inf at first; the step predicts a crossing
    tol = dict(atol=1e-9, rtol=0)
    for i, m in enumerate(margins[1:]):
        t = seconds(m.header.stamp)
        assert m.level == levels[i] == OK and m.reason == ""
        np.testing.assert_allclose(m.margin, out.margin[i], **tol)
        np.testing.assert_allclose(m.margin_per_weight, out.margin_per_weight[i], **tol)
        assert m.margin_min == pytest.approx(out.margin_min[i], abs=1e-9)
        # the edge of the minimum (left and right tie on symmetric ground: either is right)
        assert out.margin[i][m.min_edge] == pytest.approx(out.margin_min[i], abs=1e-9)
        assert m.min_edge_name == ("front", "rear", "left", "right")[m.min_edge]
        np.testing.assert_allclose(nf[t].normal_force, out.normal_force[i], **tol)
        assert list(nf[t].in_contact) == list(out.in_contact[i]) and nf[t].contact_case == out.contact_case[i]
        for part in ("moment", "moment_gravity", "moment_inertial", "moment_normal", "moment_joint_torque", "force"):
            v = getattr(um[t], part)
            ref = {"moment": out.universal_moment, "force": out.universal_force}.get(part, getattr(out, part, None))
            np.testing.assert_allclose([v.x, v.y, v.z], ref[i], **tol, err_msg=part)
        np.testing.assert_allclose([cm[t].front, cm[t].rear, cm[t].left, cm[t].right], out.critical_moments[i], **tol)
        np.testing.assert_allclose(cm[t].normal_forces_left, out.critical_normal_forces[i, 2], **tol)
        assert list(jt[t].name) == list(JOINTS)
        np.testing.assert_allclose(jt[t].effort, out.joint_torques[i], **tol)
        a = um[t].attitude
        np.testing.assert_allclose([a.x, a.y, a.z], out.attitude[i], **tol)
        np.testing.assert_allclose([a.x, a.y, a.z], att[1 + i], **tol)
        # the peer criteria and the time to tip
        assert cr[t].header.stamp == m.header.stamp
        for name in ("force_angle", "static_margin", "energy_margin", "dynamic_margin"):
            np.testing.assert_allclose(getattr(cr[t], name), getattr(peers, name)[i], **tol, err_msg=name)
            assert getattr(cr[t], f"{name}_min") == pytest.approx(getattr(peers, f"{name}_min")[i], abs=1e-9)
        if math.isinf(ttt[i]):
            assert m.time_to_tip == cr[t].time_to_tip == math.inf
        else:
            assert m.time_to_tip == pytest.approx(ttt[i], abs=1e-9) and cr[t].time_to_tip == m.time_to_tip
    # the independent static check: a quarter of the weight (12 kg x 3.63 m/s^2) on each wheel
    for k in range(1, 10):
        np.testing.assert_allclose(nf[seconds(stamp_of(stamps[k]))].normal_force, [10.89] * 4, atol=1e-9)
    accel = nf[seconds(stamp_of(stamps[15]))].normal_force
    assert accel[0] < 10.89 < accel[1]  # forward acceleration unloads the front wheels

    # the offline path on the same messages gives the same results
    messages = sort_messages([pipeline_message(k, msg) for k, msg in d.sent])
    config = PipelineConfig(joint_accel_time_constant=0.0, contact_height_tolerance=0.05)
    offline = StabilityPipeline(params, config).run_messages(messages)
    assert len(offline) == n
    for r, m in zip(offline, margins):
        assert (r.level, r.reason) == (m.level, m.reason)
        if r.output is not None:
            np.testing.assert_allclose(m.margin, r.output.margin[0], atol=1e-12, rtol=0)
            assert m.time_to_tip == r.time_to_tip
            np.testing.assert_allclose(
                cr[seconds(m.header.stamp)].dynamic_margin, r.criteria.dynamic_margin[0], atol=1e-12, rtol=0
            )

    # diagnostics: rates, ages, compute time, attitude discrepancy (IMU roll 0.1 vs flat kinematics)
    # (the last diagnostics of a period with cycles: a later period may have had none under load)
    def status_of(arr: Any) -> dict[str, dict[str, str]]:
        return {s.name: {kv.key: kv.value for kv in s.values} for s in arr.status}

    # the latest cycle's fields from the first diagnostics after the stream (before the flush's
    # probe); the compute time from a period that had cycles (a later one may have had none)
    status = status_of(after_last)
    stab = status["stability_monitor: stability"]
    assert stab["level"] == "OK" and stab["lifted wheels"] == "none"
    assert float(stab["attitude discrepancy (rad)"]) == pytest.approx(roll, abs=1e-6)
    with_cycles = [status_of(a)["stability_monitor: stability"] for a in d.received["diagnostics"]
                   if float(status_of(a)["stability_monitor: stability"]["cycles (Hz)"]) > 0]
    assert with_cycles and float(with_cycles[-1]["compute time mean (ms)"]) > 0
    assert "imu rate (Hz)" in status["stability_monitor: inputs"]
    print(
        "node compute time per cycle (ms): mean", with_cycles[-1]["compute time mean (ms)"],
        "max", with_cycles[-1]["compute time max (ms)"]
    )


def test_late_supervisor_gets_the_latched_margin(
    monitors: Callable[..., Monitor], driver_for: Callable[[Monitor], Driver], rclpy_context: Any
) -> None:
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from rover_stability_msgs.msg import StabilityMargin

    mon = monitors()
    d = driver_for(mon)
    mon.wait_for_log("active")
    d.wait_connected()
    for k in range(4):
        send_cycle(d, T0 + k * DT)
    d.spin_until(lambda: len(d.margins()) == 4, 10.0, "4 margins")
    latched: list[Any] = []
    volatile: list[Any] = []
    d.node.create_subscription(
        StabilityMargin,
        mon.topic("stability/margin"),
        latched.append,
        QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL),
    )
    d.node.create_subscription(
        StabilityMargin,
        mon.topic("stability/margin"),
        volatile.append,
        QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE),
    )
    d.spin_until(lambda: len(latched) == 1, 10.0, "the latched margin")
    assert latched[0].header.stamp == stamp_of(T0 + 3 * DT) and latched[0].level == 0
    d.spin_for(0.3)
    assert volatile == [] and len(latched) == 1
    send_cycle(d, T0 + 4 * DT)
    d.spin_until(lambda: len(volatile) == 1 and len(latched) == 2, 10.0, "the next margin on both")
    assert volatile[0].header.stamp == latched[1].header.stamp == stamp_of(T0 + 4 * DT)


def test_bad_inputs_are_unknown_with_reason_then_recover(
    monitors: Callable[..., Monitor], driver_for: Callable[[Monitor], Driver]
) -> None:
    from rover_stability.model.margins import OK, UNKNOWN

    mon = monitors(params={"terrain_source": "topic"})   # a bad terrain sample: UNKNOWN, no fallback
    d = driver_for(mon)
    mon.wait_for_log("active")
    d.wait_connected()
    nan_q = Q0.copy()
    nan_q[4] = math.nan
    t = T0
    expected: list[tuple[float, int, str]] = []

    def cycle(reason: str = "", **kw: Any) -> None:
        nonlocal t
        joint = kw.pop("joint", None)
        stamp = kw.pop("stamp", t)
        send_cycle(d, t, joint=joint(stamp) if joint else joint_msg(stamp), **kw)
        expected.append((stamp, UNKNOWN if reason else OK, reason))
        t += DT

    cycle("estimating joint accelerations")
    cycle()
    cycle("joint_states position of joint 'shoulder_rf' is not finite", joint=lambda s: joint_msg(s, position=nan_q))
    cycle()
    cycle(
        "joint_states lacks joint 'wheel_lr'",
        joint=lambda s: joint_msg(s, position=Q0[:11], velocity=np.zeros(11), names=JOINTS[:11]),
    )
    cycle()
    cycle("joint_states has no velocity", joint=lambda s: joint_msg(s, velocity=[]))
    cycle()
    beyond = Q0.copy()
    beyond[6] = math.pi                                    # shoulder_lf: the wheel above the platform
    cycle("shoulder_lf at 3.142 rad outside [-1.134, -0.1571] rad", joint=lambda s: joint_msg(s, position=beyond))
    cycle()
    cycle("imu orientation quaternion is zero", imu=imu_msg(t, q=(0, 0, 0, 0)))
    cycle()
    cycle("imu orientation quaternion is not unit", imu=imu_msg(t, q=(0, 0, 0, 1.2)))
    cycle()
    cycle("imu has no orientation (orientation_covariance[0] = -1)", imu=imu_msg(t, cov0=-1.0))
    cycle()
    cycle("terrain ground_height is not finite at wheel lf", terrain=False)
    d.publish("terrain", terrain_msg(t - DT, ground_height=(0.0, 0.0, math.nan, 0.0)))  # for that cycle
    cycle()
    cycle("joint_states stamp went backwards", stamp=t - 3 * DT, imu=False)
    cycle()
    t += 0.3 - DT  # the IMU stops for 0.3 s: stale
    cycle("imu older than 0.2 s", imu=False)
    cycle()
    # bytes that are no JointState (a string length past the end): refused, no cycle
    d.pubs["joint_states"].publish(b"\x00\x01\x00\x00" + b"\xff" * 24)
    d.spin_for(0.05)
    cycle()
    d.spin_until(lambda: len(d.margins()) >= len(expected), 20.0, f"{len(expected)} margins")
    d.flush()
    margins = d.margins()
    assert len(margins) == len(expected), [m.reason for m in margins]
    for m, (stamp, level, reason) in zip(margins, expected):
        assert m.header.stamp == stamp_of(stamp)
        assert (m.level, m.reason.startswith(reason)) == (level, True), (m.level, m.reason, reason)
        if level == UNKNOWN:
            assert all(math.isnan(x) for x in m.margin_per_weight) and math.isnan(m.margin_min)
        else:
            assert all(math.isfinite(x) for x in m.margin)
    # no numeric output for an UNKNOWN cycle
    known = [m.header.stamp for m in margins if m.level != UNKNOWN]
    for topic in (
        "stability/normal_forces",
        "stability/universal_moment",
        "stability/critical_moments",
        "stability/joint_torques",
    ):
        assert [x.header.stamp for x in d.received[topic]] == known, topic
    assert mon.process.poll() is None, "the node survived"
    log = mon.log()
    # one throttled warning per kind of problem (the message's or the cycle's, not both)
    assert log.count("joint_states position of joint 'shoulder_rf' is not finite") == 1
    assert "bad imu message: imu orientation quaternion is zero" in log
    assert "stability UNKNOWN: imu older than 0.2 s" in log
    assert "inputs good again" in log
    assert "bad joint_states message: cannot be decoded (SerdeError: Invalid string length" in log


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_clean_shutdown_on_signal(monitors: Callable[..., Monitor], signum: int) -> None:
    """With the shipped config/stability_monitor.yaml (sensor-data QoS, latest sync)."""
    mon = monitors(params_file=REPO / "config" / "stability_monitor.yaml", node_name="stability_monitor")
    mon.wait_for_log("active")
    time.sleep(0.3)
    start = time.monotonic()
    mon.process.send_signal(signum)
    code = mon.process.wait(timeout=10)
    elapsed = time.monotonic() - start
    assert code == 0, mon.log()
    assert elapsed < 2.0, f"shutdown took {elapsed:.2f} s"
    print(f"shutdown on {signal.Signals(signum).name}: {elapsed * 1e3:.0f} ms")


@pytest.mark.parametrize(
    "params,name",
    [
        ({"imu_timeout": -1.0}, "imu_timeout"),
        ({"cycle_mode": "sometimes"}, "cycle_mode"),
        ({"terrain_timeout": 2}, "terrain_timeout"),
        ({"level_alarm": 0.1, "level_warn": 0.05}, "level_alarm"),
        ({"joint_names": ["a", "b"]}, "joint_names"),
        ({"rover_config": "/nonexistent/rover.yaml"}, "rover_config"),
        ({"criterion": "zmp"}, "criterion"),
        ({"time_to_tip_order": 3}, "time_to_tip_order"),
        ({"model_backend": "cuda"}, "model_backend"),
        ({"executor": "multi_threaded"}, "executor"),
    ],
    ids=[
        "negative",
        "choice",
        "int_for_double",
        "alarm_above_warn",
        "joint_names",
        "rover_config",
        "criterion",
        "time_to_tip_order",
        "model_backend",
        "executor",
    ],
)
def test_bad_startup_parameter_is_refused_naming_it(
    tmp_path: Path, ros_domain_id: int, params: dict[str, Any], name: str
) -> None:
    """In-process: the node's constructor reads the params file through rclpy's own argument
    parsing and refuses the bad value with a StartupError naming the parameter."""
    import rclpy

    from rover_stability.ros.node import StabilityMonitor, StartupError

    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": params}}))
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain_id, args=["--ros-args", "--params-file", str(path)])
    try:
        with pytest.raises(StartupError, match=f"parameter '{name}'"):
            StabilityMonitor(node_name=unique_name("rsm_bad"), context=context)
    finally:
        rclpy.shutdown(context=context)


def test_bad_startup_parameter_exits_2(tmp_path: Path, ros_env: dict[str, str]) -> None:
    """The console script turns that refusal into exit code 2 and one line on stderr."""
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"imu_timeout": -1.0}}}))
    result = subprocess.run(
        [str(BIN), "--ros-args", "--params-file", str(path), "-r", f"__node:={unique_name('rsm_bad')}"],
        env=ros_env, capture_output=True, text=True, timeout=30)
    assert result.returncode == 2, result.stdout + result.stderr
    assert "parameter 'imu_timeout'" in result.stderr, result.stderr


def test_runtime_parameter_changes_are_validated(
    monitors: Callable[..., Monitor], driver_for: Callable[[Monitor], Driver]
) -> None:
    mon = monitors(params={"terrain_source": "topic"})
    d = driver_for(mon)
    mon.wait_for_log("active")
    set_params = d.parameter_client(mon.node_name)

    # no map subscriptions on this node: a map source would wait for maps that never come
    maps = set_params(terrain_source="grid_map")
    assert not maps[0].successful and "subscriptions" in maps[0].reason
    bad = set_params(level_alarm=0.5)
    assert not bad[0].successful and "level_alarm" in bad[0].reason
    bad = set_params(imu_timeout=-0.5)
    assert not bad[0].successful and "imu_timeout" in bad[0].reason
    ro = set_params(cycle_mode="timer")
    assert not ro[0].successful and "read-only" in ro[0].reason
    ok = set_params(imu_timeout=0.5)
    assert ok[0].successful
    # the node works with the new value
    d.wait_connected()
    for k in range(3):
        send_cycle(d, T0 + k * DT)
    d.spin_until(lambda: len(d.margins()) == 3, 10.0, "3 margins")
    assert d.margins()[-1].level == 0


def test_criterion_parameter_switches_the_driving_criterion(
    monitors: Callable[..., Monitor], driver_for: Callable[[Monitor], Driver]
) -> None:
    """A lateral acceleration of 2.5 m/s^2 brings the thesis margin (and the dynamic margin, equal
    on level ground) to ~0.036 m, while the static margin (geometry only) stays 0.2 m. Driven by
    static_margin the level is OK; switched at run time to dynamic_margin it is WARN, with the
    criterion's name in the margin and the reason; a bad name is refused naming the parameter."""
    from rover_stability.criteria.peer_criteria import criteria
    from rover_stability.model.margins import OK, UNKNOWN, WARN
    from rover_stability.model.rover_model import ModelInput, RoverModel
    from rover_stability.model.rover_parameters import load_params

    a_lat = 2.5
    z4, z3 = np.zeros((1, 4)), np.zeros((1, 3))
    out = RoverModel(load_params()).evaluate(
        ModelInput(
            joint_position=Q0[None, :],
            joint_velocity=np.zeros((1, 12)),
            joint_acceleration=np.zeros((1, 12)),
            ground_height=z4,
            slope_longitudinal=z4,
            slope_lateral=z4,
            contact_hint=np.zeros((1, 4), np.uint8),
            attitude=z3,
            angular_velocity=z3,
            angular_acceleration=z3,
            linear_acceleration=np.array([[0.0, a_lat, 0.0]]),
        )
    )
    peers = criteria(out)
    thesis, dsm, ssm = (
        float(out.margin_min_per_weight[0]),
        float(peers.dynamic_margin_min[0]),
        float(peers.static_margin_min[0]),
    )
    assert 0.02 < thesis < 0.05 and dsm == pytest.approx(thesis, abs=1e-12) and ssm > 0.1

    mon = monitors(params={"criterion": "static_margin"})
    d = driver_for(mon)
    mon.wait_for_log("active")
    assert "criterion static_margin" in mon.log()
    d.wait_connected()
    t = T0
    for _ in range(4):
        send_cycle(d, t, imu=imu_msg(t, f=(0.0, a_lat, G)))
        t += DT
    d.spin_until(
        lambda: len(d.margins()) == 4 and len(d.received["stability/criteria"]) == 3, 10.0, "4 margins, 3 criteria"
    )
    first = d.margins()
    assert [m.level for m in first] == [UNKNOWN, OK, OK, OK]
    assert {m.criterion for m in first} == {"static_margin"}
    for m in first[1:]:
        assert m.margin_min_per_weight == pytest.approx(thesis, abs=1e-9)  # the thesis margins, always
    crit_msgs = d.received["stability/criteria"]
    assert len(crit_msgs) == 3 and crit_msgs[-1].static_margin_min == pytest.approx(ssm, abs=1e-9)

    set_params = d.parameter_client(mon.node_name)

    bad = set_params(criterion="zmp")
    assert not bad[0].successful and "criterion" in bad[0].reason and "dynamic_margin" in bad[0].reason
    assert set_params(criterion="dynamic_margin")[0].successful
    for _ in range(4):
        send_cycle(d, t, imu=imu_msg(t, f=(0.0, a_lat, G)))
        t += DT
    d.spin_until(lambda: len(d.margins()) == 8, 10.0, "4 more margins")
    second = d.margins()[4:]
    assert [m.level for m in second] == [UNKNOWN, WARN, WARN, WARN]  # the pipeline restarted
    assert {m.criterion for m in second} == {"dynamic_margin"}
    for m in second[1:]:
        value = f"{dsm:.4f}"
        assert m.reason == f"minimum dynamic_margin {value} m at the right edge", m.reason
        assert math.isinf(m.time_to_tip) or m.time_to_tip > 0  # constant margin: no crossing once fitted


def test_lifecycle_without_autostart(monitors: Callable[..., Monitor], driver_for: Callable[[Monitor], Driver]) -> None:
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState, GetState

    mon = monitors(params={"autostart": False})
    d = driver_for(mon)
    get_state = d.node.create_client(GetState, f"/{mon.node_name}/get_state")
    change = d.node.create_client(ChangeState, f"/{mon.node_name}/change_state")
    d.spin_until(lambda: get_state.service_is_ready() and change.service_is_ready(), 20.0, "lifecycle services")

    def state() -> str:
        f = get_state.call_async(GetState.Request())
        d.spin_until(f.done, 10.0, "get_state")
        return f.result().current_state.label

    def transition(tid: int) -> bool:
        f = change.call_async(ChangeState.Request(transition=Transition(id=tid)))
        d.spin_until(f.done, 10.0, "change_state")
        return f.result().success

    assert state() == "unconfigured"
    assert transition(Transition.TRANSITION_CONFIGURE) and state() == "inactive"
    assert transition(Transition.TRANSITION_ACTIVATE) and state() == "active"
    d.wait_connected()
    for k in range(3):
        send_cycle(d, T0 + k * DT)
    d.spin_until(lambda: len(d.margins()) == 3, 10.0, "3 margins")
    assert transition(Transition.TRANSITION_DEACTIVATE) and state() == "inactive"
    d.spin_until(lambda: len(d.margins()) == 4, 10.0, "the inactive margin")
    assert d.margins()[-1].level == 3 and d.margins()[-1].reason == "stability_monitor inactive"
    send_cycle(d, T0 + 3 * DT)
    d.spin_for(0.3)
    assert len(d.margins()) == 4, "nothing while inactive"


def test_timer_cycle_mode(monitors: Callable[..., Monitor], driver_for: Callable[[Monitor], Driver]) -> None:
    """Cycles at 20 Hz on ROS time, stamped with the latest joint state; once the joint states
    stop (their stamps are ROS time here), the cycles turn UNKNOWN 'joint_states older than'."""
    mon = monitors(
        params={
            "cycle_mode": "timer",
            "cycle_rate_hz": 20.0,
            "sync_policy": "latest",
            "imu_timeout": 1.0,
            "joint_timeout": 0.3,
        }
    )
    d = driver_for(mon)
    mon.wait_for_log("active")
    d.wait_connected()
    sent: set[tuple[int, int]] = set()

    def send_for(seconds_: float, until: Callable[[], bool] = lambda: False) -> None:
        end = time.monotonic() + seconds_
        while time.monotonic() < end and not until():
            now = time.time()
            d.publish("terrain", terrain_msg(now))
            d.publish("imu", imu_msg(now))
            d.publish("joint_states", joint_msg(now))
            sent.add((stamp_of(now).sec, stamp_of(now).nanosec))
            d.spin_for(0.03)

    send_for(20.0, until=lambda: any(m.level == 0 for m in d.margins()))  # discovery, first cycles
    before = len(d.margins())
    start = time.monotonic()
    send_for(1.0)
    rate = (len(d.margins()) - before) / (time.monotonic() - start)
    assert 10.0 <= rate <= 30.0, rate
    ok = [m for m in d.margins()[before:] if m.level == 0]
    assert len(ok) >= 10
    assert all((m.header.stamp.sec, m.header.stamp.nanosec) in sent for m in ok)
    assert len({(m.header.stamp.sec, m.header.stamp.nanosec) for m in ok}) >= 5  # follows new joint states
    # the joint states stopped: within joint_timeout (0.3 s) plus a cycle the margins turn UNKNOWN
    d.spin_until(lambda: d.margins()[-1].level == 3, 5.0, "an UNKNOWN margin after the joint states stopped")
    last = d.margins()[-1]
    assert last.level == 3 and last.reason.startswith("joint_states older than 0.3 s"), last.reason


def test_shipped_config_latest_sync(monitors: Callable[..., Monitor], driver_for: Callable[[Monitor], Driver]) -> None:
    """config/stability_monitor.yaml as shipped (best-effort sensor QoS, sync 'latest', filtered
    accelerations): inputs that arrive before their joint state give a known margin at once.
    Best effort loses what is sent before the node's readers have matched our writers (they may
    match a little after our writers see them), so the test sends until the first margin comes.
    Then a burst of joint states overflows the depth-5 queue: /diagnostics counts the lost ones
    (publication sequence gaps) and the inputs status turns WARN."""
    mon = monitors(params_file=REPO / "config" / "stability_monitor.yaml", node_name="stability_monitor")
    d = driver_for(mon)
    d.pubs["joint_states"] = counting = _CountingPublisher(d.pubs["joint_states"])
    mon.wait_for_log("active")
    d.wait_connected()
    t = T0

    def send() -> None:
        nonlocal t
        d.publish("terrain", terrain_msg(t))
        d.publish("imu", imu_msg(t))
        d.spin_for(0.01)
        d.publish("joint_states", joint_msg(t))
        d.spin_for(0.02)
        t += DT

    deadline = time.monotonic() + 20.0
    while not d.margins() and time.monotonic() < deadline:
        send()
    d.spin_for(0.1)
    assert d.margins(), "no margin within 20 s"
    before = len(d.margins())
    for _ in range(5):
        send()
    d.spin_until(lambda: len(d.margins()) == before + 5, 10.0, "5 more margins")
    assert [m.level for m in d.margins()[before:]] == [0] * 5
    assert [m.header.stamp for m in d.margins()[before:]] == [stamp_of(t - (5 - k) * DT) for k in range(5)]
    np.testing.assert_allclose(d.received["stability/normal_forces"][-1].normal_force, [10.89] * 4, atol=1e-9)

    # the burst: 400 joint states at once into best effort, depth 5; then one more
    burst = 400
    seen = len(d.received["diagnostics"])
    for k in range(burst):
        counting.publish(joint_msg(t + k * DT))
    t += burst * DT
    d.spin_for(0.2)
    send()

    def inputs_status(arr: Any) -> Any:
        return next(st for st in arr.status if st.name == "stability_monitor: inputs")

    def counts(arr: Any) -> tuple[int, int]:
        values = {kv.key: kv.value for kv in inputs_status(arr).values}
        return int(values["joint_states received"]), int(values["joint_states lost"])

    # until a diagnostics counts the whole burst (a loaded node may publish one mid-burst first:
    # the messages after its last received one are not counted yet)
    d.spin_until(lambda: any(counts(a)[1] > 0 and sum(counts(a)) >= burst + 1
                             for a in d.received["diagnostics"][seen:]), 20.0, "diagnostics counting the burst")
    later = [inputs_status(a) for a in d.received["diagnostics"][seen:]]
    warned = [st for st in later if "messages lost in the last period: joint_states" in st.message]
    from diagnostic_msgs.msg import DiagnosticStatus

    assert warned and all(st.level == DiagnosticStatus.WARN for st in warned)
    values = {kv.key: kv.value for kv in later[-1].values}
    received, lost = int(values["joint_states received"]), int(values["joint_states lost"])
    # every joint state from the first one the node got to the last is received or lost: at most
    # what this publisher sent (probes included), at least the burst and the message after it
    assert lost > 0 and burst + 1 <= received + lost <= counting.count, (received, lost, counting.count)
    assert int(values["imu lost"]) == 0 and int(values["terrain lost"]) == 0
    print(f"burst of {burst} joint states into depth 5: received {received}, lost {lost} (since activation)")


class _CountingPublisher:
    """A publisher that counts what it publishes (the probes included)."""

    def __init__(self, pub: Any) -> None:
        self.pub = pub
        self.count = 0

    def publish(self, msg: Any) -> None:
        self.count += 1
        self.pub.publish(msg)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.pub, name)


def test_defaults_agree_between_node_pipeline_and_shipped_config() -> None:
    """The node's parameter defaults give PipelineConfig's defaults (the offline tool's), and the
    shipped params file lists every parameter with its default."""
    from rover_stability.pipeline.config import PipelineConfig
    from rover_stability.pipeline.monitor_settings import SPECS, settings_from_values

    settings = settings_from_values({s.name: s.default for s in SPECS})
    default = PipelineConfig()
    for name in (
        "joint_names",
        "attitude_source",
        "acceleration_source",
        "convention",
        "model_backend",
        "imu_timeout",
        "terrain_timeout",
        "joint_timeout",
        "quaternion_tolerance",
        "joint_accel_time_constant",
        "max_stamp_gap",
        "levels",
        "criterion",
        "time_to_tip_window",
        "time_to_tip_order",
        "time_to_tip_warn",
    ):
        assert getattr(settings.pipeline, name) == getattr(default, name), name
    shipped = yaml.safe_load((REPO / "config" / "stability_monitor.yaml").read_text())
    values = shipped["stability_monitor"]["ros__parameters"]
    assert set(values) == {s.name for s in SPECS}
    for s in SPECS:
        if s.name != "rover_config":
            assert values[s.name] == s.default and type(values[s.name]) is type(s.default), s.name
    assert values["rover_config"] == ""
