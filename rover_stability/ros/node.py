"""The ``stability_monitor`` node (console script ``stability_monitor``).

A managed (lifecycle) node around :class:`rover_stability.pipeline.stability_pipeline.StabilityPipeline`: it converts
messages (conversions.py), feeds the pipeline, and publishes each CycleResult. No physics here.

* Inputs (parameters ``*_topic``): sensor_msgs/JointState, sensor_msgs/Imu (REP 145),
  rover_stability_msgs/TerrainContact; QoS keep-last ``input_depth``, ``input_reliability``
  (default best_effort = sensor-data QoS), volatile.
* Cycle: on every joint state (``cycle_mode`` on_joint_state) or at ``cycle_rate_hz``
  (timer; the cycle uses the latest joint state, which must not be older than joint_timeout).
  With on_joint_state, ``sync_policy`` 'latest' processes a joint state at once; 'stamp' holds it
  (FIFO) until every needed input (terrain, and the IMU when attitude_source or
  acceleration_source is 'imu') has a message stamped at or after it, or ``sync_timeout`` s of
  wall time passed; the node's results then equal StabilityPipeline.run_messages on the same
  messages, whatever the arrival order across topics.
* Outputs, stamped with the joint-state stamp of the inputs, frame ``frame_id``, built by
  conversions.OutputMessages from outputs.py's fields (the mapping evaluate uses too):
  every cycle publishes one StabilityMargin (RELIABLE + TRANSIENT_LOCAL, depth 1: a late
  supervisor gets the current state at once; criterion = the ``criterion`` parameter's name,
  time_to_tip) and, just before it, one AccelerationLimits (the same QoS; NaN when UNKNOWN);
  known cycles also publish NormalForces, UniversalMoment (with the attitude),
  CriticalMoments, the joint torques (sensor_msgs/JointState effort) and StabilityCriteria on
  RELIABLE/VOLATILE topics, before the margin; UNKNOWN cycles publish only the margin (level
  UNKNOWN, reason, NaN margins and time_to_tip). /diagnostics every ``diagnostics_period`` s.
* Lifecycle: ``autostart`` (default true) configures and activates at start; otherwise a manager
  drives it through the standard lifecycle services. Deactivation publishes a last UNKNOWN
  margin ("stability_monitor inactive") so the latched state is not a stale OK.
* Bad input never stops the node: UNKNOWN with the reason, a throttled warning per kind of
  problem, recovery with the next good data. SIGINT/SIGTERM end it cleanly (exit code 0).
"""
from __future__ import annotations

import functools
import re
import sys
from collections.abc import Callable
from typing import Any, Optional

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.impl.rcutils_logger import RcutilsLogger
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Header
from visualization_msgs.msg import MarkerArray

from rover_stability.model.kernel_cache import warm_step
from rover_stability.model.margins import UNKNOWN
from rover_stability.pipeline.cycle_result import CycleResult, unknown_result
from rover_stability.pipeline.input_stage import MessageKind
from rover_stability.pipeline.monitor_settings import (
    NODE_NAME,
    SPECS,
    CycleMode,
    NodeSettings,
    ParameterValueError,
    SyncPolicy,
    settings_from_values,
)
from rover_stability.pipeline.reasons import Reason, ReasonCode
from rover_stability.pipeline.stability_pipeline import StabilityPipeline
from rover_stability.pipeline.stamp_sync import StampSynchronizer
from rover_stability.results import messages as outputs
from rover_stability.results.markers import cycle_markers
from rover_stability.results.qos import MARGIN_QOS, input_qos, output_qos
from rover_stability.ros import conversions as conv
from rover_stability.ros import diagnostics as diag
from rover_stability.ros.markers import MARKERS_TOPIC, marker_array
from rover_stability.ros.parameters import descriptor
from rover_stability.ros.qos import to_rclpy
from rover_stability.ros.spinner import run_lifecycle_node
from rover_stability_msgs.msg import TerrainContact

#: key -> topic: the /stability/* outputs (outputs.OUTPUT_TOPICS, publish order) and /diagnostics.
OUTPUT_TOPICS = {**{key: topic for key, (topic, _) in outputs.OUTPUT_TOPICS.items()}, "diagnostics": "/diagnostics"}
INACTIVE_REASON = Reason(ReasonCode.INACTIVE)


class StartupError(RuntimeError):
    """A bad parameter value at start (the message names it)."""


