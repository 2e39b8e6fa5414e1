"""Who moves the supervisor (issue 20 items 4-5), over real DDS with real processes: the
stability_supervisor, the real stability_monitor (console module, its inputs from this test on
/robot/*), and ``rover-stability replay --with-node`` on the same domain and the default topics.

* A second monitor: the real monitor says UNKNOWN (no IMU), the replay's monitor says OK. Keyed
  (auth_key_file on the real monitor and the supervisor), the replay's margins are refused by
  their auth code: the supervisor stops throughout, also after the real monitor is killed, and
  counts the refusals. Unkeyed, it stops while both publishers are alive, and once the real
  monitor is dead the replay's OK margins pass the commands: the threat the key removes.
* Respawn: the real monitor is killed and started again; the supervisor passes commands again
  within release_time + 1 s of the new monitor's first known margin, keyed (a new session with a
  newer stamp replaces the old one) and unkeyed (the dead publisher's liveliness is lost within
  its lease, so the DDS graph's stale entry is not counted).
"""
from __future__ import annotations

import base64
import os
import signal
import subprocess
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from bag_helpers import cli_command
from conftest import unique_name
from test_node import JOINTS, imu_msg, joint_msg, terrain_msg

from rover_stability.bag.thesis_bags import generate_bags
from rover_stability.ros.node_process import NodeProcess

pytestmark = pytest.mark.ros
PERIOD = 0.02
RELEASE_TIME = 0.5
SUPERVISOR = {"release_time": RELEASE_TIME, "release_ramp": 0.0, "margin_timeout": 0.2, "lock_publish_rate": 10.0}
ROBOT = {"joint_states_topic": "/robot/joint_states", "imu_topic": "/robot/imu", "terrain_topic": "/robot/terrain",
         "input_reliability": "reliable", "markers_rate_hz": 0.0, "level_min_duration": 0.0}
CMD = (0.4, 0.1)


def key_file(tmp_path: Path) -> Path:
    path = tmp_path / "stability.key"
    path.write_bytes(base64.b64encode(os.urandom(32)) + b"\n")
    path.chmod(0o600)
    return path


#: id(NodeProcess) -> its log file (the failure messages show it)
LOGS: dict[int, Path] = {}


def monitor(tmp_path: Path, tag: str, key: Path | None) -> NodeProcess:
    params = {**ROBOT, **({"auth_key_file": str(key)} if key else {})}
    proc = NodeProcess(None, params, log_path=tmp_path / f"monitor_{tag}.log")
    LOGS[id(proc)] = tmp_path / f"monitor_{tag}.log"
    return proc.start()


def supervisor(tmp_path: Path, key: Path | None) -> NodeProcess:
    params = {**SUPERVISOR, **({"auth_key_file": str(key)} if key else {})}
    proc = NodeProcess(None, params, log_path=tmp_path / "supervisor.log", module="rover_stability.ros.supervisor_node")
    LOGS[id(proc)] = tmp_path / "supervisor.log"
    return proc.start()


def log_of(proc: NodeProcess, lines: int = 30) -> str:
    path = LOGS.get(id(proc))
    text = path.read_text(errors="replace") if path is not None and path.exists() else ""
    return f"--- {path.name if path else '?'}\n" + "\n".join(text.splitlines()[-lines:])


