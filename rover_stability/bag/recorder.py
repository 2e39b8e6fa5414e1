"""An incremental rosbag2 (MCAP) recorder of serialized messages (no ROS import here).

:class:`IncrementalRecorder` writes messages as they arrive into the new bag directory OUT
itself (``OUT/OUT.mcap``, refused if OUT exists) and closes an MCAP chunk (and flushes the
file) at least every ``flush_interval`` seconds, so that the file on disk is a valid MCAP prefix
(every closed chunk readable by a streaming MCAP reader) while recording; :meth:`close` writes
the summary, footer and metadata.yaml. A recording without metadata.yaml is one that did not
end (a crash, SIGKILL): ``rover-stability reindex OUT`` (bag/reindex.py) recovers it up to its
last complete chunk. The bag's ``custom_data`` says how the recording ended
(``rover_stability.recording_status``: ``complete``, ``interrupted (SIGINT)``, ...).

Log time (:class:`LogTime`, per topic): the message's header stamp (the /stability/* messages
start with a std_msgs/Header), the first element's header stamp (visualization_msgs/MarkerArray),
or the newest log time recorded so far (a message stamped on another clock, such as the node's
/diagnostics, on the wall clock), so that recordings, input bags and evaluate's outputs share one
clock.
"""
from __future__ import annotations

import shutil
import struct
import time
from enum import Enum
from pathlib import Path
from typing import Any

from rover_stability.bag import bag_io as bagio
from rover_stability.pipeline.stamps import stamp_ns

STATUS_KEY = "rover_stability.recording_status"


class LogTime(Enum):
    """Where a recorded message's log time comes from."""

    HEADER = "header"                 #: its header stamp (the message starts with std_msgs/Header)
    FIRST_ELEMENT = "first_element"   #: the header stamp of its first element (a sequence of such messages)
    RECORDING = "recording"           #: the newest log time recorded so far (its stamp is on another clock)


#: Log time of the recorded types that do not start with a std_msgs/Header.
TYPE_LOG_TIME: dict[str, LogTime] = {"visualization_msgs/msg/MarkerArray": LogTime.FIRST_ELEMENT}


def header_stamp_ns(data: bytes, offset: int = 4) -> int:
    """The header stamp (ns) of a CDR-serialized message whose first field is a std_msgs/Header:
    int32 sec, uint32 nanosec right after the 4-byte encapsulation header (`offset` 8: of the
    first element of a sequence of such messages, after its uint32 length)."""
    if len(data) < offset + 8:
        raise ValueError(f"serialized message too short ({len(data)} bytes) for a header")
    little = data[1] & 1  # encapsulation kind: 0x0001 CDR_LE, 0x0000 CDR_BE
    sec, nanosec = struct.unpack_from("<iI" if little else ">iI", data, offset)
    return stamp_ns(sec, nanosec)


def message_stamp_ns(data: bytes, log_time: LogTime) -> int | None:
    """The stamp (ns) a serialized message carries on the recording's clock, or None (no stamp
    on that clock: LogTime.RECORDING, or an empty sequence)."""
    if log_time is LogTime.HEADER:
        return header_stamp_ns(data)
    if log_time is LogTime.FIRST_ELEMENT:
        if len(data) < 8:
            raise ValueError(f"serialized message too short ({len(data)} bytes) for a sequence")
        count = struct.unpack_from("<I" if data[1] & 1 else ">I", data, 4)[0]
        return header_stamp_ns(data, offset=8) if count else None
    return None


