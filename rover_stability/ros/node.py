"""The ``stability_monitor`` node (console script ``stability_monitor``).

A managed (lifecycle) node around one computation, :meth:`PipelineEngine.run
<rover_stability.ros.pipeline_engine.PipelineEngine.run>` (decoded input columns in, the
cycles' output messages out): its subscriptions are raw, the bytes are decoded by the column decoder evaluate
uses and the outputs serialized by the encoder of evaluate's outputs bag (conversions.py), and
published as bytes (:meth:`StabilityMonitor._send`). No physics here.

* Inputs (parameters ``*_topic``): sensor_msgs/JointState, sensor_msgs/Imu (REP 145),
  rover_stability_msgs/TerrainContact, and with terrain_source grid_map or auto
  grid_map_msgs/GridMap and nav_msgs/Odometry (docs/grid_map_terrain.md); QoS keep-last
  ``input_depth``, ``input_reliability`` (default best_effort = sensor-data QoS), volatile.
* Cycle: on every joint state (``cycle_mode`` on_joint_state) or at ``cycle_rate_hz``
  (timer; the cycle uses the latest joint state, which must not be older than joint_timeout).
  With on_joint_state, ``sync_policy`` 'latest' processes a joint state at once; 'stamp' holds it
  (FIFO) until every needed input (terrain, and the IMU when attitude_source or
  acceleration_source is 'imu') has a message stamped at or after it, or ``sync_timeout`` s of
  wall time passed; the node's results then equal StabilityPipeline.run_messages on the same
  messages, whatever the arrival order across topics.
* Outputs, stamped with the joint-state stamp of the inputs, frame ``frame_id``, serialized
  from results/messages.py's mapping by bag/cdr_columns.StreamEncoder (the bytes of evaluate's
  outputs bag, byte for byte):
  every cycle publishes one StabilityMargin (RELIABLE + TRANSIENT_LOCAL, depth 1: a late
  supervisor gets the current state at once; criterion = the ``criterion`` parameter's name,
  time_to_tip) and, just before it, one AccelerationLimits (the same QoS; NaN when UNKNOWN);
  both with AUTOMATIC liveliness (lease ``liveliness_lease``) and their publication fields:
  sequence from 0 per activation, a random session id per activation, the HMAC-SHA256
  auth code with ``auth_key_file`` (zero without; results/authentication.py), written into the
  serialized bytes just before publishing (``_send``);
  known cycles also publish NormalForces, UniversalMoment (with the attitude),
  CriticalMoments, the joint torques (sensor_msgs/JointState effort) and StabilityCriteria on
  RELIABLE/VOLATILE topics, before the margin; UNKNOWN cycles publish only the margin (level
  UNKNOWN, reason, NaN margins and time_to_tip). /diagnostics every ``diagnostics_period`` s,
  with per input the messages received, refused and lost since activation (the raw callbacks'
  publication sequence numbers, ros/input_losses.py).
* Lifecycle: ``autostart`` (default true) configures and activates at start; otherwise a manager
  drives it through the standard lifecycle services. Deactivation publishes a last UNKNOWN
  margin ("stability_monitor inactive") so the latched state is not a stale OK.
* Bad input never stops the node: UNKNOWN with the reason, a throttled warning per kind of
  problem, recovery with the next good data. SIGINT/SIGTERM end it cleanly (exit code 0).
"""
from __future__ import annotations

import functools
import gc
import sys
from collections.abc import Callable
from typing import Any, Optional

from diagnostic_msgs.msg import DiagnosticArray
from grid_map_msgs.msg import GridMap
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Header
from visualization_msgs.msg import MarkerArray