class Rig:
    """The robot's side: the real monitor's inputs (with or without the IMU) and a teleop at
    50 Hz; records the governed cmd_vel, the supervisor's state and /diagnostics, and every
    /stability/margin as received (raw: session id, sequence, level)."""

    def __init__(self, context: Any) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import TwistStamped
        from rclpy.executors import SingleThreadedExecutor
        from sensor_msgs.msg import Imu, JointState

        from rover_stability.ros.qos import STATE_QOS, reliable_qos
        from rover_stability.ros.spinner import BackgroundSpinner
        from rover_stability_msgs.msg import StabilityMargin, SupervisorState, TerrainContact

        self.node = rclpy.create_node(unique_name("robot_rig"), context=context)
        q = reliable_qos(100)
        self.pubs = {"joint": self.node.create_publisher(JointState, ROBOT["joint_states_topic"], q),
                     "imu": self.node.create_publisher(Imu, ROBOT["imu_topic"], q),
                     "terrain": self.node.create_publisher(TerrainContact, ROBOT["terrain_topic"], q),
                     "cmd": self.node.create_publisher(TwistStamped, "/cmd_vel_in", q)}
        self.lock = threading.Lock()
        self.out: list[tuple[float, float]] = []                  # (arrival, vx)
        self.states: list[tuple[float, Any]] = []
        self.diagnostics: list[dict[str, str]] = []
        self.margins: list[tuple[float, int, int, int]] = []       # (arrival, session, sequence, level)
        self._margin_cls = StabilityMargin
        self.subs = [
            self.node.create_subscription(TwistStamped, "/cmd_vel", self._on_cmd, q),
            self.node.create_subscription(SupervisorState, "/stability_supervisor/state", self._on_state, STATE_QOS),
            self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, q),
            self.node.create_subscription(StabilityMargin, "/stability/margin", self._on_margin, q, raw=True),
        ]
        #: set by publish_margins: this test publishes OK margins itself (no publisher otherwise: an
        #: unkeyed supervisor would count it)
        self.margin_pub: Any = None
        self.publication: Any = None
        self.imu = True
        self.inputs = True
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.spinner = BackgroundSpinner(self.executor, "rig_spin")
        self._running = True
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def _on_cmd(self, msg: Any) -> None:
        with self.lock:
            self.out.append((time.monotonic(), msg.twist.linear.x))

    def _on_state(self, msg: Any) -> None:
        with self.lock:
            self.states.append((time.monotonic(), msg))

    def _on_diag(self, msg: Any) -> None:
        for st in msg.status:
            if st.name.startswith("stability_supervisor"):
                with self.lock:
                    self.diagnostics.append({kv.key: kv.value for kv in st.values})

    def _on_margin(self, data: bytes) -> None:
        from rclpy.serialization import deserialize_message
        m = deserialize_message(data, self._margin_cls)
        with self.lock:
            self.margins.append((time.monotonic(), int(m.session_id), int(m.sequence), int(m.level)))

    def _loop(self) -> None:
        from geometry_msgs.msg import TwistStamped

        next_t = time.monotonic()
        while self._running:
            t = self.node.get_clock().now().nanoseconds * 1e-9
            if self.inputs:
                self.pubs["terrain"].publish(terrain_msg(t))
                if self.imu:
                    self.pubs["imu"].publish(imu_msg(t))
                self.pubs["joint"].publish(joint_msg(t, names=JOINTS))
            publication = self.publication
            if publication is not None and self.margin_pub is not None:
                self.margin_pub.publish(self._signed_margin(publication))
            c = TwistStamped()
            c.header.stamp = self.node.get_clock().now().to_msg()
            c.twist.linear.x, c.twist.angular.z = CMD
            self.pubs["cmd"].publish(c)
            next_t += PERIOD
            time.sleep(max(0.0, next_t - time.monotonic()))

    def publish_margins(self, publication: Any) -> None:
        """From now on publish OK margins at 50 Hz, signed by `publication` (its key None: unsigned)."""
        if self.margin_pub is None:
            from rover_stability.results.qos import state_qos
            from rover_stability.ros.qos import to_rclpy

            self.margin_pub = self.node.create_publisher(self._margin_cls, "/stability/margin",
                                                         to_rclpy(state_qos(0.5)))
        self.publication = publication

    def _signed_margin(self, publication: Any) -> bytes:
        """An OK margin stamped now, serialized and signed as the monitor does (ros/node._wire)."""
        from rclpy.serialization import serialize_message

        from rover_stability.results import authentication as auth

        m = self._margin_cls()
        m.header.stamp = self.node.get_clock().now().to_msg()
        m.level, m.margin_min_per_weight, m.min_edge_name = 0, 0.2, "rear"
        m.session_id = publication.session_id
        return publication.stamp(auth.trim_to_tail(serialize_message(m), publication.session_id))

    def outputs(self, start: float, end: float = float("inf")) -> list[tuple[float, float]]:
        with self.lock:
            return [o for o in self.out if start <= o[0] < end]

    def states_between(self, start: float, end: float = float("inf")) -> list[Any]:
        with self.lock:
            return [s for t, s in self.states if start <= t < end]

    def sessions(self) -> list[int]:
        """Session ids in the order they first appeared on /stability/margin."""
        with self.lock:
            return list(dict.fromkeys(s for _, s, _, _ in self.margins))

    def first_margin(self, session: int, known: bool = True) -> float:
        with self.lock:
            return next(t for t, s, _, lvl in self.margins if s == session and (not known or lvl != 3))

    def wait(self, predicate: Any, timeout: float, what: str, *procs: NodeProcess) -> float:
        deadline = time.monotonic() + timeout
        while not predicate():
            for p in procs:
                if not p.alive():
                    pytest.fail(f"a node exited {p.returncode()} while waiting for {what}:\n{log_of(p)}")
            if time.monotonic() > deadline:
                last = self.last_state()
                pytest.fail(f"timed out ({timeout} s) waiting for {what}; sessions {self.sessions()}, state "
                            f"{None if last is None else (last.action_name, last.reason)}\n"
                            + "\n".join(log_of(p) for p in procs))
            time.sleep(0.01)
        return time.monotonic()

    def last_state(self) -> Any:
        with self.lock:
            return self.states[-1][1] if self.states else None

    def close(self) -> None:
        self._running = False
        self._thread.join(timeout=2)
        self.spinner.stop(2)
        self.executor.shutdown()
        self.node.destroy_node()