class StabilityMonitor(LifecycleNode):
    """The stability monitor node (see the module docstring)."""

    def __init__(self, node_name: str = NODE_NAME, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self._declare_parameters()
        try:
            self.settings: NodeSettings = settings_from_values(self._parameter_values())
        except ParameterValueError as exc:
            raise StartupError(str(exc)) from None
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.pipeline: Optional[StabilityPipeline] = None
        self._active = False
        self._pubs: dict[str, Any] = {}
        self._subs: list[Any] = []
        self._timers: list[Any] = []
        self._sync = StampSynchronizer(self.settings["sync_timeout"])
        self._inputs: dict[str, diag.InputStats] = {k: diag.InputStats() for k in MessageKind}
        self._cycles = diag.CycleStats()
        self._loggers: dict[str, RcutilsLogger] = {}
        self._warned_unknown = False
        self._time_jumps_logged = 0
        self._out_msgs: Optional[conv.OutputMessages] = None
        self._marker_result: Optional[CycleResult] = None      # newest cycle not yet drawn

    # --- parameters -------------------------------------------------------------------------------
    def _declare_parameters(self) -> None:
        for spec in SPECS:
            try:
                self.declare_parameter(spec.name, spec.default, descriptor(spec))
            except InvalidParameterTypeException as exc:
                raise StartupError(f"parameter '{spec.name}': wrong type ({exc}); the default is "
                                   f"{spec.default!r}") from None
            except InvalidParameterValueException as exc:
                raise StartupError(f"parameter '{spec.name}': {exc}") from None
        known = {s.name for s in SPECS} | {"use_sim_time"}
        unknown = sorted(n for n in self._parameter_overrides if n not in known and not n.startswith("qos_overrides"))
        if unknown:
            self.get_logger().warning(f"ignoring unknown parameters: {', '.join(unknown)}")

    def _parameter_values(self) -> dict[str, Any]:
        return {s.name: self.get_parameter(s.name).value for s in SPECS}

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        values = self._parameter_values()
        for p in params:
            if p.name in values:
                values[p.name] = p.value
        try:
            settings = settings_from_values(values)
        except ParameterValueError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self.settings = settings
        self._out_msgs = None
        if self.pipeline is not None:
            # the pipeline restarts (estimators, buffers, level monitor) with the new values
            self.pipeline = StabilityPipeline(settings.rover, settings.pipeline)
            self._time_jumps_logged = 0
            self._sync = StampSynchronizer(settings["sync_timeout"])
            self.get_logger().info("parameters changed: pipeline restarted")
        return SetParametersResult(successful=True)

    # --- lifecycle --------------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            self._configure()
        except Exception as exc:  # noqa: BLE001 - rclpy would swallow it without a word
            self.get_logger().error(f"configuration failed: {type(exc).__name__}: {exc}")
            self._release()
            return TransitionCallbackReturn.FAILURE
        return TransitionCallbackReturn.SUCCESS

    def _configure(self) -> None:
        s = self.settings
        self.pipeline = StabilityPipeline(s.rover, s.pipeline)
        self._time_jumps_logged = 0
        # load (or compile) the model's kernel before any endpoint exists: no first cycle waits
        # for it, and a replay or test that waits for the node's topics waits for this too
        try:
            seconds = warm_step(self.pipeline.model)
        except ValueError as exc:  # a rover the thesis scenario does not fit: the first cycle loads it
            self.get_logger().warning(f"model warm-up skipped: {exc}")
        else:
            self.get_logger().info(f"model ready: backend {self.pipeline.model.backend}, "
                                   f"first step {seconds:.2f} s")
        out_qos = to_rclpy(output_qos(s["output_depth"]))
        pub = self.create_lifecycle_publisher
        self._pubs = {key: pub(conv.OUTPUT_CLASSES[key], OUTPUT_TOPICS[key],
                               to_rclpy(MARGIN_QOS) if key in outputs.STATE_KEYS else out_qos)
                      for key in outputs.OUTPUT_TOPICS}
        self._pubs["diagnostics"] = pub(DiagnosticArray, OUTPUT_TOPICS["diagnostics"], out_qos)
        if s["markers_rate_hz"] > 0:
            self._pubs["markers"] = pub(MarkerArray, MARKERS_TOPIC, out_qos)
        in_qos = to_rclpy(input_qos(s["input_reliability"], s["input_depth"]))
        self._subs = [
            self.create_subscription(JointState, s["joint_states_topic"], self._on_joint_state, in_qos),
            self.create_subscription(Imu, s["imu_topic"], self._on_imu, in_qos),
            self.create_subscription(TerrainContact, s["terrain_topic"], self._on_terrain, in_qos),
        ]
        self.get_logger().info(
            f"configured: rover '{s.rover.name}' (g = {s.rover.gravity} m/s^2), attitude from "
            f"{s['attitude_source']}, acceleration from {s['acceleration_source']}, convention "
            f"{s['convention']}, criterion {s.pipeline.criterion_name}, cycle {s['cycle_mode']}, "
            f"sync {s['sync_policy']}")

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        ret = super().on_activate(state)
        s = self.settings
        self._timers = [self.create_timer(s["diagnostics_period"], self._publish_diagnostics)]
        if s["markers_rate_hz"] > 0:
            self._timers.append(self.create_timer(1.0 / s["markers_rate_hz"], self._publish_markers))
        if s["cycle_mode"] == CycleMode.TIMER:
            self._timers.append(self.create_timer(1.0 / s["cycle_rate_hz"], self._on_cycle_timer))
        elif s["sync_policy"] == SyncPolicy.STAMP:
            self._timers.append(self.create_timer(max(0.002, min(0.02, s["sync_timeout"] / 4)), self._drain))
        self._active = True
        self.get_logger().info("active")
        return ret

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._publish_inactive()
        self._active = False
        self._destroy_timers()
        self._sync.clear()
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self._active:
            self._publish_inactive()
        self._active = False
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def _destroy_timers(self) -> None:
        for t in self._timers:
            self.destroy_timer(t)
        self._timers = []

    def _release(self) -> None:
        self._destroy_timers()
        for sub in self._subs:
            self.destroy_subscription(sub)
        for p in self._pubs.values():
            self.destroy_lifecycle_publisher(p)
        self._subs, self._pubs = [], {}
        self.pipeline = None

    # --- inputs -------------------------------------------------------------------------------------
    def _on_joint_state(self, msg: JointState) -> None:
        if not self._active or self.pipeline is None:
            return
        kind, stamp, payload = conv.joint_state_message(msg)
        self._inputs[kind].arrived(stamp)
        s = self.settings
        if s["cycle_mode"] == CycleMode.TIMER:
            self._guard("joint_states", lambda: self._ingest_joint(stamp, payload))
        elif s["sync_policy"] == SyncPolicy.LATEST:
            self._guard("cycle", lambda: self._process(stamp, payload))
        else:
            self._sync.hold(stamp, payload)
            self._drain()

    def _on_imu(self, msg: Imu) -> None:
        self._on_input(conv.imu_message(msg))

    def _on_terrain(self, msg: TerrainContact) -> None:
        self._on_input(conv.terrain_message(msg))

    def _on_input(self, message: conv.Message) -> None:
        if not self._active or self.pipeline is None:
            return
        kind, stamp, payload = message
        pipeline = self.pipeline
        handler = pipeline.on_imu if kind == MessageKind.IMU else pipeline.on_terrain
        problem = self._guard(kind, lambda: handler(stamp, **payload)) or ""
        self._log_time_jump()
        self._inputs[kind].arrived(stamp, problem)
        if problem:
            self._warn(problem, f"bad {kind} message: {problem}")
        if len(self._sync):
            self._drain()

    def _ingest_joint(self, stamp: int, payload: dict[str, Any]) -> str:
        assert self.pipeline is not None
        problem = self.pipeline.on_joint_state(stamp, **payload)
        self._log_time_jump()
        if problem and not problem.startswith("estimating"):
            self._inputs[MessageKind.JOINT_STATES].bad += 1
            self._warn(problem, f"bad joint_states message: {problem}")
        return problem

    def _log_time_jump(self) -> None:
        """Log each jump back in time once (pipeline/time_jump.py; /diagnostics counts them)."""
        jumps = self.pipeline.time_jumps if self.pipeline is not None else None
        if jumps is not None and jumps.count != self._time_jumps_logged and jumps.last is not None:
            self._time_jumps_logged = jumps.count
            self.get_logger().warning(jumps.last.describe())

    def _process(self, stamp: int, payload: dict[str, Any]) -> None:
        assert self.pipeline is not None
        self._ingest_joint(stamp, payload)
        self._publish(self.pipeline.cycle(stamp))

    def _drain(self) -> None:
        """Process held joint states (FIFO) whose inputs have arrived or whose wait timed out."""
        if not self._active or self.pipeline is None:
            return
        pipeline = self.pipeline
        for stamp, payload in self._sync.release(pipeline.latest_stamp, pipeline.required_kinds()):
            self._guard("cycle", functools.partial(self._process, stamp, payload))

    def _on_cycle_timer(self) -> None:
        if not self._active or self.pipeline is None:
            return
        pipeline = self.pipeline
        now = self.get_clock().now().nanoseconds
        self._guard("cycle", lambda: self._publish(pipeline.cycle(now)))

    def _guard(self, what: str, fn: Callable[[], Any]) -> Any:
        """Run fn; an unexpected exception (a bug) is logged and answered with an UNKNOWN margin
        instead of ending the node."""
        try:
            return fn()
        except Exception as exc:  # noqa: BLE001 - the node must not die on input
            reason = f"internal error in {what}: {type(exc).__name__}: {exc}"
            self.get_logger().error(reason, throttle_duration_sec=self.settings["warning_throttle"])
            stamp = self.pipeline.latest_joint_stamp if self.pipeline is not None else None
            if stamp is None:
                stamp = self.get_clock().now().nanoseconds
            if self.pipeline is not None:
                self.pipeline.restart_monitors()
            self._publish(unknown_result(stamp, Reason(ReasonCode.INTERNAL_ERROR,
                                                       detail=f"{what}: {type(exc).__name__}: {exc}")))
            return None

    # --- outputs ------------------------------------------------------------------------------------
    def _publish(self, result: CycleResult) -> None:
        if not self._pubs:
            return
        s = self.settings
        out = self._out_msgs
        if out is None:                                  # dropped when the parameters change
            out = self._out_msgs = conv.OutputMessages(s["convention"], s.joint_names, s.pipeline.criterion_name)
        for key, msg in out.build(result, conv.time_msg(result.stamp_ns), s["frame_id"]):
            self._pubs[key].publish(msg)
        self._cycles.add(result)
        self._marker_result = result
        if result.level == UNKNOWN and not result.reason.startswith("estimating"):
            self._warn(result.reason, f"stability UNKNOWN: {result.reason}")
            self._warned_unknown = True
        elif result.level != UNKNOWN and self._warned_unknown:
            self._logger_for("recovered").info("inputs good again: stability known",
                                               throttle_duration_sec=s["warning_throttle"])
            self._warned_unknown = False

    def _publish_inactive(self) -> None:
        if "margin" not in self._pubs:
            return
        result = unknown_result(self.get_clock().now().nanoseconds, INACTIVE_REASON)
        self._pubs[outputs.MARGIN_KEY].publish(conv.margin_msg(
            result, Header(stamp=conv.time_msg(result.stamp_ns), frame_id=self.settings["frame_id"]),
            self.settings["convention"], self.settings.pipeline.criterion_name))

    def _publish_markers(self) -> None:
        """/stability/markers of the newest cycle, at markers_rate_hz (nothing new: nothing sent)."""
        result, self._marker_result = self._marker_result, None
        if result is None or not self._active or "markers" not in self._pubs:
            return
        values = cycle_markers(result, self.settings.pipeline.levels)
        self._pubs["markers"].publish(marker_array(values, conv.time_msg(result.stamp_ns),
                                                   self.settings["frame_id"]))

    def _publish_diagnostics(self) -> None:
        if not self._active or "diagnostics" not in self._pubs or self.pipeline is None:
            return
        now = self.get_clock().now()
        header = Header(stamp=now.to_msg(), frame_id=self.settings["frame_id"])
        arr = diag.build(now.nanoseconds, self.settings["diagnostics_period"], self._inputs, self._cycles,
                         self.pipeline.required_kinds(), len(self._sync), header,
                         time_jumps=self.pipeline.time_jumps.count)
        self._pubs["diagnostics"].publish(arr)

    # --- throttled warnings ------------------------------------------------------------------------
    def _logger_for(self, key: str) -> RcutilsLogger:
        """One logger object per kind of problem: rclpy throttles per logger object and call
        site, so a new kind of problem is reported at once and a repeated one once per
        warning_throttle seconds."""
        logger = self._loggers.get(key)
        if logger is None:
            logger = rclpy.logging.get_logger(self.get_logger().name)
            if len(self._loggers) < 256:
                self._loggers[key] = logger
        return logger

    def _warn(self, reason: str, text: str) -> None:
        key = re.sub(r"-?\d+(\.\d+)?(e-?\d+)?", "#", reason)
        self._logger_for(key).warning(text, throttle_duration_sec=self.settings["warning_throttle"])


# --- entry point ------------------------------------------------------------------------------------
def main(args: list[str] | None = None) -> int:
    """Entry point of ``stability_monitor``: run until SIGINT/SIGTERM (exit 0); exit 2 with a
    message naming the parameter for a bad startup value, 1 if configuration fails."""
    return run_lifecycle_node(StabilityMonitor, name=NODE_NAME, startup_error=StartupError,
                              executor_kind=lambda node: node.get_parameter("executor").value, args=args)


if __name__ == "__main__":
    sys.exit(main())
