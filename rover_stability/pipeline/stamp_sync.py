"""Stamp synchronisation of the node's inputs (ROS-free): hold joint states until their inputs arrived.

Under ``sync_policy: stamp`` the node holds each joint state (FIFO) until every input the cycle
needs (terrain, and the IMU when it is required) has a message stamped at or after it, or until
``timeout`` seconds of wall time passed; the cycles then see the same inputs as an offline
StabilityPipeline.run_messages over the same messages, whatever the arrival order across topics.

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
