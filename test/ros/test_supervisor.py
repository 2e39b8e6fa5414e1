"""The stability_supervisor node over real DDS: the supervisor runs as a child process; this test
process publishes a scripted margin stream and cmd_vel at 50 Hz, and records the governed
cmd_vel, the state, the lock. One supervisor process serves the whole script (issue 14 item 4):
OK -> WARN -> ALARM -> UNKNOWN -> silent -> OK, cmd_vel stopping, the latched state for a late
subscriber, the lock heartbeat, enable/disable, and a second margin publisher."""
from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from conftest import unique_name

from rover_stability.ros.node_process import NodeProcess

PERIOD = 0.02                    # cmd_vel and margins at 50 Hz
RELEASE_TIME = 0.5
SLACK = 0.03                     # DDS delivery and scheduling on a shared 2-core VM (two test workers)
PARAMS = {"release_time": RELEASE_TIME, "release_ramp": 0.1, "margin_timeout": 0.2, "stop_publish_rate": 20.0,
          "lock_publish_rate": 10.0, "level_warn": 0.05, "level_alarm": 0.02, "slow_scale_min": 0.3}


class Script:
    """The test's graph side: margin and cmd_vel publishers (a 50 Hz thread), recorders."""

    def __init__(self, context: Any, prefix: str, monitor_name: str) -> None:
        import rclpy
        from geometry_msgs.msg import TwistStamped
        from rclpy.executors import SingleThreadedExecutor
        from std_msgs.msg import Bool

        from rover_stability.ros.qos import STATE_QOS, reliable_qos
        from rover_stability.ros.spinner import BackgroundSpinner

        MONITOR_QOS = monitor_qos()
        from rover_stability_msgs.msg import StabilityMargin, SupervisorState

        self.context, self.prefix = context, prefix
        self.node = rclpy.create_node(monitor_name, context=context)       # the trusted margin publisher
        self.io = rclpy.create_node(unique_name("sup_driver"), context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.io)
        # what the monitor offers (results/qos.state_qos): the supervisor requests a liveliness lease
        self.margin_pub = self.node.create_publisher(StabilityMargin, f"{prefix}/margin", MONITOR_QOS)
        self.cmd_pub = self.io.create_publisher(TwistStamped, f"{prefix}/cmd_vel_in", reliable_qos(10))
        self.out: list[tuple[float, float, float]] = []          # (arrival, vx, wz)
        self.states: list[tuple[float, Any]] = []
        self.locks: list[tuple[float, bool]] = []
        self.lock = threading.Lock()
        self.subs = [
            self.io.create_subscription(TwistStamped, f"{prefix}/cmd_vel", self._on_out, reliable_qos(100)),
            self.io.create_subscription(SupervisorState, f"/{prefix.strip('/')}_supervisor/state",
                                        lambda m: self._rec(self.states, m), STATE_QOS),
            self.io.create_subscription(Bool, f"{prefix}/lock", lambda m: self._rec(self.locks, m.data),
                                        reliable_qos(100)),
        ]
        self.margin: tuple[int, float] | None = None               # (level, value) published at 50 Hz
        self.cmd_on = True
        self.cmd = (0.5, 0.2)
        self.published: list[tuple[float, str, Any]] = []          # (time, kind, value)
        self._running = True
        self.spinner = BackgroundSpinner(self.executor, "sup_spin")
        self._thread = threading.Thread(target=self._publish_loop, daemon=True)
        self._thread.start()
        self._stamp_cls = StabilityMargin

    def _rec(self, into: list[Any], value: Any) -> None:
        with self.lock:
            into.append((time.monotonic(), value))

    def _on_out(self, msg: Any) -> None:
        with self.lock:
            self.out.append((time.monotonic(), msg.twist.linear.x, msg.twist.angular.z))

    def margin_msg(self, level: int, value: float) -> Any:
        m = self._stamp_cls()
        m.header.stamp = self.node.get_clock().now().to_msg()
        m.level = level
        m.margin_min_per_weight = value
        m.min_edge_name = "REAR" if math.isfinite(value) else ""
        return m

    def _publish_loop(self) -> None:
        from geometry_msgs.msg import TwistStamped

        next_t = time.monotonic()
        while self._running:
            now = time.monotonic()
            margin = self.margin
            if margin is not None:
                self.margin_pub.publish(self.margin_msg(*margin))
                self.published.append((now, "margin", margin))
            if self.cmd_on:
                c = TwistStamped()
                c.header.stamp = self.io.get_clock().now().to_msg()
                c.twist.linear.x, c.twist.angular.z = self.cmd
                self.cmd_pub.publish(c)
                self.published.append((now, "cmd", self.cmd))
            next_t += PERIOD
            time.sleep(max(0.0, next_t - time.monotonic()))

    def set_margin(self, level: int | None, value: float = math.nan) -> float:
        """Change the margin stream (None: silent); returns the time of the change."""
        self.margin = None if level is None else (level, value)
        return time.monotonic()

    def first_published(self, since: float, kind: str) -> float:
        return next(t for t, k, _ in list(self.published) if k == kind and t >= since)

    def outputs(self, start: float, end: float = math.inf) -> list[tuple[float, float, float]]:
        with self.lock:
            return [o for o in self.out if start <= o[0] < end]

    def last_state(self) -> Any:
        with self.lock:
            return self.states[-1][1] if self.states else None

    def wait(self, predicate: Callable[[], bool], timeout: float, what: str, proc: NodeProcess) -> None:
        deadline = time.monotonic() + timeout
        while not predicate():
            if not proc.alive():
                pytest.fail(f"stability_supervisor exited {proc.returncode()}:\n{proc.log_tail(40)}")
            if time.monotonic() > deadline:
                pytest.fail(f"timed out waiting for {what}\n{proc.log_tail(40)}")
            time.sleep(0.01)

    def close(self) -> None:
        self._running = False
        self._thread.join(timeout=2)
        self.spinner.stop(2)
        self.executor.shutdown()
        self.node.destroy_node()
        self.io.destroy_node()


