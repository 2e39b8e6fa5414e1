"""The ``stability_supervisor`` node (console script ``stability_supervisor``): a cmd_vel governor
between a teleop / Nav2 and the base controller, acting on the monitor's margin.

A lifecycle node that configures and activates itself (``autostart``) like the monitor. The
logic is :class:`rover_stability.supervisor.governor.Governor`; this module only converts
messages at the edge and publishes the decisions.

* In: ``cmd_vel_in_topic`` (TwistStamped, or Twist with ``stamped`` false; RELIABLE, depth 10),
  ``margin_topic`` (StabilityMargin) and ``limits_topic`` (AccelerationLimits), both
  RELIABLE + TRANSIENT_LOCAL depth 1 (a latched state arrives at once).
* Out: ``cmd_vel_out_topic`` (the same type): one governed command per input command, and
  zero commands at ``stop_publish_rate`` while STOP and the input is silent (a zero is also sent
  at once when a margin turns the action to STOP); ``~/state`` (SupervisorState, RELIABLE +
  TRANSIENT_LOCAL depth 1, on every change and every ``state_period``); ``lock_topic``
  (std_msgs/Bool, true while STOP, at ``lock_publish_rate``: a heartbeat for a twist_mux lock);
  /diagnostics every ``state_period``.
* ``~/enable`` (std_srvs/SetBool): false = pass-through (stated in the state), true = governed
  again (from STOP until the margin releases it).
* Trust with ``auth_key_file``: both state topics are subscribed raw (the bytes as received) and a
  message is acted on only when supervisor/trust.TrustGate accepts it (its HMAC-SHA256 verifies,
  newer than the last accepted by sequence or, of a new session, by stamp); a refused one is no
  message (STOP after margin_timeout, the refusal in the reason; counters in /diagnostics). The
  publishers do not decide trust then.
* Trust without a key (one startup warning): the publishers of ``margin_topic`` are checked at
  ``lock_publish_rate``; more than one whose liveliness is not lost (the monitor offers AUTOMATIC
  liveliness with a lease; the margin subscription's liveliness events count the lost ones, so a
  killed monitor's publisher, still listed by the DDS graph for its 20 s participant lease, is not
  counted), or one whose node name is not ``margin_publisher`` (empty: any), is a STOP naming them.
"""
from __future__ import annotations

import math
import sys
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Twist as TwistMsg
from geometry_msgs.msg import TwistStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.event_handler import (
    QoSLivelinessChangedInfo,
    QoSRequestedIncompatibleQoSInfo,
    SubscriptionEventCallbacks,
)
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
)
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.qos import qos_policy_name_from_kind
from rclpy.serialization import deserialize_message
from std_msgs.msg import Bool, Header
from std_srvs.srv import SetBool

from rover_stability.pipeline import stamps
from rover_stability.pipeline.monitor_settings import ParameterValueError
from rover_stability.results import authentication as auth
from rover_stability.results.qos import state_qos
from rover_stability.ros.conversions import stamp_ns_of, time_msg
from rover_stability.ros.diagnostics import WarningThrottle
from rover_stability.ros.parameters import descriptor
from rover_stability.ros.qos import STATE_QOS, reliable_qos, to_rclpy
from rover_stability.ros.spinner import run_lifecycle_node
from rover_stability.supervisor.governor import (
    Action,
    Decision,
    Governor,
    Limits,
    Margin,
    Twist,
)
from rover_stability.supervisor.settings import SPECS, SupervisorSettings, settings_from_values
from rover_stability.supervisor.trust import Refusal, TrustGate
from rover_stability_msgs.msg import (
    AccelerationLimits,
    StabilityMargin,
    SupervisorState,
)

NODE_NAME = "stability_supervisor"
_DIAG_LEVEL = {Action.PASS: DiagnosticStatus.OK, Action.SLOW: DiagnosticStatus.WARN,
               Action.LIMIT: DiagnosticStatus.WARN, Action.STOP: DiagnosticStatus.ERROR}


