"""Replay an input bag to a live ``stability_monitor`` over DDS and record its outputs:
``rover-stability replay BAG [--rate R | --fast] [--with-node] [--record OUT]``.

* Inputs: the bag's /joint_states, /imu/data and /terrain (bagio.read_inputs), published as
  the bag's serialized messages (header stamps unchanged) with RELIABLE, VOLATILE, keep-last
  :data:`REPLAY_DEPTH` QoS, in the bag's arrival order (log time, imu and terrain before
  joint_states at equal log times: evaluate's order, bag_io.ARRIVAL_KINDS), one time step (the
  messages up to and with a joint state) at a time.
* Pacing: ``--rate R`` publishes each step at its log time (the recorded arrival; the header
  stamp in the bags this package writes) scaled to R x real time;
  ``--fast`` publishes a step, then waits for that cycle's /stability/margin (flow control:
  nothing is dropped, as fast as the node computes).
* ``--with-node`` starts ``stability_monitor`` (node_process.NodeProcess) with the params file
  and ``sync_policy:=stamp`` (its results are then independent of the DDS arrival order and
  equal to StabilityPipeline.run_messages, i.e. to ``evaluate``), reliable deep input queues,
  waits until it is matched (every input publisher has a subscriber, every output topic a
  publisher: discovery through the node API) and stops it at the end, after the recording is
  closed. Without it, a node must be running. Discovery matches the two ends of a topic
  independently (each participant on its own announcement), so the node's writers can match
  our readers some time after our readers see them (hundreds of ms on a loaded machine):
  with everything matched on our side, the replay sends the handshake's probe (ros/handshake.py)
  and starts once the node has answered it, or a node's first outputs could go to no reader.
* ``--record OUT``: every /stability/* topic (the cycle's outputs, /stability/markers) and
  /diagnostics (results.messages.RECORDED_TOPICS) into the new bag OUT (recorder.py: written into
  OUT from the start, as messages arrive, a complete chunk at least every 0.5 s, metadata.yaml at
  the end; the publishers' offered QoS in the metadata; log time = header stamp, the first
  marker's for a MarkerArray, and for /diagnostics, which the node stamps with its own clock, the
  newest log time recorded before it). OUT's path is printed at the start. With ``--with-node``
  the replay waits at the end (at most the node's diagnostics_period + 1 s) for the markers of
  the last cycle and a /diagnostics message after it. SIGINT/SIGTERM stop the replay, close the
  recording cleanly (status "interrupted (SIGINT)" in its custom_data) and exit 130/143; a
  replay killed outright (SIGKILL, a crash) leaves OUT without metadata.yaml:
  ``rover-stability reindex OUT`` (bag/reindex.py) recovers it up to its last complete chunk.

The replay prints the counts in and out and fails (exit 1) when a published joint state got
no margin.
"""
from __future__ import annotations

import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rover_stability.bag import bag_io as bagio
from rover_stability.bag.recorder import TYPE_LOG_TIME, IncrementalRecorder, LogTime, message_stamp_ns
from rover_stability.model.margins import UNKNOWN
from rover_stability.pipeline.input_stage import STEP_ORDER
from rover_stability.results import messages as outputs
from rover_stability.results.qos import REPLAY_DEPTH, REPLAY_QOS

#: How long before the bag's first stamp the handshake's probe is stamped (ros/handshake.py).
PROBE_LEAD_NS = 1_000_000_000
#: Node parameters a --with-node replay sets on top of the params file (REPLAY_DEPTH: the history
#: depth of the replay's publishers and of the recorder's subscriptions).
NODE_OVERRIDES: dict[str, Any] = {"sync_policy": "stamp", "input_reliability": "reliable",
                                  "input_depth": REPLAY_DEPTH, "output_depth": REPLAY_DEPTH}
INPUT_MSG_CLASSES = {"joint_states": ("sensor_msgs.msg", "JointState"), "imu": ("sensor_msgs.msg", "Imu"),
                     "terrain": ("rover_stability_msgs.msg", "TerrainContact")}