@pytest.fixture
def rig(rclpy_context: Any) -> Iterator[Rig]:
    r = Rig(rclpy_context)
    yield r
    r.close()


def restamped(src: Path, dst: Path, offset_ns: int) -> Path:
    """A copy of an input bag with every header stamp and log time moved by offset_ns (rosbags)."""
    from rosbags.rosbag2 import Reader, StoragePlugin, Writer

    from rover_stability.bag.typestore import typestore

    store = typestore()
    time_cls = store.types["builtin_interfaces/msg/Time"]
    with Reader(src) as reader, Writer(dst, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {c.id: writer.add_connection(c.topic, c.msgtype, typestore=store) for c in reader.connections}
        for c, t, raw in reader.messages():
            msg = store.deserialize_cdr(raw, c.msgtype)
            ns = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec + offset_ns
            msg.header.stamp = time_cls(sec=ns // 10**9, nanosec=ns % 10**9)
            writer.write(conns[c.id], t + offset_ns, store.serialize_cdr(msg, c.msgtype))
    return dst


@pytest.fixture(scope="module")
def ok_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """case04_test3 0-10 s at 20 Hz (every cycle OK, by evaluate; 10 s at --rate 1), stamped from
    2 minutes in the future: the supervisor's age check by stamp does not stop these margins (as
    it would a recording's old stamps), so only trust decides."""
    root = tmp_path_factory.mktemp("trust_bag")
    generate_bags(root / "bags", rate_hz=20.0, names=["case04_test3"], start=0.0, end=10.0)
    from rover_stability.bag.bag_io import SCENARIO_EPOCH_NS
    return restamped(root / "bags" / "case04_test3", root / "ok_now", time.time_ns() + 120 * 10**9 - SCENARIO_EPOCH_NS)


def passing(outs: list[tuple[float, float]]) -> list[tuple[float, float]]:
    return [o for o in outs if o[1] != 0.0]


#: Test time: four processes and a 10 s replay make ~20-40 s per variant here, beyond the default
#: selection's budget: these run with `-m "exhaustive or not exhaustive"`; in the default selection
#: test_the_keyed_supervisor_acts_only_on_signed_margins signs and verifies over the wire.
@pytest.mark.parametrize("keyed", [pytest.param(True, id="keyed", marks=pytest.mark.exhaustive),
                                   pytest.param(False, id="unkeyed", marks=pytest.mark.exhaustive)])
def test_a_replay_next_to_the_real_monitor(tmp_path: Path, rig: Rig, ok_bag: Path, ros_env: dict[str, str],
                                           keyed: bool) -> None:
    from rover_stability_msgs.msg import SupervisorState as SS

    key = key_file(tmp_path) if keyed else None
    sup = supervisor(tmp_path, key)
    real = monitor(tmp_path, "real", key)
    replay: subprocess.Popen[str] | None = None
    try:
        rig.imu = False                                   # the real monitor: UNKNOWN (no IMU sample)
        rig.wait(lambda: len(rig.sessions()) == 1 and rig.last_state() is not None
                 and "UNKNOWN" in rig.last_state().reason, 60.0, "the real monitor's UNKNOWN margins", sup, real)
        real_session = rig.sessions()[0]
        replay = subprocess.Popen(cli_command("replay", ok_bag, "--with-node"), env=ros_env,
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        t_replay = rig.wait(lambda: len(rig.sessions()) == 2 and any(
            lvl == 0 for _, s, _, lvl in list(rig.margins) if s == rig.sessions()[1]), 90.0,
            "the replay's OK margins", sup, real)
        replay_session = rig.sessions()[1]
        assert replay_session != real_session
        time.sleep(1.5)
        # both alive: STOP, keyed or not (keyed: refused; unkeyed: two publishers)
        assert passing(rig.outputs(t_replay)) == []
        states = rig.states_between(t_replay)
        assert states and all(s.action == SS.STOP for s in states)
        if keyed:
            assert all("2 publishers" not in s.reason for s in states)
        else:
            assert any("2 publishers alive" in s.reason for s in states), [s.reason for s in states][-3:]
        # the real monitor dies; the replay's OK margins go on
        real.process.send_signal(signal.SIGKILL)                 # type: ignore[union-attr]
        real.process.wait(timeout=10)                            # type: ignore[union-attr]
        t_kill = time.monotonic()
        time.sleep(2.0)
        assert replay.poll() is None, "the replay ended too early"
        ok_after = [t for t, s, _, lvl in list(rig.margins) if s == replay_session and lvl == 0 and t > t_kill]
        assert len(ok_after) > 20
        outs = passing(rig.outputs(t_kill))
        print(f"{'keyed' if keyed else 'unkeyed'}: {len(ok_after)} OK replay margins after the kill, "
              f"{len(outs)} commands passed")
        if keyed:
            assert outs == [], "an unsigned replay moved the keyed supervisor"
            rig.wait(lambda: "auth_code does not verify" in rig.last_state().reason, 3.0,
                     "the refusal in the stale margin's STOP", sup)
            assert all(s.action == SS.STOP for s in rig.states_between(t_kill))
            diag = rig.wait(lambda: bool(rig.diagnostics) and int(rig.diagnostics[-1]["margin refused: auth_code"])
                            > 20, 5.0, "the refusal counter", sup) and rig.diagnostics[-1]
            assert diag["authentication"] == "HMAC-SHA256" and int(diag["margin accepted"]) > 10
            assert int(diag["margin refused: sequence"]) == 0
        else:
            # the threat: a stray monitor's OK margins pass the robot's commands
            assert outs, "expected the unkeyed supervisor to follow the replay"
            print(f"unkeyed: the replay's OK margins passed a command {outs[0][0] - t_kill:.3f} s after the kill")
            assert outs[0][0] - t_kill <= 0.5 + RELEASE_TIME + 0.6
            assert rig.last_state().action == SS.PASS
        assert sup.alive()
    finally:
        if replay is not None and replay.poll() is None:
            replay.send_signal(signal.SIGINT)
            try:
                replay.communicate(timeout=20)
            except subprocess.TimeoutExpired:
                replay.kill()
                replay.communicate()
        real.close()
        sup.close()


def test_the_keyed_supervisor_acts_only_on_signed_margins(tmp_path: Path, rig: Rig) -> None:
    """This test signs OK margins with the key (the wire format the monitor uses): PASS; then
    unsigned ones of another session, stamped now: STOP once margin_timeout passed, the refusal
    named, counted; then signed ones of a new session, newer: PASS again after release_time."""
    from rover_stability.results import authentication as auth
    from rover_stability_msgs.msg import SupervisorState as SS

    path = key_file(tmp_path)
    key = auth.read_key_file(path)
    sup = supervisor(tmp_path, path)
    try:
        rig.inputs = False
        rig.publish_margins(auth.Publication(key))
        rig.wait(lambda: rig.last_state() is not None and rig.last_state().action == SS.PASS, 30.0,
                 "PASS on signed OK margins", sup)
        t_pass = time.monotonic()          # the commands after the PASS state pass (the next one on)
        rig.wait(lambda: bool(passing(rig.outputs(t_pass))), 2.0, "a command passed after PASS", sup)
        rig.publish_margins(auth.Publication(None))                # unsigned: anyone on the domain
        t_unsigned = time.monotonic()
        rig.wait(lambda: "auth_code does not verify" in rig.last_state().reason, 2.0, "the refusal", sup)
        time.sleep(0.5)
        assert rig.last_state().action == SS.STOP
        assert passing(rig.outputs(t_unsigned + SUPERVISOR["margin_timeout"] + 0.1)) == []
        rig.publish_margins(auth.Publication(key))                 # a restarted monitor: new session
        t_signed = time.monotonic()
        t_pass = rig.wait(lambda: rig.last_state().action == SS.PASS, RELEASE_TIME + 2.0, "PASS again", sup)
        assert RELEASE_TIME - 0.05 <= t_pass - t_signed <= RELEASE_TIME + 1.0
        diag = rig.wait(lambda: bool(rig.diagnostics) and int(rig.diagnostics[-1]["margin session changes"]) >= 1,
                        3.0, "the counters", sup) and rig.diagnostics[-1]
        assert int(diag["margin refused: auth_code"]) >= 10 and int(diag["margin accepted"]) >= 20, diag
        assert log_of(sup, 10**6).count("auth_key_file is not set") == 0
    finally:
        sup.close()


#: ~10-12 s per variant here (two monitor start-ups): with `-m "exhaustive or not exhaustive"`.
@pytest.mark.parametrize("keyed", [pytest.param(True, id="keyed", marks=pytest.mark.exhaustive),
                                   pytest.param(False, id="unkeyed", marks=pytest.mark.exhaustive)])
def test_respawned_monitor_passes_again_within_release_time(tmp_path: Path, rig: Rig, keyed: bool) -> None:
    from rover_stability_msgs.msg import SupervisorState as SS

    key = key_file(tmp_path) if keyed else None
    sup = supervisor(tmp_path, key)
    first = monitor(tmp_path, "first", key)
    second: NodeProcess | None = None
    try:
        rig.wait(lambda: rig.last_state() is not None and rig.last_state().action == SS.PASS, 60.0,
                 "PASS on the first monitor's OK margins", sup, first)
        old = rig.sessions()
        first.process.send_signal(signal.SIGKILL)               # type: ignore[union-attr]
        first.process.wait(timeout=10)                          # type: ignore[union-attr]
        t_kill = time.monotonic()
        rig.wait(lambda: rig.last_state().action == SS.STOP, 2.0, "STOP once the margin is stale", sup)
        second = monitor(tmp_path, "second", key)
        rig.wait(lambda: len(rig.sessions()) > len(old), 60.0, "the second monitor's margins", sup, second)
        new = rig.sessions()[-1]
        t_first = rig.wait(lambda: any(s == new and lvl != 3 for _, s, _, lvl in list(rig.margins)), 10.0,
                           "a known margin of the second monitor", sup, second)
        t_first = rig.first_margin(new)
        t_pass = rig.wait(lambda: rig.last_state().action == SS.PASS, RELEASE_TIME + 3.0,
                          "PASS on the second monitor", sup, second)
        print(f"respawn ({'keyed' if keyed else 'unkeyed'}): PASS {t_pass - t_first:.3f} s after the new monitor's "
              f"first known margin, {t_pass - t_kill:.2f} s after the kill")
        assert t_pass - t_first <= RELEASE_TIME + 1.0, (t_pass - t_first, rig.last_state().reason)
        assert passing(rig.outputs(t_first, t_first + RELEASE_TIME - 0.05)) == []     # the debounce holds
        # the graph still lists the killed monitor's publisher (its participant lease is 20 s)
        assert time.monotonic() - t_kill < 20.0
        if keyed:
            rig.wait(lambda: bool(rig.diagnostics) and int(rig.diagnostics[-1]["margin session changes"]) >= 1,
                     3.0, "the session change in /diagnostics", sup)
        for proc in (sup, first, second):                # one startup warning without a key, none with
            assert log_of(proc, 10**6).count("auth_key_file is not set") == (0 if keyed else 1), log_of(proc)
    finally:
        for p in (second, first, sup):
            if p is not None:
                p.close()


@pytest.mark.parametrize("module", ["rover_stability.ros.node", "rover_stability.ros.supervisor_node"],
                         ids=["monitor", "supervisor"])
def test_a_key_file_others_may_read_is_refused_at_startup(tmp_path: Path, module: str) -> None:
    """mode & 0o077 != 0: exit code 2 like any bad parameter, the message naming the parameter
    and the fix; no key: one warning that anyone may publish the margin."""
    key = key_file(tmp_path)
    key.chmod(0o640)
    log = tmp_path / "bad.log"
    proc = NodeProcess(None, {"auth_key_file": str(key)}, log_path=log, module=module).start()
    assert proc.process is not None and proc.process.wait(timeout=60) == 2
    text = log.read_text()
    assert "parameter 'auth_key_file'" in text and "mode 0640" in text and "chmod 600" in text, text
    proc.close()