def stamp_seconds(stamp: Any) -> float:
    """builtin_interfaces/Time -> s (pipeline/stamps.py)."""
    return stamps.seconds(stamp_ns_of(stamp))


def seconds_to_stamp(t: float) -> Any:
    """s -> builtin_interfaces/Time (pipeline/stamps.py)."""
    return time_msg(stamps.ns_from_seconds(t))


class StartupError(RuntimeError):
    """A bad parameter value at start (the message names it)."""


def twist_of(msg: Any) -> Twist:
    t = msg.twist if isinstance(msg, TwistStamped) else msg
    return Twist((t.linear.x, t.linear.y, t.linear.z), (t.angular.x, t.angular.y, t.angular.z))


def fill_twist(msg: TwistMsg, twist: Twist) -> TwistMsg:
    msg.linear.x, msg.linear.y, msg.linear.z = (float(v) for v in twist.linear)
    msg.angular.x, msg.angular.y, msg.angular.z = (float(v) for v in twist.angular)
    return msg


def margin_of(msg: StabilityMargin, arrival: float) -> Margin:
    return Margin(stamp=stamp_seconds(msg.header.stamp), arrival=arrival, level=int(msg.level),
                  margin_min_per_weight=float(msg.margin_min_per_weight), edge=msg.min_edge_name, reason=msg.reason)


def limits_of(msg: AccelerationLimits, arrival: float) -> Limits:
    return Limits(stamp=stamp_seconds(msg.header.stamp), arrival=arrival, ax_min=msg.ax_min, ax_max=msg.ax_max,
                  ay_min=msg.ay_min, ay_max=msg.ay_max, ax_min_edge=msg.ax_min_edge, ax_max_edge=msg.ax_max_edge,
                  ay_min_edge=msg.ay_min_edge, ay_max_edge=msg.ay_max_edge, measured_x=msg.measured.x,
                  measured_y=msg.measured.y, dmargin_dax=msg.dmargin_dax, dmargin_day=msg.dmargin_day)


def state_msg(d: Decision, now: float) -> SupervisorState:
    m = SupervisorState()
    m.header.stamp = seconds_to_stamp(now)
    m.action, m.action_name, m.enabled, m.scale = int(d.action), d.action.name, d.enabled, float(d.scale)
    m.accel_min, m.accel_max = (float(v) for v in d.accel_limits)
    m.lateral_min, m.lateral_max = (float(v) for v in d.lateral_limits)
    m.limited, m.limiting_edge, m.reason = d.limited, d.limiting_edge, d.reason
    if math.isfinite(d.margin_stamp):
        m.margin_stamp = seconds_to_stamp(d.margin_stamp)
    m.margin_level, m.margin_min_per_weight = int(d.margin_level), float(d.margin_min_per_weight)
    return m