#: (module, class) of each recorded topic (outputs.RECORDED_TOPICS key), from its type 'pkg/msg/Name'.
OUTPUT_MSG_CLASSES = {key: (msgtype.rsplit("/", 1)[0].replace("/", "."), msgtype.rsplit("/", 1)[1])
                      for key, (_, msgtype) in outputs.RECORDED_TOPICS.items()}
#: Log time of each recorded topic (outputs.RECORDED_TOPICS key): the node stamps /diagnostics with
#: its own clock, not the inputs' (the others: recorder.TYPE_LOG_TIME, else the header stamp).
RECORDING_LOG_TIME: dict[str, LogTime] = {
    key: TYPE_LOG_TIME.get(msgtype, LogTime.HEADER) for key, (_, msgtype) in outputs.RECORDED_TOPICS.items()
} | {"diagnostics": LogTime.RECORDING}
EXIT_SIGNAL = {signal.SIGINT: 130, signal.SIGTERM: 143}


class ReplayError(RuntimeError):
    """The replay cannot start or go on (node not found or died, bad bag, OUT exists)."""


@dataclass
class ReplayOptions:
    """rate: x real time (paced mode); fast: flow control instead of pacing; with_node: start
    a node; record: output bag; params_file/convention: the started node's parameters;
    timeouts in s (startup: discovery; cycle: one margin in fast mode; drain: the last
    outputs)."""

    rate: float = 1.0
    fast: bool = False
    with_node: bool = False
    record: Path | None = None
    params_file: Path | None = None
    convention: str | None = None
    startup_timeout: float = 60.0
    cycle_timeout: float = 10.0
    drain_timeout: float = 10.0
    node_log: Path | None = None


@dataclass
class ReplayReport:
    """What a replay did. published/received: topic -> count; missing: joint stamps (ns) that
    got no margin; status: 'complete', 'interrupted (SIGINT)', or 'failed: ...'."""

    bag: Path
    published: dict[str, int] = field(default_factory=dict)
    received: dict[str, int] = field(default_factory=dict)
    cycles: int = 0
    margins: int = 0
    missing: list[int] = field(default_factory=list)
    recording: Path | None = None
    status: str = "complete"
    elapsed: float = 0.0
    signal: int | None = None

    @property
    def ok(self) -> bool:
        return self.status == "complete" and not self.missing

    @property
    def exit_code(self) -> int:
        if self.signal is not None:
            return EXIT_SIGNAL.get(signal.Signals(self.signal), 1)
        return 0 if self.ok else 1

    def lines(self) -> list[str]:
        out = [
            "in:  "
            + ", ".join(f"{t} {n}" for t, n in self.published.items())
            + f" ({self.cycles} cycles in {self.elapsed:.2f} s, {self.cycles / max(self.elapsed, 1e-9):.0f} cycles/s)",
            "out: "
            + ", ".join(f"{t} {n}" for t, n in self.received.items())
            + f" ({self.margins} of {self.cycles} cycles with a margin)",
        ]
        if self.missing:
            out.append(f"{len(self.missing)} cycle(s) without a margin, first at stamp {self.missing[0]} ns")
        if self.recording is not None:
            out.append(f"recording: {self.recording} ({self.status})")
        elif self.status != "complete":
            out.append(f"status: {self.status}")
        return out


def _msg_class(module: str, name: str) -> Any:
    import importlib

    return getattr(importlib.import_module(module), name)