def qos_from_rclpy(profile: Any) -> Any:
    """rosbags Qos of an rclpy QoSProfile (as reported by get_publishers_info_by_topic);
    infinite or unset durations become rosbag2's unset (0, 0)."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    def qtime(duration: Any) -> QosTime:
        ns = int(getattr(duration, "nanoseconds", 0))
        if ns <= 0 or ns >= 2**62:
            return QosTime(0, 0)
        return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)

    return Qos(history=QosHistory(int(profile.history)), depth=int(profile.depth),
               reliability=QosReliability(int(profile.reliability)),
               durability=QosDurability(int(profile.durability)),
               deadline=qtime(profile.deadline), lifespan=qtime(profile.lifespan),
               liveliness=QosLiveliness(int(profile.liveliness)),
               liveliness_lease_duration=qtime(profile.liveliness_lease_duration),
               avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))


class IncrementalRecorder:
    """Record serialized messages into the new bag directory `out` (see the module docstring);
    `start_ns`: the log time of a LogTime.RECORDING message before anything else was written.

    Not thread-safe: call add_topic/write from one thread (e.g. the executor's), close after
    that thread stopped writing."""

    def __init__(self, out: Path, *, flush_interval: float = 0.5, compress: bool = True,
                 custom_data: dict[str, str] | None = None, start_ns: int | None = None) -> None:
        from rover_stability.bag.typestore import typestore

        self.out = Path(out)
        self.flush_interval = float(flush_interval)
        self._store = typestore()
        bagio.check_new_output(self.out)
        self.out.parent.mkdir(parents=True, exist_ok=True)
        self._writer = bagio.open_writer(self.out, compress=compress)
        self._writer.open()
        for key, value in (custom_data or {}).items():
            self._writer.set_custom_data(key, value)
        self._connections: dict[str, Any] = {}
        self._log_time: dict[str, LogTime] = {}
        self.counts: dict[str, int] = {}
        self._latest_ns = start_ns
        self._last_flush = time.monotonic()
        self.closed = False

    @property
    def mcap(self) -> Path:
        """The MCAP file being written (``OUT/OUT.mcap``)."""
        return self.out / f"{self.out.name}.mcap"

    def add_topic(self, topic: str, msgtype: str, qos: list[Any], *, log_time: LogTime | None = None) -> None:
        """Register a topic (its type must be in bags.typestore()) with its offered QoS; `log_time`
        default: TYPE_LOG_TIME's for the type, else LogTime.HEADER."""
        self._connections[topic] = self._writer.add_connection(topic, msgtype, typestore=self._store,
                                                              offered_qos_profiles=list(qos))
        self._log_time[topic] = log_time or TYPE_LOG_TIME.get(msgtype, LogTime.HEADER)
        self.counts[topic] = 0

    def write(self, topic: str, data: bytes, stamp_ns: int | None = None) -> int:
        """Write one serialized message; log time = `stamp_ns`, else from the topic's LogTime
        (a message without a stamp on the recording's clock: the newest log time so far, or
        start_ns). Returns the log time."""
        ns = message_stamp_ns(data, self._log_time[topic]) if stamp_ns is None else int(stamp_ns)
        if ns is None:
            ns = self._latest_ns if self._latest_ns is not None else header_stamp_ns(data)
        self._writer.write(self._connections[topic], ns, bytes(data))
        self.counts[topic] += 1
        if self._latest_ns is None or ns > self._latest_ns:
            self._latest_ns = ns
        self.flush_if_due()
        return ns

    def flush_if_due(self) -> None:
        """:meth:`flush` when the last one is `flush_interval` s old (call it from a timer of the
        writing thread too, so that a chunk is closed when messages stop coming)."""
        if not self.closed and time.monotonic() - self._last_flush >= self.flush_interval:
            self.flush()

    def flush(self) -> None:
        """Close the pending MCAP chunk and flush the file: everything written so far is on disk
        as complete chunks. (rosbags' McapWriter closes chunks only at 1 MiB; this uses its
        close_chunk.)"""
        storage = getattr(self._writer, "storage", None)
        if storage is not None and hasattr(storage, "close_chunk") and storage.chunk.msgs:
            storage.close_chunk()
            storage.bio.flush()
        self._last_flush = time.monotonic()

    def close(self, status: str = "complete") -> Path:
        """Finish the bag (summary, footer, metadata.yaml with custom_data status). Returns `out`."""
        if self.closed:
            return self.out
        self._writer.set_custom_data(STATUS_KEY, status)
        self._writer.close()
        self.closed = True
        return self.out

    def abort(self) -> None:
        """Drop the recording (removes `out`, which this recorder created)."""
        if not self.closed:
            self._writer.abort()
            self.closed = True
        shutil.rmtree(self.out, ignore_errors=True)