def monitor_qos() -> Any:
    from rover_stability.results.qos import state_qos
    from rover_stability.ros.qos import to_rclpy

    return to_rclpy(state_qos(0.5))


def supervisor_process(tmp_path: Path, prefix: str, monitor_name: str, **params: Any) -> NodeProcess:
    name = f"{prefix.strip('/')}_supervisor"
    proc = NodeProcess(None, {**PARAMS, "margin_publisher": monitor_name, **params}, log_path=tmp_path / "sup.log",
                       module="rover_stability.ros.supervisor_node")
    proc.command += ["-r", f"__node:={name}", "-p", f"cmd_vel_in_topic:={prefix}/cmd_vel_in",
                     "-p", f"cmd_vel_out_topic:={prefix}/cmd_vel", "-p", f"margin_topic:={prefix}/margin",
                     "-p", f"limits_topic:={prefix}/acceleration_limits", "-p", f"lock_topic:={prefix}/lock"]
    return proc.start()


@pytest.fixture
def script(tmp_path: Path, rclpy_context: Any) -> Iterator[tuple[Script, NodeProcess]]:
    prefix = "/" + unique_name("sup")
    monitor_name = unique_name("scripted_monitor")
    proc = supervisor_process(tmp_path, prefix, monitor_name)
    s = Script(rclpy_context, prefix, monitor_name)
    try:
        # handshake: the supervisor's endpoints matched ours and its latched state arrived
        s.wait(lambda: s.cmd_pub.get_subscription_count() >= 1 and s.margin_pub.get_subscription_count() >= 1
               and all(sub.get_publisher_count() >= 1 for sub in s.subs) and s.last_state() is not None,
               30.0, "the supervisor's endpoints", proc)
        yield s, proc
    finally:
        s.close()
        proc.close()


def zeros(outs: list[tuple[float, float, float]]) -> list[bool]:
    return [vx == 0.0 and wz == 0.0 for _, vx, wz in outs]