class _Stop:
    """SIGINT/SIGTERM -> a flag (installed only in the main thread)."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self.signum: int | None = None
        self._old: dict[int, Any] = {}

    def install(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, self._handle)

    def _handle(self, signum: int, frame: Any) -> None:
        del frame
        if self.signum is None:
            self.signum = signum
        self.event.set()

    def restore(self) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old.clear()

    @property
    def set(self) -> bool:
        return self.event.is_set()


class _Session:
    """The replay's rclpy node: input publishers, output subscriptions (raw; with a recorder also
    the node's own topics, outputs.NODE_OWN_TOPICS), the recorder and the margin bookkeeping.
    `required_own`: the keys of the node's own topics that must have a publisher before the
    replay starts (a started node's). Callbacks run on a background executor thread."""

    def __init__(self, context: Any, topics: dict[str, str], recorder: IncrementalRecorder | None,
                 required_own: frozenset[str] = frozenset()) -> None:
        import os

        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        from rover_stability.ros.qos import to_rclpy
        from rover_stability.ros.spinner import BackgroundSpinner

        self.node = rclpy.create_node(f"rover_stability_replay_{os.getpid()}", context=context)
        qos = to_rclpy(REPLAY_QOS)
        self.topics = topics
        self.pubs = {
            kind: self.node.create_publisher(_msg_class(*INPUT_MSG_CLASSES[kind]), topic, qos)
            for kind, topic in topics.items()
        }
        self.recorder = recorder
        self.cond = threading.Condition()
        self.margin_stamps: set[int] = set()
        self.known_margins = 0
        self.probe_stamp_ns: int | None = None      # the handshake's probe (ros/handshake.py)
        self.probe_answered = False
        self.subscribed = outputs.RECORDED_TOPICS if recorder is not None else outputs.OUTPUT_TOPICS
        self.received = {topic: 0 for topic, _ in self.subscribed.values()}
        self.latest_marker_ns: int | None = None   # the newest stamp on /stability/markers
        self._recording_topics: set[str] = set()
        self._required = {topic for key, (topic, _) in self.subscribed.items()
                          if key in outputs.OUTPUT_TOPICS or key in required_own}
        # volatile: a running node's latched (TRANSIENT_LOCAL) last margin is not replayed to us
        self.subs = [
            self.node.create_subscription(
                _msg_class(*OUTPUT_MSG_CLASSES[key]), topic, self._callback(key, topic), qos, raw=True
            )
            for key, (topic, _) in self.subscribed.items()
        ]
        if recorder is not None:  # on the executor's thread, as the writes: a chunk also when messages pause
            self.node.create_timer(recorder.flush_interval / 5, self._flush_recording)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self._spinner = BackgroundSpinner(self.executor, "replay-executor")

    @property
    def error(self) -> BaseException | None:
        return self._spinner.error

    def _callback(self, key: str, topic: str) -> Callable[[bytes], None]:
        from rover_stability.bag.typestore import typestore

        store = typestore()
        margin_type = outputs.OUTPUT_TOPICS["margin"][1]

        log_time = RECORDING_LOG_TIME[key]

        def on_message(data: bytes) -> None:
            ns = message_stamp_ns(data, log_time)
            if ns is not None and ns == self.probe_stamp_ns:  # the handshake's cycle: neither kept nor counted
                if key == outputs.MARGIN_KEY:
                    with self.cond:
                        self.probe_answered = True
                        self.cond.notify_all()
                return
            if self.recorder is not None and topic in self._recording_topics:
                self.recorder.write(topic, data, ns)
            with self.cond:
                self.received[topic] += 1
                if key == "markers" and ns is not None:
                    self.latest_marker_ns = ns if self.latest_marker_ns is None else max(ns, self.latest_marker_ns)
                if key == outputs.MARGIN_KEY and ns is not None:
                    self.margin_stamps.add(ns)
                    margin: Any = store.deserialize_cdr(data, margin_type)
                    if int(margin.level) != UNKNOWN:
                        self.known_margins += 1
                self.cond.notify_all()

        return on_message

    def _flush_recording(self) -> None:
        if self.recorder is not None and self._recording_topics:   # after start_recording's add_topic calls
            self.recorder.flush_if_due()

    def start_recording(self) -> None:
        """Register the recorded topics in the recorder with the QoS their publishers offer."""
        if self.recorder is None:
            return
        from rover_stability.bag.recorder import qos_from_rclpy

        for key, (topic, msgtype) in outputs.RECORDED_TOPICS.items():
            infos = self.node.get_publishers_info_by_topic(topic)
            qos = [qos_from_rclpy(i.qos_profile) for i in infos] or outputs.offered_qos(key)
            self.recorder.add_topic(topic, msgtype, qos, log_time=RECORDING_LOG_TIME[key])
        with self.cond:
            self._recording_topics = {topic for topic, _ in outputs.RECORDED_TOPICS.values()}

    def probe(self, stamp_ns: int, timeout: float) -> bool:
        """The handshake (ros/handshake.py): publish the probe joint state and wait for the
        monitor's margin with its stamp; then forget what it produced. True when answered."""
        from rover_stability.ros.handshake import probe_message

        probe = probe_message(stamp_ns)
        deadline = time.monotonic() + timeout
        with self.cond:
            self.probe_stamp_ns = stamp_ns
            while not self.probe_answered and time.monotonic() < deadline:  # resent: best effort may lose one
                self.pubs["joint_states"].publish(probe)
                self.cond.wait_for(lambda: self.probe_answered, min(0.2, max(0.0, deadline - time.monotonic())))
            return self.probe_answered

    def matched(self) -> tuple[bool, str]:
        """(True, "") when every input publisher has a matched subscriber and every output
        subscription a matched publisher, else (False, what is missing)."""
        lacking = [t for k, t in self.topics.items() if self.pubs[k].get_subscription_count() < 1]
        lacking += [s.topic_name for s in self.subs if s.topic_name in self._required and s.get_publisher_count() < 1]
        return (not lacking), ", ".join(lacking)

    def wait_margin(self, stamp_ns: int, timeout: float, stop: _Stop) -> bool:
        deadline = time.monotonic() + timeout
        with self.cond:
            while stamp_ns not in self.margin_stamps:
                left = deadline - time.monotonic()
                if left <= 0 or stop.set or self.error is not None:
                    return False
                self.cond.wait(min(left, 0.1))
        return True

    def wait_outputs(self, stamps: list[int], timeout: float, stop: _Stop | None) -> None:
        """Wait until every stamp has its margin and every numeric topic has as many messages
        as there were known margins, or nothing arrived for `timeout` s (or `stop` is set)."""
        numeric = [t for k, (t, _) in outputs.OUTPUT_TOPICS.items() if k != outputs.MARGIN_KEY]

        def progress() -> tuple[int, ...]:
            return (len(self.margin_stamps), *(self.received[t] for t in numeric))

        with self.cond:
            last, last_change = progress(), time.monotonic()
            while (stop is None or not stop.set) and self.error is None:
                done = all(s in self.margin_stamps for s in stamps) and all(
                    self.received[t] >= self.known_margins for t in numeric
                )
                if done or time.monotonic() - last_change > timeout:
                    return
                self.cond.wait(0.05)
                now = progress()
                if now != last:
                    last, last_change = now, time.monotonic()

    def wait_node_own(self, last_stamp_ns: int, keys: frozenset[str], timeout: float) -> None:
        """Wait (at most `timeout` s) until /stability/markers carried `last_stamp_ns` (the last
        cycle's markers) and one more /diagnostics message arrived, for those of `keys`."""
        diagnostics = outputs.NODE_OWN_TOPICS["diagnostics"][0]
        deadline = time.monotonic() + timeout
        with self.cond:
            seen = self.received.get(diagnostics, 0)

            def done() -> bool:
                markers = "markers" not in keys or (self.latest_marker_ns or 0) >= last_stamp_ns
                return markers and ("diagnostics" not in keys or self.received.get(diagnostics, 0) > seen)

            while not done() and self.error is None and (left := deadline - time.monotonic()) > 0:
                self.cond.wait(min(left, 0.1))

    def stop_receiving(self) -> None:
        """Destroy the subscriptions, then stop the executor thread: no callback after this."""
        for sub in self.subs:
            self.node.destroy_subscription(sub)
        self.subs = []
        time.sleep(0.05)
        self._spinner.stop(timeout=10)

    def close(self) -> None:
        if self._spinner.is_alive():
            self.stop_receiving()
        self.executor.remove_node(self.node)
        self.executor.shutdown()
        self.node.destroy_node()


def _wait_ready(
    session: _Session, node: Any, timeout: float, probe_stamp_ns: int, stop: _Stop, log: Callable[[str], None]
) -> None:
    """Return once every topic is matched on our side and the monitor has answered the probe
    (ros/handshake.py: its side of each match may lag ours), or when `stop` is set."""
    deadline = time.monotonic() + timeout
    while True:
        ok, lacking = session.matched()
        now = time.monotonic()
        if ok and session.probe(probe_stamp_ns, min(1.0, max(0.05, deadline - now))):
            return
        if ok:
            lacking = "no answer to the probe joint state on /stability/margin"
        if node is not None and not node.alive():
            raise ReplayError(
                f"stability_monitor exited with code {node.returncode()} before it was up:\n{node.log_tail()}"
            )
        if stop.set:
            return
        if now > deadline:
            hint = (
                ""
                if node is not None
                else " (start a node, e.g. stability_monitor --ros-args -p sync_policy:=stamp "
                "-p input_reliability:=reliable, or use --with-node)"
            )
            raise ReplayError(
                f"no stability_monitor matched within {timeout:g} s on ROS_DOMAIN_ID "
                f"{_domain()}: nothing on {lacking}{hint}"
            )
        time.sleep(0.05)


def _domain() -> str:
    import os

    return os.environ.get("ROS_DOMAIN_ID", "0")


def _publish_steps(
    session: _Session,
    inputs: bagio.InputBag,
    opts: ReplayOptions,
    stop: _Stop,
    report: ReplayReport,
    log: Callable[[str], None],
    node: Any = None,
) -> list[int]:
    """Publish every time step (paced or flow-controlled); returns the joint stamps published."""
    published: list[int] = []
    first = min(m.log_time_ns for m in inputs.messages)
    start = time.monotonic()
    timeouts_in_a_row = 0
    for step in inputs.steps():
        if stop.set:
            break
        if not opts.fast:
            target = start + (step[-1].log_time_ns - first) / 1e9 / opts.rate
            while not stop.set and (left := target - time.monotonic()) > 0:
                time.sleep(min(left, 0.05))
            if stop.set:
                break
        for m in step:
            session.pubs[m.kind].publish(m.data)
            topic = inputs.topics[m.kind]
            report.published[topic] = report.published.get(topic, 0) + 1
        joint = step[-1] if step[-1].kind == "joint_states" else None
        if joint is None:
            continue
        published.append(joint.stamp_ns)
        if opts.fast:
            if session.wait_margin(joint.stamp_ns, opts.cycle_timeout, stop):
                timeouts_in_a_row = 0
            elif not stop.set:
                if node is not None and not node.alive():
                    raise ReplayError(
                        f"stability_monitor exited with code {node.returncode()} during the replay:\n{node.log_tail()}"
                    )
                timeouts_in_a_row += 1
                log(f"no margin within {opts.cycle_timeout:g} s for the joint state at {joint.stamp_ns} ns")
                if timeouts_in_a_row >= 3:
                    raise ReplayError("the node stopped answering (3 cycles without a margin)")
        if session.error is not None:
            raise ReplayError(f"executor failed: {session.error}")
    report.elapsed = time.monotonic() - start
    return published


def replay(bag: Path, opts: ReplayOptions, log: Callable[[str], None] = print) -> ReplayReport:
    """Replay `bag` (see the module docstring). Raises ReplayError / bagio.BagError before
    anything is published when the bag, OUT or the node is not usable."""

    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    from rover_stability.pipeline.monitor_settings import default_params_file, input_topics, node_settings
    from rover_stability.ros.node_process import NodeProcess

    if not opts.fast and not opts.rate > 0:
        raise ReplayError(f"--rate must be positive, got {opts.rate}")
    if opts.record is not None:
        bagio.check_new_output(Path(opts.record))
    params_file = Path(opts.params_file) if opts.params_file else default_params_file()
    overrides = dict(NODE_OVERRIDES)
    if opts.convention:
        overrides["convention"] = opts.convention
    settings = node_settings(params_file, overrides)  # validates what the node will get
    # /terrain is needed unless the support plane may stand in for it (terrain_source)
    required = (("joint_states",) + (() if settings.pipeline.support_plane_possible else ("terrain",))
                + (("imu",) if settings.pipeline.imu_required or not opts.with_node else ()))
    inputs = bagio.read_inputs(bag, topics=input_topics(settings), required=required)
    report = ReplayReport(bag=inputs.path)
    from rover_stability.ros import dds_environment

    dds_environment.localhost_only()
    stop = _Stop()
    stop.install()
    node = None
    recorder = None
    session = None
    context = Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    try:
        if opts.with_node:
            node = NodeProcess(params_file, overrides, log_path=opts.node_log).start()
            log(
                f"started stability_monitor (pid {node.pid}, sync_policy stamp, convention "
                f"{settings['convention']}) on ROS_DOMAIN_ID {_domain()}"
            )
        if opts.record is not None:
            recorder = IncrementalRecorder(
                Path(opts.record),
                custom_data={
                    "rover_stability.source_bag": str(inputs.path),
                    "rover_stability.producer": "rover-stability replay",
                },
                start_ns=inputs.first_stamp_ns,
            )
            report.recording = Path(opts.record)
            log(f"recording into {Path(opts.record).resolve()} (metadata.yaml at the end; if this process is "
                f"killed: rover-stability reindex {opts.record})")
        topics = {kind: inputs.topics[kind] for kind in STEP_ORDER if inputs.counts.get(kind)}
        # a started node publishes /diagnostics, and /stability/markers unless markers_rate_hz is 0
        own = (frozenset(("diagnostics",) + (("markers",) if settings["markers_rate_hz"] > 0 else ()))
               if opts.with_node and recorder is not None else frozenset())
        session = _Session(context, topics, recorder, own)
        _wait_ready(session, node, opts.startup_timeout, inputs.first_stamp_ns - PROBE_LEAD_NS, stop, log)
        session.start_recording()
        if not stop.set:
            published = _publish_steps(session, inputs, opts, stop, report, log, node)
            report.cycles = len(published)
            if stop.set:  # a short grace for the outputs of what was published, whatever the signal
                session.wait_outputs(published, 0.5, None)
            else:
                session.wait_outputs(published, opts.drain_timeout, stop)
                if own and published:
                    session.wait_node_own(published[-1], own, float(settings["diagnostics_period"]) + 1.0)
            with session.cond:
                report.missing = [s for s in published if s not in session.margin_stamps]
                report.margins = report.cycles - len(report.missing)
        if stop.set:
            report.signal = stop.signum
            report.status = f"interrupted ({signal.Signals(stop.signum).name})" if stop.signum else "interrupted"
        session.stop_receiving()
        report.received = dict(session.received)
        if recorder is not None:
            recorder.close(report.status)
    except BaseException as exc:
        report.status = f"failed: {exc}"
        if session is not None:
            session.stop_receiving()
        if recorder is not None and not recorder.closed:
            if session is not None and any(n > 0 for n in session.received.values()):
                recorder.close(report.status[:200])  # keep what was recorded, marked as failed
            else:
                recorder.abort()
                report.recording = None
        raise
    finally:
        if session is not None:
            session.close()
        if node is not None:
            node.close()
        rclpy.try_shutdown(context=context)
        stop.restore()
    return report
