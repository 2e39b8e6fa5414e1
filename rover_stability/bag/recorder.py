"""An incremental rosbag2 (MCAP) recorder of serialized messages (no ROS import here).

:class:`IncrementalRecorder` writes messages as they arrive into a bag under a temporary name
next to OUT, closes an MCAP chunk (and flushes the file) at least every ``flush_interval``
seconds, so that the file on disk is a valid MCAP prefix (every closed chunk readable by a
streaming MCAP reader) while recording; :meth:`close` writes the summary, footer and
metadata.yaml and renames the bag to OUT. The bag's ``custom_data`` says how the recording
ended (``rover_stability.recording_status``: ``complete``, ``interrupted (SIGINT)``, ...).

Log time = the message's header stamp (every recorded type starts with a std_msgs/Header), so
that recordings, input bags and evaluate's outputs share one clock.
"""
from __future__ import annotations

import struct
import time
from pathlib import Path
from typing import Any

from rover_stability.bag import bag_io as bagio
from rover_stability.pipeline.stamps import stamp_ns

STATUS_KEY = "rover_stability.recording_status"


def header_stamp_ns(data: bytes) -> int:
    """The header stamp (ns) of a CDR-serialized message whose first field is a std_msgs/Header:
    int32 sec, uint32 nanosec right after the 4-byte encapsulation header."""
    if len(data) < 12:
        raise ValueError(f"serialized message too short ({len(data)} bytes) for a header")
    little = data[1] & 1  # encapsulation kind: 0x0001 CDR_LE, 0x0000 CDR_BE
    sec, nanosec = struct.unpack_from("<iI" if little else ">iI", data, 4)
    return stamp_ns(sec, nanosec)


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
    """Record serialized messages into the new bag directory `out` (see the module docstring).

    Not thread-safe: call add_topic/write from one thread (e.g. the executor's), close after
    that thread stopped writing."""

    def __init__(self, out: Path, flush_interval: float = 0.5, compress: bool = True,
                 custom_data: dict[str, str] | None = None) -> None:
        from rover_stability.bag.typestore import typestore

        self.out = Path(out)
        self.flush_interval = float(flush_interval)
        self._store = typestore()
        self._staged = bagio.StagedOutput(self.out)
        self._writer = bagio.open_writer(self._staged.staging, compress=compress)
        self._writer.open()
        for key, value in (custom_data or {}).items():
            self._writer.set_custom_data(key, value)
        self._connections: dict[str, Any] = {}
        self.counts: dict[str, int] = {}
        self._last_flush = time.monotonic()
        self.closed = False

    @property
    def staging(self) -> Path:
        """Where the bag is written until close (``<parent>/.<name>.partial-XXXX/<name>``)."""
        return self._staged.staging

    def add_topic(self, topic: str, msgtype: str, qos: list[Any]) -> None:
        """Register a topic (its type must be in bags.typestore()) with its offered QoS."""
        self._connections[topic] = self._writer.add_connection(topic, msgtype, typestore=self._store,
                                                              offered_qos_profiles=list(qos))
        self.counts[topic] = 0

    def write(self, topic: str, data: bytes, stamp_ns: int | None = None) -> int:
        """Write one serialized message; log time = `stamp_ns` or its header stamp. Returns the
        log time."""
        ns = header_stamp_ns(data) if stamp_ns is None else int(stamp_ns)
        self._writer.write(self._connections[topic], ns, bytes(data))
        self.counts[topic] += 1
        if time.monotonic() - self._last_flush >= self.flush_interval:
            self.flush()
        return ns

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
        """Finish the bag (summary, footer, metadata.yaml with custom_data status) and rename it
        to `out`. Returns `out`."""
        if self.closed:
            return self.out
        self._writer.set_custom_data(STATUS_KEY, status)
        self._writer.close()
        self.closed = True
        return self._staged.commit()

    def abort(self) -> None:
        """Drop the recording (nothing is left under `out`)."""
        if not self.closed:
            self._writer.abort()
            self.closed = True
        self._staged.discard()