def test_scripted_margin_stream(script: tuple[Script, NodeProcess]) -> None:
    from rover_stability_msgs.msg import StabilityMargin as SM
    from rover_stability_msgs.msg import SupervisorState as SS

    s, proc = script
    # STOP before any margin (or while DDS has not yet told the supervisor our node's name)
    first = s.last_state()
    assert first.action == SS.STOP and ("no margin" in first.reason or "_NODE_NAME_UNKNOWN_" in first.reason), \
        first.reason

    # OK: released after release_time, then the command passes unchanged (no false stop)
    t_ok = s.set_margin(SM.OK, 0.2)
    time.sleep(1.6)
    # once the ramp is through, every command passes; the ramp ends within release_time +
    # release_ramp of the margin (plus scheduling: a process on this loaded VM may wait 0.2 s)
    since_ok = s.outputs(t_ok, time.monotonic())
    t_passing = next(o[0] for o in since_ok if o[1:] == (0.5, 0.2))
    assert t_passing - s.first_published(t_ok, "margin") <= RELEASE_TIME + 0.1 + 2 * PERIOD + 0.25
    outs = s.outputs(t_passing, time.monotonic())
    assert len(outs) > 30 and all(o[1:] == (0.5, 0.2) for o in outs), outs[:5]
    first = next(o for o in s.outputs(t_ok) if o[1] != 0.0)
    assert RELEASE_TIME - SLACK <= first[0] - s.first_published(t_ok, "margin") <= RELEASE_TIME + PERIOD + SLACK
    locks = [v for t, v in s.locks if t > t_passing]
    assert 6 <= len(locks) <= 16 and not any(locks)                   # 10 Hz heartbeat, unlocked

    # WARN: scaled by the ramp of margin_min/W
    t_warn = s.set_margin(SM.WARN, 0.035)
    time.sleep(0.5)
    scale = 0.3 + 0.7 * (0.035 - 0.02) / 0.03
    outs = s.outputs(t_warn + 2 * PERIOD + SLACK, time.monotonic())
    assert outs and all(o[1] == pytest.approx(0.5 * scale) and o[2] == pytest.approx(0.2 * scale) for o in outs)
    assert s.last_state().action == SS.SLOW

    # ALARM, UNKNOWN, silent: zero at once and only zero, also when cmd_vel stops
    t_alarm = s.set_margin(SM.ALARM, 0.01)
    time.sleep(0.5)
    s.set_margin(SM.UNKNOWN)
    time.sleep(0.4)
    t_silent = s.set_margin(None)
    time.sleep(0.2)
    s.cmd_on = False
    t_cmd_off = time.monotonic()
    time.sleep(0.5)
    t_cmd_on = time.monotonic()
    s.cmd_on = True
    time.sleep(0.2)
    first_zero = next(o for o in s.outputs(t_alarm) if o[1] == 0.0 and o[2] == 0.0)
    assert first_zero[0] - t_alarm <= PERIOD + SLACK
    stopped = s.outputs(first_zero[0], time.monotonic())
    assert stopped and all(zeros(stopped)), "a non-zero command while ALARM, UNKNOWN or stale"
    during_silence = s.outputs(t_cmd_off + 0.1, t_cmd_on)
    assert len(during_silence) >= 0.4 * 20 * 0.6                        # stop_publish_rate 20 Hz
    assert s.last_state().action == SS.STOP and "stale" in s.last_state().reason
    locks = [v for t, v in s.locks if t_alarm + 0.15 < t < time.monotonic()]
    assert len(locks) >= 8 and all(locks)
    assert t_silent > t_alarm

    # OK again: resume after release_time (± one period)
    t_ok2 = s.set_margin(SM.OK, 0.2)
    time.sleep(RELEASE_TIME + 0.4)
    resumed = next(o for o in s.outputs(t_ok2) if o[1] != 0.0)
    # release_time after the first OK margin, at the next command (one input period)
    assert RELEASE_TIME - SLACK <= resumed[0] - s.first_published(t_ok2, "margin") <= RELEASE_TIME + PERIOD + SLACK
    assert s.last_state().action == SS.PASS

    # a late subscriber gets the current state at once (TRANSIENT_LOCAL depth 1)
    from rover_stability.ros.qos import STATE_QOS
    late: list[Any] = []
    sub = s.io.create_subscription(SS, f"/{s.prefix.strip('/')}_supervisor/state", late.append, STATE_QOS)
    s.wait(lambda: bool(late), 5.0, "the latched state", proc)
    assert late[0].action == SS.PASS and late[0].enabled
    s.io.destroy_subscription(sub)

    # disable: pass-through while ALARM, stated in the state; enable: STOP again
    from std_srvs.srv import SetBool
    client = s.io.create_client(SetBool, f"/{s.prefix.strip('/')}_supervisor/enable")
    s.wait(client.service_is_ready, 10.0, "the enable service", proc)

    def call(value: bool) -> None:
        future = client.call_async(SetBool.Request(data=value))
        s.wait(future.done, 5.0, "enable", proc)
        assert future.result().success

    call(False)
    t_off = s.set_margin(SM.ALARM, 0.01)
    time.sleep(0.4)
    outs = s.outputs(t_off + 2 * PERIOD + SLACK, time.monotonic())
    assert outs and all(o[1:] == (0.5, 0.2) for o in outs)
    assert not s.last_state().enabled and s.last_state().action == SS.PASS
    call(True)
    t_on = time.monotonic()
    time.sleep(0.3)
    outs = s.outputs(t_on + PERIOD + SLACK, time.monotonic())
    assert outs and all(zeros(outs)) and s.last_state().enabled and s.last_state().action == SS.STOP

    # trust: a second publisher of OK margins joins: STOP, the reason names it
    s.set_margin(SM.OK, 0.2)
    time.sleep(RELEASE_TIME + 0.4)
    assert s.last_state().action == SS.PASS
    import rclpy
    MONITOR_QOS = monitor_qos()
    stray = rclpy.create_node(unique_name("stray_monitor"), context=s.context)
    stray_pub = stray.create_publisher(SM, f"{s.prefix}/margin", MONITOR_QOS)       # a second monitor
    t_stray = time.monotonic()
    try:
        stray_pub.publish(s.margin_msg(SM.OK, 0.3))
        s.wait(lambda: s.last_state().action == SS.STOP, 5.0, "STOP on a second margin publisher", proc)
        state = s.last_state()
        assert stray.get_name() in state.reason and "2 publishers" in state.reason
        time.sleep(0.2)
        assert all(zeros(s.outputs(time.monotonic() - 0.15, time.monotonic())))
        assert time.monotonic() - t_stray < 5.0
    finally:
        stray.destroy_node()
    assert proc.alive()


@pytest.mark.parametrize("param,value", [("slow_scale_min", "1.5"), ("level_alarm", "0.2"), ("envelope_safety", "0.0")])
def test_bad_startup_parameter_exits_naming_it(tmp_path: Path, param: str, value: str) -> None:
    proc = NodeProcess(None, None, log_path=tmp_path / "bad.log", module="rover_stability.ros.supervisor_node")
    proc.command += ["-p", f"{param}:={value}"]
    proc.start()
    assert proc.process is not None
    assert proc.process.wait(timeout=30) == 2
    assert f"parameter '{param}'" in (tmp_path / "bad.log").read_text()
    proc.close()
