"""Jumps back in time (pure Python, no ROS): the one rule, for the node and evaluate alike.

A message whose header stamp is more than ``time_jump_tolerance`` behind the newest stamp
received on any input since the last jump is a jump (a bag that loops, a simulator reset, a
clock correction): the pipeline clears every buffer and estimator state, as tf2 clears its
buffer on a jump back in time, and resumes on the new timeline from that message on. A smaller
step back is no jump: the input's stamp guard refuses it as before ("stamp went backwards").

:class:`TimeJumpDetector` is fed every input message in the order it arrives (the node's
callbacks; evaluate's recording order, bag log time) and says which ones start a new timeline;
:func:`timelines` applies it to a recording.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from rover_stability.pipeline.stamps import format_stamp, ns_from_seconds, seconds


@dataclass(frozen=True)
class TimeJump:
    """One jump: the input kind and stamp (ns) of the message that jumped, and the newest stamp
    (ns) before it."""

    kind: str
    stamp_ns: int
    newest_ns: int

    def describe(self) -> str:
        """One log line about the jump."""
        return (f"time jump: {self.kind} stamp {format_stamp(self.stamp_ns)} s is "
                f"{seconds(self.newest_ns - self.stamp_ns):.3f} s behind the newest input stamp "
                f"{format_stamp(self.newest_ns)} s: buffers and estimators cleared, resuming on the new timeline")


class TimeJumpDetector:
    """The newest stamp since the last jump, and the jumps (see the module docstring)."""

    def __init__(self, tolerance: float) -> None:
        self.tolerance_ns = ns_from_seconds(tolerance)
        self.newest_ns: Optional[int] = None
        self.count = 0
        self.last: Optional[TimeJump] = None

    def jumps(self, stamp_ns: int) -> bool:
        """Whether a message stamped `stamp_ns` (ns) would start a new timeline (nothing changed)."""
        return self.newest_ns is not None and stamp_ns < self.newest_ns - self.tolerance_ns

    def check(self, kind: str, stamp_ns: int) -> Optional[TimeJump]:
        """Feed one message's stamp (ns); the TimeJump when it starts a new timeline, else None."""
        newest = self.newest_ns
        if self.jumps(stamp_ns):
            assert newest is not None
            jump = TimeJump(str(kind), int(stamp_ns), newest)
            self.newest_ns = int(stamp_ns)
            self.count += 1
            self.last = jump
            return jump
        if newest is None or stamp_ns > newest:
            self.newest_ns = int(stamp_ns)
        return None


def timelines(kinds: list[str], stamps_ns: np.ndarray, tolerance: float) -> np.ndarray:
    """The timeline (0, 1, ...) of each message of a recording given in arrival order (kinds,
    stamps (m,) int64): a new one from every jump on."""
    detector = TimeJumpDetector(tolerance)
    out = np.zeros(len(kinds), dtype=np.int64)
    current = 0
    for i, (kind, ns) in enumerate(zip(kinds, np.asarray(stamps_ns, dtype=np.int64).tolist())):
        if detector.check(kind, ns) is not None:
            current += 1
        out[i] = current
    return out