from rover_stability.advisor.configuration_advisor import unknown
from rover_stability.model.kernel_cache import warm_step
from rover_stability.model.kernel_runtime import load_numba_targets, release_compiler_pages
from rover_stability.model.margins import UNKNOWN
from rover_stability.pipeline.config import TerrainSource
from rover_stability.pipeline.cycle_result import CycleResult, unknown_result
from rover_stability.pipeline.input_stage import MAP_KINDS, MessageKind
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
from rover_stability.pipeline.stamp_sync import StampSynchronizer
from rover_stability.results import authentication as auth
from rover_stability.results import messages as outputs
from rover_stability.results.markers import cycle_markers
from rover_stability.results.qos import input_qos, output_qos, state_qos
from rover_stability.ros import conversions as conv
from rover_stability.ros import diagnostics as diag
from rover_stability.ros.advisor_endpoints import ADVISE_SERVICE, SENSITIVITY_TOPIC, AdvisorEndpoints, fill_response
from rover_stability.ros.input_losses import sequence_of
from rover_stability.ros.markers import MARKERS_TOPIC, marker_array
from rover_stability.ros.parameters import descriptor
from rover_stability.ros.pipeline_engine import PipelineEngine
from rover_stability.ros.qos import to_rclpy
from rover_stability.ros.spinner import WithMessageInfo, run_lifecycle_node
from rover_stability_msgs.msg import MarginSensitivity, TerrainContact
from rover_stability_msgs.srv import AdviseConfiguration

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
        try:
            self._auth_key = auth.key_of_parameter(self.settings["auth_key_file"])
        except auth.KeyFileError as exc:
            raise StartupError(str(ParameterValueError("auth_key_file", str(exc)))) from None
        if self._auth_key is None:
            self.get_logger().warning(auth.UNKEYED_WARNING)
        self._publications: dict[str, auth.Publication] = {}
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.engine: Optional[PipelineEngine] = None
        self._decoder: Optional[conv.InputDecoder] = None
        self._encoder: Optional[conv.OutputEncoder] = None
        self._active = False
        self._pubs: dict[str, Any] = {}
        self._subs: list[Any] = []
        self._timers: list[Any] = []
        self._map_subscribed = False          # the elevation map's and odometry's subscriptions made
        self._sync = StampSynchronizer(self.settings["sync_timeout"])
        self._inputs: dict[str, diag.InputStats] = {k: diag.InputStats() for k in MessageKind}
        self._cycles = diag.CycleStats()
        self._throttle = diag.WarningThrottle(self.settings["warning_throttle"])
        self._warned_unknown = False
        self._time_jumps_logged = 0
        self._marker_result: Optional[CycleResult] = None      # newest cycle not yet drawn
        self._advisor: Optional[AdvisorEndpoints] = None
        self._advisor_services: list[Any] = []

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
        if (self.engine is not None and not self._map_subscribed
                and settings.pipeline.terrain_source in (TerrainSource.GRID_MAP, TerrainSource.AUTO)):
            # the map and odometry subscriptions are made at configure: without them every cycle
            # would wait for a map that never comes (grid_map) or silently use the plane (auto)
            return SetParametersResult(successful=False, reason=(
                f"terrain_source {settings.pipeline.terrain_source}: the elevation map and odometry "
                "subscriptions are made when the node configures; set it before, or reconfigure the node"))
        self.settings = settings
        self._throttle.period_s = settings["warning_throttle"]
        if self.engine is not None:
            # the engine restarts (estimators, buffers, level monitor) with the new values
            self.engine = PipelineEngine(settings)
            self._time_jumps_logged = 0
            self._sync = StampSynchronizer(settings["sync_timeout"])
            if self._advisor is not None:        # the advisor on the new engine's model and settings
                self._advisor = AdvisorEndpoints(self.engine.pipeline.model, settings)
            release_compiler_pages()             # what the new engine's kernels touched of LLVM
            gc.unfreeze()                        # the old engine's objects collectable, the new frozen
            gc.collect()
            gc.freeze()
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
        if s["model_backend"] != "numpy":    # numba without scipy.linalg and coverage (-21 MB resident)
            load_numba_targets()
        self.engine = PipelineEngine(s)
        model = self.engine.pipeline.model
        self._time_jumps_logged = 0
        # load (or compile) the model's kernel before any endpoint exists: no first cycle waits
        # for it, and a replay or test that waits for the node's topics waits for this too
        try:
            seconds = warm_step(model)
        except ValueError as exc:  # a rover the thesis scenario does not fit: the first cycle loads it
            self.get_logger().warning(f"model warm-up skipped: {exc}")
        else:
            self.get_logger().info(f"model ready: backend {model.backend}, first step {seconds:.2f} s")
        self._decoder, self._encoder = conv.InputDecoder(), conv.OutputEncoder()
        out_qos = to_rclpy(output_qos(s["output_depth"]))
        pub = self.create_lifecycle_publisher
        classes = conv.output_classes()
        offered = to_rclpy(state_qos(s["liveliness_lease"]))
        self._pubs = {key: pub(classes[key], OUTPUT_TOPICS[key],
                               offered if key in outputs.STATE_KEYS else out_qos)
                      for key in outputs.OUTPUT_TOPICS}
        self._pubs["diagnostics"] = pub(DiagnosticArray, OUTPUT_TOPICS["diagnostics"], out_qos)
        if s["markers_rate_hz"] > 0:
            self._pubs["markers"] = pub(MarkerArray, MARKERS_TOPIC, out_qos)
        # the configuration advisor (issue 21) on the newest cycle the node keeps (self._cycles.latest)
        self._advisor = AdvisorEndpoints(self.engine.pipeline.model, s)
        if s["sensitivity_rate_hz"] > 0:
            self._pubs["margin_sensitivity"] = pub(MarginSensitivity, SENSITIVITY_TOPIC, out_qos)
        # (not `_services`: rclpy's Node keeps its own services there)
        self._advisor_services = [self.create_service(AdviseConfiguration, ADVISE_SERVICE, self._on_advise)]
        in_qos = to_rclpy(input_qos(s["input_reliability"], s["input_depth"]))
        # raw: the callbacks get the serialized bytes and the MessageInfo (sequence numbers)
        self._subs = [
            self.create_subscription(cls, s[topic], WithMessageInfo(functools.partial(self._on_message, kind)),
                                     in_qos, raw=True)
            for kind, cls, topic in ((MessageKind.JOINT_STATES, JointState, "joint_states_topic"),
                                     (MessageKind.IMU, Imu, "imu_topic"),
                                     (MessageKind.TERRAIN, TerrainContact, "terrain_topic"))]
        self._map_subscribed = s.pipeline.terrain_source in (TerrainSource.GRID_MAP, TerrainSource.AUTO)
        if self._map_subscribed:                                                        # the elevation map
            self._subs += [
                self.create_subscription(cls, s[topic], WithMessageInfo(functools.partial(self._on_message, kind)),
                                         in_qos, raw=True)
                for kind, cls, topic in ((MessageKind.GRID_MAP, GridMap, "grid_map_topic"),
                                         (MessageKind.ODOMETRY, Odometry, "odom_topic"))]
        # everything imported and loaded: the garbage collector's full passes skip these objects
        # from now on (hundreds of thousands, mostly numba's), so no cycle waits tens of ms for one
        gc.collect()
        gc.freeze()
        # the kernels are loaded: numba's LLVM is not run again, its pages go back (~65 MB of VmRSS)
        released_mb = release_compiler_pages()
        self.get_logger().info(
            f"configured: rover '{s.rover.name}' (g = {s.rover.gravity} m/s^2), attitude from "
            f"{s['attitude_source']}, acceleration from {s['acceleration_source']}, convention "
            f"{s['convention']}, criterion {s.pipeline.criterion_name}, cycle {s['cycle_mode']}, "
            f"sync {s['sync_policy']}; {released_mb:.0f} MB of compiler pages released")

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        ret = super().on_activate(state)
        s = self.settings
        self._inputs = {k: diag.InputStats() for k in MessageKind}   # counts since activation
        self._publications = auth.Publication.activation(outputs.STATE_KEYS, self._auth_key)
        self._timers = [self.create_timer(s["diagnostics_period"], self._publish_diagnostics)]
        if s["markers_rate_hz"] > 0:
            self._timers.append(self.create_timer(1.0 / s["markers_rate_hz"], self._publish_markers))
        if s["sensitivity_rate_hz"] > 0:
            self._timers.append(self.create_timer(1.0 / s["sensitivity_rate_hz"], self._publish_sensitivity))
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
        gc.unfreeze()          # what configure froze may be garbage now (the engine's cycles)
        self._destroy_timers()
        for sub in self._subs:
            self.destroy_subscription(sub)
        for p in self._pubs.values():
            self.destroy_lifecycle_publisher(p)
        for srv in self._advisor_services:
            self.destroy_service(srv)
        self._subs, self._pubs, self._advisor_services = [], {}, []
        self.engine = None

    # --- inputs -------------------------------------------------------------------------------------
    def _on_message(self, kind: str, data: bytes, info: Any) -> None:
        """A raw input message (its CDR bytes and MessageInfo): counted, decoded, run."""
        engine, decoder = self.engine, self._decoder
        if not self._active or engine is None or decoder is None:
            return
        try:
            decoded = decoder.decode(kind, data)
        except Exception as exc:  # noqa: BLE001 - bytes that are no such message
            self._inputs[kind].undecodable(sequence_of(info))
            self._warn(f"undecodable {kind}", f"bad {kind} message: cannot be decoded ({type(exc).__name__}: {exc})")
            return
        stamp = conv.InputDecoder.stamp_ns(decoded)
        self._inputs[kind].arrived(stamp, sequence_of(info))
        s = self.settings
        if len(self._sync) and kind not in MAP_KINDS and engine.starts_new_timeline(stamp):
            self._drain(flush=True)          # a jump back in time: the held joint states end the old timeline
        if kind != MessageKind.JOINT_STATES:
            self._guard(kind, lambda: self._run([(kind, decoded)]))
            if len(self._sync):
                self._drain()
        elif s["cycle_mode"] == CycleMode.TIMER:
            self._guard("joint_states", lambda: self._run([(kind, decoded)], cycle_at=()))
        elif s["sync_policy"] == SyncPolicy.LATEST:
            self._guard("cycle", lambda: self._run([(kind, decoded)]))
        else:
            self._guard("joint_states", functools.partial(self._check_time, kind, stamp))
            self._sync.hold(stamp, decoded)
            self._drain()

    def _run(self, inputs: list[tuple[str, Any]], cycle_at: Optional[tuple[int, ...]] = None, *,
             time_checked: bool = False) -> None:
        """The node's one computation (PipelineEngine.run: decoded inputs -> the cycles'
        messages) and the publication of its outputs."""
        assert self.engine is not None
        out = self.engine.run(inputs, cycle_at=cycle_at, time_checked=time_checked)
        self._log_time_jump()
        for refused in out.refused:
            self._inputs[refused.kind].refused()
            self._warn(refused.reason, f"bad {refused.kind} message: {refused.reason}")
        if out.messages or out.results:      # an IMU or terrain message alone: nothing to send
            self._publish(out.messages, out.results)

    def _check_time(self, kind: str, stamp: int) -> None:
        """The time-jump check of a joint state the stamp sync holds, in arrival order, now: it is
        taken in later, after the inputs that arrive while it waits (pipeline/stamp_sync.py)."""
        assert self.engine is not None
        self.engine.check_time(kind, stamp)
        self._log_time_jump()

    def _log_time_jump(self) -> None:
        """Log each jump back in time once (pipeline/time_jump.py; /diagnostics counts them)."""
        jumps = self.engine.pipeline.time_jumps if self.engine is not None else None
        if jumps is not None and jumps.count != self._time_jumps_logged and jumps.last is not None:
            self._time_jumps_logged = jumps.count
            self.get_logger().warning(jumps.last.describe())

    def _drain(self, *, flush: bool = False) -> None:
        """Process held joint states (FIFO) whose inputs have arrived or whose wait timed out
        (with `flush` every one: before a jump back in time). Their time-jump check was made when
        they arrived (_on_message)."""
        engine = self.engine
        if not self._active or engine is None:
            return
        held = self._sync.flush() if flush else self._sync.release(engine.latest_stamp, engine.required_kinds())
        for _stamp, decoded in held:
            self._guard("cycle", functools.partial(self._run, [(MessageKind.JOINT_STATES, decoded)],
                                                   time_checked=True))

    def _on_cycle_timer(self) -> None:
        if not self._active or self.engine is None:
            return
        now = self.get_clock().now().nanoseconds
        self._guard("cycle", lambda: self._run([], cycle_at=(now,)))

    def _guard(self, what: str, fn: Callable[[], Any]) -> Any:
        """Run fn; an unexpected exception (a bug) is logged and answered with an UNKNOWN margin
        instead of ending the node."""
        try:
            return fn()
        except Exception as exc:  # noqa: BLE001 - the node must not die on input
            reason = f"internal error in {what}: {type(exc).__name__}: {exc}"
            if self._throttle.due(diag.WarningThrottle.kind(f"internal error in {what}: {type(exc).__name__}")):
                self.get_logger().error(reason)
            engine = self.engine
            stamp = engine.latest_joint_stamp if engine is not None else None
            if stamp is None:
                stamp = self.get_clock().now().nanoseconds
            if engine is not None:
                engine.restart_monitors()
                result = unknown_result(stamp, Reason(ReasonCode.INTERNAL_ERROR,
                                                      detail=f"{what}: {type(exc).__name__}: {exc}"))
                try:
                    self._publish(engine.outputs([result]), [result])
                except Exception as again:  # noqa: BLE001 - the publishing itself failed: keep spinning
                    if self._throttle.due(f"internal error publishing the UNKNOWN margin: {type(again).__name__}"):
                        self.get_logger().error(f"internal error publishing the UNKNOWN margin after {what}: "
                                                f"{type(again).__name__}: {again}")
            return None

    # --- outputs ------------------------------------------------------------------------------------
    def _send(self, key: str, payload: bytes) -> None:
        """Publish one serialized /stability/* message (outputs.OUTPUT_TOPICS key): the one place
        every output message leaves the node; the margin and the acceleration limits
        (outputs.STATE_KEYS) get their publication fields first (results/authentication.Publication:
        sequence, session id, HMAC auth code with a key)."""
        publication = self._publications.get(key)
        if publication is not None:      # a state topic: this activation's sequence, session and code
            payload = publication.stamp(payload)
        self._pubs[key].publish(payload)

    def _publish(self, messages: list[Any], results: list[CycleResult]) -> None:
        """The output messages of `results` (the engine's), serialized and sent in publish order,
        then the cycles noted for the diagnostics, the markers and the warnings."""
        if not self._pubs or self._encoder is None:
            return
        for key, payload in self._encoder.encode_values(messages, self.settings["frame_id"]):
            self._send(key, payload)
        for result in results:
            self._cycles.add(result)
            self._marker_result = result
            if result.level == UNKNOWN and not result.reason.startswith("estimating"):
                self._warn(result.reason, f"stability UNKNOWN: {result.reason}")
                self._warned_unknown = True
            elif result.level != UNKNOWN and self._warned_unknown:
                if self._throttle.due("recovered"):
                    self.get_logger().info("inputs good again: stability known")
                self._warned_unknown = False

    def _publish_inactive(self) -> None:
        """A last UNKNOWN margin ("stability_monitor inactive"), so the latched state is no stale OK."""
        if outputs.MARGIN_KEY not in self._pubs or self.engine is None or self._encoder is None:
            return
        result = unknown_result(self.get_clock().now().nanoseconds, INACTIVE_REASON)
        for key, payload in self._encoder.encode_values(self.engine.outputs([result]), self.settings["frame_id"]):
            if key == outputs.MARGIN_KEY:
                self._send(key, payload)

    def _listened(self, key: str) -> bool:
        """Whether the publisher `key` exists and has a subscriber: the markers and the sensitivity
        are computed only then (lazy, as image_transport's publishers: ~0.6 and ~2.7 ms each on
        the cycle's thread, for nobody otherwise)."""
        pub = self._pubs.get(key)
        return pub is not None and pub.get_subscription_count() > 0

    def _publish_markers(self) -> None:
        """/stability/markers of the newest cycle, at markers_rate_hz while subscribed (nothing new:
        nothing sent)."""
        result, self._marker_result = self._marker_result, None
        if result is None or not self._active or not self._listened("markers"):
            return
        values = cycle_markers(result, self.settings.pipeline.levels)
        self._pubs["markers"].publish(marker_array(values, conv.time_msg(result.stamp_ns),
                                                   self.settings["frame_id"]))

    def _publish_sensitivity(self) -> None:
        """/stability/margin_sensitivity of the newest cycle, at sensitivity_rate_hz while subscribed
        (nothing new: nothing sent)."""
        if self._advisor is None or not self._active or not self._listened("margin_sensitivity"):
            return
        msg = self._advisor.sensitivity_msg(self._cycles.latest)
        if msg is not None:
            self._pubs["margin_sensitivity"].publish(msg)

    def _on_advise(self, req: AdviseConfiguration.Request, res: AdviseConfiguration.Response) -> Any:
        """~/advise_configuration on the newest cycle (UNKNOWN with the reason when there is none)."""
        if self._advisor is None:
            return fill_response(res, unknown("stability_monitor not configured"), (), Header())
        return self._advisor.advise(req, res, self._cycles.latest, self._active)

    def _publish_diagnostics(self) -> None:
        if not self._active or "diagnostics" not in self._pubs or self.engine is None:
            return
        now = self.get_clock().now()
        s = self.settings
        header = Header(stamp=now.to_msg(), frame_id=s["frame_id"])
        arr = diag.build(now.nanoseconds, s["diagnostics_period"], self._inputs, self._cycles,
                         self.engine.required_kinds(), len(self._sync), header,
                         loss_warn_fraction=s["loss_warn_fraction"],
                         time_jumps=self.engine.pipeline.time_jumps.count)
        self._pubs["diagnostics"].publish(arr)

    # --- throttled warnings ------------------------------------------------------------------------
    def _warn(self, reason: str, text: str) -> None:
        """Log `text` unless a warning of the same kind of problem (`reason` without its numbers)
        was logged in the last warning_throttle seconds (diagnostics.WarningThrottle: a new kind
        at once, a repeated one once per period; asked before rclpy, whose own throttling costs
        ~0.8 ms per call). One logger, the node's: a logger per kind of problem would only be
        another table of the kinds beside the throttle's (rclpy's loggers of one name are one)."""
        key = diag.WarningThrottle.kind(reason)
        if self._throttle.due(key):
            self.get_logger().warning(text)


# --- entry point ------------------------------------------------------------------------------------
def main(args: list[str] | None = None) -> int:
    """Entry point of ``stability_monitor``: run until SIGINT/SIGTERM (exit 0); exit 2 with a
    message naming the parameter for a bad startup value, 1 if configuration fails."""
    return run_lifecycle_node(StabilityMonitor, name=NODE_NAME, startup_error=StartupError,
                              executor_kind=lambda node: node.get_parameter("executor").value, args=args)


if __name__ == "__main__":
    sys.exit(main())
