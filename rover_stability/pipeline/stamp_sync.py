"""Stamp synchronisation of the node's inputs (ROS-free): hold joint states until their inputs arrived.

Under ``sync_policy: stamp`` the node holds each joint state (FIFO) until every input the cycle
needs (terrain, and the IMU when it is required) has a message stamped at or after it, or until
``timeout`` seconds of wall time passed (:class:`StampSynchronizer`, one message at a time). For a
recording, :func:`release_log_times` gives the same rule's times over the whole recording: evaluate
with sync_policy stamp moves each joint state to the log time that node runs it
(bag_io.InputArrays.held_by_stamp_sync), so its order of work is that node's, a sample logged
after a joint state it is stamped before included (test/pipeline/test_stamp_sync_arrival.py).

A held joint state is taken in after inputs that arrived while it waited, so its time-jump check
(pipeline/time_jump.py: arrival order) is made when it arrives, not when it is released (else a
held joint state older than those inputs by more than time_jump_tolerance, e.g. a probe before
a replay, would clear the buffers the replay's first cycles need); a message that is a jump
first releases every held joint state (:meth:`StampSynchronizer.flush`: the old timeline's).
"""
from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from typing import Any, Optional

import numpy as np

from rover_stability.pipeline.stamps import ns_from_seconds


class StampSynchronizer:
    """FIFO of held joint states: (stamp ns, payload, wall time of arrival)."""

    def __init__(self, timeout: float, clock: Callable[[], float] = time.monotonic) -> None:
        self.timeout = float(timeout)
        self._clock = clock
        self._held: deque[tuple[int, Any, float]] = deque()

    def __len__(self) -> int:
        return len(self._held)

    def clear(self) -> None:
        self._held.clear()

    def hold(self, stamp_ns: int, payload: Any) -> None:
        """Hold a joint state that arrived now."""
        self._held.append((int(stamp_ns), payload, self._clock()))

    def release(self, latest_stamp: Callable[[str], Optional[int]], kinds: Sequence[str]) -> Iterator[tuple[int, Any]]:
        """Yield (stamp ns, payload) of the held joint states, oldest first, while the oldest is
        ready: every kind in `kinds` has a latest stamp (`latest_stamp(kind)`, ns or None) at or
        after it, or it has waited `timeout` s. Stops at the first one that is not ready."""
        while self._held:
            stamp, payload, arrived = self._held[0]
            ready = all((latest_stamp(k) if latest_stamp(k) is not None else -math.inf) >= stamp  # type: ignore[operator]
                        for k in kinds)
            if not ready and self._clock() - arrived < self.timeout:
                return
            self._held.popleft()
            yield stamp, payload

    def flush(self) -> Iterator[tuple[int, Any]]:
        """Yield (stamp ns, payload) of every held joint state, oldest first, ready or not (before
        a jump back in time: their inputs will not come on the new timeline)."""
        while self._held:
            stamp, payload, _arrived = self._held.popleft()
            yield stamp, payload


#: release_log_times' "never": a kind without a message stamped at or after the joint state.
_NEVER = np.iinfo(np.int64).max


def release_log_times(joint_stamp_ns: np.ndarray, joint_log_ns: np.ndarray,
                      waits: Sequence[tuple[np.ndarray, np.ndarray, int]], timeout: float) -> np.ndarray:
    """When a node under ``sync_policy: stamp`` runs each joint state of a recording, as a log time:
    :meth:`StampSynchronizer.release`'s rule over the whole recording (evaluate's order of work,
    bag_io.InputArrays.held_by_stamp_sync). A joint state (stamp t, arrival log time L) runs at the
    first log time when every input it waits for has a newest stamp at or after t (right after the
    message that made it so: bag_io.ARRIVAL_KINDS puts a joint state after the inputs logged with
    it), or at L + timeout (the node's drain timer: log time for wall time), and never before the
    joint state held before it (FIFO).

    joint_stamp_ns, joint_log_ns: (n,) int64, the joint states in arrival order. waits: per input
    kind waited for, (stamps (m,) int64 and log times (m,) int64 of its messages in arrival order,
    the log time from which the node waits for it: InputStage.required_kinds' "once a terrain
    message / a map has arrived", the kind's first log time, or the minimum int64 for always).
    The newest stamp is the running maximum of the kind's stamps (the stamp guard accepts only a
    stamp after the newest it accepted). Returns (n,) int64 non-decreasing log times >= L."""
    t = np.asarray(joint_stamp_ns, dtype=np.int64)
    log = np.asarray(joint_log_ns, dtype=np.int64)
    ready = log.copy()
    for stamps, logs, waited_from in waits:
        stamps = np.asarray(stamps, dtype=np.int64)
        logs = np.asarray(logs, dtype=np.int64)
        if stamps.size:
            newest = np.maximum.accumulate(stamps)
            first = np.searchsorted(newest, t, side="left")          # the first message stamped >= t
            at = np.where(first < stamps.size, logs[np.minimum(first, stamps.size - 1)], _NEVER)
        else:
            at = np.full(t.shape, _NEVER, dtype=np.int64)
        ready = np.maximum(ready, np.where(log >= waited_from, at, log))
    held = np.minimum(ready, log + ns_from_seconds(timeout))
    return np.maximum.accumulate(held) if held.size else held