class StabilitySupervisor(LifecycleNode):
    """The supervisor node (see the module docstring)."""

    def __init__(self, node_name: str = NODE_NAME, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self._throttles: dict[str, WarningThrottle] = {}
        for spec in SPECS:
            try:
                self.declare_parameter(spec.name, spec.default, descriptor(spec))
            except (InvalidParameterTypeException, InvalidParameterValueException) as exc:
                raise StartupError(f"parameter '{spec.name}': {exc}") from None
        try:
            self.settings: SupervisorSettings = settings_from_values(self._values())
        except ParameterValueError as exc:
            raise StartupError(str(exc)) from None
        try:
            key = auth.key_of_parameter(self.settings["auth_key_file"])
        except auth.KeyFileError as exc:
            raise StartupError(str(ParameterValueError("auth_key_file", str(exc)))) from None
        if key is None:
            self.get_logger().warning(auth.UNKEYED_WARNING)
        #: one acceptance gate per authenticated topic (margin, limits); empty without a key
        self._gates: dict[str, TrustGate] = {} if key is None else {
            "margin": TrustGate(key, "margin"), "limits": TrustGate(key, "acceleration limits")}
        self._lost_publishers = 0          # matched margin publishers whose liveliness is lost (events)
        self._alive_publishers: int | None = None
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.governor = Governor(self.settings.governor)
        self._endpoints: list[Any] = []
        self._pub_cmd: Any = None
        self._pub_state: Any = None
        self._pub_lock: Any = None
        self._pub_diag: Any = None
        self._active = False
        self._last_input = -math.inf
        self._last_state: tuple[object, ...] | None = None
        self._decision: Decision | None = None
        self._timers: list[Any] = []
        self._cmd_type: type = TwistStamped

    def _values(self) -> dict[str, Any]:
        return {s.name: self.get_parameter(s.name).value for s in SPECS}

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        values = self._values()
        values.update({p.name: p.value for p in params if p.name in values})
        try:
            settings = settings_from_values(values)
        except ParameterValueError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self.settings = settings
        self.governor.config = settings.governor
        return SetParametersResult(successful=True)

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    # --- lifecycle ----------------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        s = self.settings
        cmd_type = TwistStamped if s["stamped"] else TwistMsg
        self._cmd_type = cmd_type
        self._pub_cmd = self.create_lifecycle_publisher(cmd_type, s["cmd_vel_out_topic"], reliable_qos(10))
        self._pub_state = self.create_lifecycle_publisher(SupervisorState, "~/state", STATE_QOS)
        self._pub_lock = self.create_lifecycle_publisher(Bool, s["lock_topic"], reliable_qos(10))
        self._pub_diag = self.create_lifecycle_publisher(DiagnosticArray, "/diagnostics", reliable_qos(10))
        self._endpoints = [
            self.create_subscription(cmd_type, s["cmd_vel_in_topic"], self._on_cmd, reliable_qos(10)),
            self.create_subscription(StabilityMargin, s["margin_topic"], self._on_margin_bytes,
                                     to_rclpy(state_qos(s["liveliness_lease"])),
                                     event_callbacks=SubscriptionEventCallbacks(
                                         liveliness=self._on_liveliness, incompatible_qos=self._on_incompatible),
                                     raw=True),
            self.create_subscription(AccelerationLimits, s["limits_topic"], self._on_limits_bytes, STATE_QOS,
                                     raw=True),
            self.create_service(SetBool, "~/enable", self._on_enable),
        ]
        self.get_logger().info(f"configured: {s['cmd_vel_in_topic']} -> {s['cmd_vel_out_topic']} "
                               f"({cmd_type.__name__}), margin {s['margin_topic']}")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        ret = super().on_activate(state)
        s = self.settings
        self._timers = [self.create_timer(1.0 / s["stop_publish_rate"], self._on_stop_timer),
                        self.create_timer(1.0 / s["lock_publish_rate"], self._on_lock_timer),
                        self.create_timer(s["state_period"], self._on_state_timer)]
        self._active = True
        self._cycle(None)
        self.get_logger().info("active")
        return ret

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._active = False
        for t in self._timers:
            self.destroy_timer(t)
        self._timers = []
        return super().on_deactivate(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._active = False
        return TransitionCallbackReturn.SUCCESS

    # --- inputs ------------------------------------------------------------------------------------
    def _on_cmd(self, msg: Any) -> None:
        if not self._active:
            return
        self._last_input = self._now()
        self._cycle(msg)

    def _accepted(self, gate_key: str, data: bytes, cls: type) -> Any:
        """The message of the bytes as received, or None when refused (supervisor/trust.py, with a
        key) or not deserializable; a refused margin is reported to the governor (no margin)."""
        gate = self._gates.get(gate_key)
        if gate is not None:
            verdict = gate.check(data)
            if not verdict.accepted:
                self._warn("refused", 2.0, verdict.reason)
                if gate_key == "margin":
                    self.governor.on_refused(verdict.reason)
                return None
            if verdict.reason:
                self.get_logger().info(f"{gate.what}: {verdict.reason}")
        try:
            return deserialize_message(data, cls)
        except Exception as exc:  # noqa: BLE001 - bad bytes from any participant must not end the node
            self._warn("malformed", 2.0, f"{gate_key}: not a {cls.__name__}: {exc}")
            if gate is not None:
                gate.refused[Refusal.MALFORMED] += 1
            return None

    def _on_margin_bytes(self, data: bytes) -> None:
        msg = self._accepted("margin", data, StabilityMargin)
        if msg is not None:
            self._on_margin(msg)

    def _on_limits_bytes(self, data: bytes) -> None:
        msg = self._accepted("limits", data, AccelerationLimits)
        if msg is not None:
            self._on_limits(msg)

    def _on_liveliness(self, info: QoSLivelinessChangedInfo) -> None:
        self._alive_publishers = int(info.alive_count)
        self._lost_publishers = int(info.not_alive_count)

    def _on_incompatible(self, info: QoSRequestedIncompatibleQoSInfo) -> None:
        if self._throttles.setdefault("incompatible", WarningThrottle(5.0)).due("incompatible"):
            self.get_logger().error(
                f"a publisher on {self.settings['margin_topic']} offers an incompatible QoS (policy "
                f"{qos_policy_name_from_kind(info.last_policy_kind)}): it is not heard; a margin publisher must "
                f"offer RELIABLE, TRANSIENT_LOCAL and a liveliness lease of at most liveliness_lease = "
                f"{self.settings['liveliness_lease']:g} s (the monitor's liveliness_lease)")

    def _warn(self, site: str, period_s: float, text: str) -> None:
        """A warning from call site `site`, at most one per period_s per kind (diagnostics.WarningThrottle,
        asked before rclpy: its throttle_duration_sec costs ~0.8 ms per call, suppressed or not,
        on every refused margin)."""
        throttle = self._throttles.setdefault(site, WarningThrottle(period_s))
        if throttle.due(f"{site}: {WarningThrottle.kind(text)}"):       # per call site and kind of problem
            self.get_logger().warning(text)

    def _on_margin(self, msg: StabilityMargin) -> None:
        was = self._decision.action if self._decision is not None else None
        self.governor.on_margin(margin_of(msg, self._now()))
        if self._active:
            d = self._decide(None)
            if d.action == Action.STOP and was != Action.STOP:
                self._publish_cmd(d, None)           # zero at once, not at the next command
            self._publish_state(d)

    def _on_limits(self, msg: AccelerationLimits) -> None:
        self.governor.on_limits(limits_of(msg, self._now()))

    def _on_enable(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        self.governor.set_enabled(bool(request.data))
        response.success = True
        response.message = "governing cmd_vel" if request.data else "disabled: pass-through"
        self.get_logger().info(response.message)
        if self._active:
            self._publish_state(self._decide(None))
        return response

    # --- cycles ------------------------------------------------------------------------------------
    def _decide(self, msg: Any) -> Decision:
        stamp = None
        if isinstance(msg, TwistStamped) and (msg.header.stamp.sec or msg.header.stamp.nanosec):
            stamp = stamp_seconds(msg.header.stamp)
        d = self.governor.step(self._now(), None if msg is None else twist_of(msg), stamp)
        self._decision = d
        return d

    def _cycle(self, msg: Any) -> None:
        d = self._decide(msg)
        self._publish_cmd(d, msg)
        self._publish_state(d)

    def _on_stop_timer(self) -> None:
        if not self._active:
            return
        d = self._decide(None)
        silent = self._now() - self._last_input > 1.0 / self.settings["stop_publish_rate"]
        if d.action == Action.STOP and silent:
            self._publish_cmd(d, None)
        self._publish_state(d)

    def _on_lock_timer(self) -> None:
        if not self._active:
            return
        self._check_publishers()
        d = self._decision or self._decide(None)
        self._pub_lock.publish(Bool(data=bool(d.enabled and d.action == Action.STOP)))

    def _on_state_timer(self) -> None:
        if not self._active:
            return
        d = self._decide(None)
        self._publish_state(d, force=True)
        self._publish_diagnostics(d)

    def _check_publishers(self) -> None:
        """Without a key: STOP while more than one margin publisher is alive or one is not named
        margin_publisher. A dead one, listed until its participant's lease ends (its liveliness
        lost: the subscription's not_alive_count), is not counted; its name still is checked, as
        which listed one is dead is not known."""
        if self._gates:
            return                                        # keyed: the auth code decides, not the graph
        s = self.settings
        infos = self.get_publishers_info_by_topic(s["margin_topic"])
        def label(i: Any) -> str:
            return f"{i.node_namespace.rstrip('/')}/{i.node_name}"

        names = sorted(label(i) for i in infos)
        # every listed publisher counts (a new one at once) except those whose liveliness was lost
        alive = max(0, len(infos) - self._lost_publishers)
        wanted = s["margin_publisher"]
        strangers = sorted(label(i) for i in infos if wanted and i.node_name != wanted)
        reason = ""
        if alive > 1:
            reason = f"{alive} publishers alive on {s['margin_topic']}: {', '.join(names)}"
        elif strangers:
            reason = f"untrusted publisher on {s['margin_topic']}: {', '.join(strangers)} (margin_publisher '{wanted}')"
        if reason != self.governor.untrusted:
            if reason:
                self.get_logger().warning(f"STOP: {reason}")
            self.governor.set_untrusted(reason)
            if reason:
                self._publish_cmd(self._decide(None), None)      # zero at once

    # --- outputs -----------------------------------------------------------------------------------
    def _publish_cmd(self, d: Decision, msg: Any) -> None:
        if d.command is None or self._pub_cmd is None:
            return
        if self._cmd_type is TwistStamped:
            out = TwistStamped()
            if msg is not None:
                out.header = msg.header
            else:
                out.header = Header(stamp=self.get_clock().now().to_msg(), frame_id=self.settings["frame_id"])
            fill_twist(out.twist, d.command)
        else:
            out = fill_twist(TwistMsg(), d.command)
        self._pub_cmd.publish(out)

    def _publish_state(self, d: Decision, force: bool = False) -> None:
        key = d.state_key()
        if not force and key == self._last_state:
            return
        self._last_state = key
        self._pub_state.publish(state_msg(d, self._now()))

    def _publish_diagnostics(self, d: Decision) -> None:
        st = DiagnosticStatus(name=f"{NODE_NAME}: governor", hardware_id="rover_stability",
                              level=_DIAG_LEVEL[d.action] if d.enabled else DiagnosticStatus.WARN,
                              message=d.action.name + (f": {d.reason}" if d.reason else ""))
        st.values = [KeyValue(key=k, value=str(v)) for k, v in (
            ("action", d.action.name), ("enabled", d.enabled), ("scale", f"{d.scale:.3f}"),
            ("limiting edge", d.limiting_edge), ("margin_min_per_weight (m)", d.margin_min_per_weight),
            ("untrusted", self.governor.untrusted), *self._trust_values())]
        arr = DiagnosticArray(header=Header(stamp=self.get_clock().now().to_msg()), status=[st])
        self._pub_diag.publish(arr)

    def _trust_values(self) -> list[tuple[str, object]]:
        """/diagnostics keys of trust: authentication, and per gate the accepted and refused counts
        (by Refusal), session changes; without a key the alive margin publishers."""
        if not self._gates:
            return [("authentication", "none: any DDS participant may publish the margin"),
                    ("alive margin publishers", "unknown" if self._alive_publishers is None
                     else self._alive_publishers), ("lost margin publishers", self._lost_publishers)]
        out: list[tuple[str, object]] = [("authentication", "HMAC-SHA256")]
        for gate in self._gates.values():
            out += [(f"{gate.what} accepted", gate.accepted), (f"{gate.what} refused", gate.refused_total),
                    *((f"{gate.what} refused: {r.value}", n) for r, n in gate.refused.items()),
                    (f"{gate.what} session changes", gate.sessions)]
        return out


def main(args: list[str] | None = None) -> int:
    """Entry point of ``stability_supervisor``: run until SIGINT/SIGTERM (exit 0); exit 2 with a
    message naming the parameter for a bad startup value, 1 if configuration fails."""
    return run_lifecycle_node(StabilitySupervisor, name=NODE_NAME, startup_error=StartupError,
                              executor_kind=lambda node: "single_threaded", args=args)


if __name__ == "__main__":
    sys.exit(main())
