"""Lost input messages of the ``stability_monitor`` node, counted per input (ROS-free).

Two sources, per message:

* **Publication sequence numbers** (``MessageInfo['publication_sequence_number']`` of a
  subscription callback that takes (msg, info); Fast DDS gives them): each publisher numbers
  its messages 1, 2, 3, ...; a jump from s to s + k + 1 means k messages of that publisher never
  reached the callback (lost on the wire, or overwritten in a full keep-last queue). rclpy's
  MessageInfo carries no publisher id here, so the publishers are told apart by their numbers:
  a message continues the stream whose last number is the largest below its own; a number at
  or below every stream's last starts a new stream (another publisher, or one restarted). The
  first message of a stream counts no loss (what a publisher sent before we listened is not
  ours to count). With one publisher, the usual case, this is exact; with several it counts the
  total right as long as their numbers do not interleave within a gap.
* **Stamp gaps**, only for messages without a sequence number (an RMW that gives none): the
  input's period is the median of its last :data:`PERIOD_WINDOW` positive stamp steps; a step
  of more than :data:`STAMP_GAP_FACTOR` periods counts round(step / period) - 1 lost messages.
  No count before :data:`MIN_PERIOD_SAMPLES` steps were seen.

Counts are cumulative since the counter was made (the node makes one per input on activation);
:meth:`LossCounter.period` gives the losses and arrivals since the previous call (the node's
diagnostics period), :func:`losing` whether they exceed a fraction of the rate.
"""
from __future__ import annotations

import statistics
from collections import deque
from collections.abc import Mapping
from typing import Any, Optional

#: A stamp step longer than this many periods is a gap (messages without sequence numbers).
STAMP_GAP_FACTOR = 1.5
#: Stamp steps kept for the period's median, and how many are needed before gaps count.
PERIOD_WINDOW = 32
MIN_PERIOD_SAMPLES = 8
#: Publisher streams kept per input (the least recently continued is dropped).
MAX_STREAMS = 16
#: The MessageInfo key of the publication sequence number.
SEQUENCE_KEY = "publication_sequence_number"


def sequence_of(info: Optional[Mapping[str, Any]]) -> Optional[int]:
    """The publication sequence number of a MessageInfo (None: the RMW gives none)."""
    if not info:
        return None
    value = info.get(SEQUENCE_KEY)
    # rmw's "unsupported" is 0 or None; a real sequence starts at 1
    return int(value) if value else None


class LossCounter:
    """Lost messages of one input (see the module docstring)."""

    def __init__(self) -> None:
        self.received = 0
        self.lost = 0
        self.lost_by_sequence = 0
        self.lost_by_stamp = 0
        self._streams: list[int] = []               # last sequence number of each stream, LRU last
        self._last_stamp: Optional[int] = None
        self._steps: deque[int] = deque(maxlen=PERIOD_WINDOW)
        self._period_mark = (0, 0)                  # (received, lost) at the last period()

    def arrived(self, stamp_ns: Optional[int], sequence: Optional[int] = None) -> int:
        """One message arrived (header stamp in ns, None for bytes that did not decode; its
        publication sequence number or None); returns how many messages it shows lost."""
        self.received += 1
        if sequence is not None:
            lost = self._by_sequence(sequence)
        elif stamp_ns is not None:
            lost = self._by_stamp(int(stamp_ns))
        else:
            return 0
        self.lost += lost
        return lost

    def _by_sequence(self, seq: int) -> int:
        streams = self._streams
        if len(streams) == 1 and streams[0] == seq - 1:    # the usual case: one publisher, no gap
            streams[0] = seq
            return 0
        below = [i for i, last in enumerate(streams) if last < seq]
        if not below:                                   # a new publisher, or one restarted
            self._streams.append(seq)
            if len(self._streams) > MAX_STREAMS:
                self._streams.pop(0)
            return 0
        i = max(below, key=lambda j: self._streams[j])
        lost = seq - self._streams[i] - 1
        self._streams.pop(i)
        self._streams.append(seq)
        self.lost_by_sequence += lost
        return lost

    def _note_stamp(self, stamp: int) -> Optional[int]:
        """Record the stamp; the step (ns) from the newest earlier one, None if it is not newer."""
        last = self._last_stamp
        if last is not None and stamp <= last:
            return None
        self._last_stamp = stamp
        if last is None:
            return None
        step = stamp - last
        self._steps.append(step)
        return step

    @property
    def period_ns(self) -> Optional[float]:
        """The measured period (ns; the median of the recent stamp steps), None before enough."""
        return float(statistics.median(self._steps)) if len(self._steps) >= MIN_PERIOD_SAMPLES else None

    def _by_stamp(self, stamp: int) -> int:
        period = self.period_ns
        step = self._note_stamp(stamp)
        if step is None or period is None or step <= STAMP_GAP_FACTOR * period:
            return 0
        lost = max(0, round(step / period) - 1)
        self.lost_by_stamp += lost
        return lost

    def period(self) -> tuple[int, int]:
        """(received, lost) since the previous call (or since the counter was made)."""
        r0, l0 = self._period_mark
        self._period_mark = (self.received, self.lost)
        return self.received - r0, self.lost - l0


def losing(received: int, lost: int, fraction: float) -> bool:
    """Whether `lost` messages beside `received` ones (one period) are more than `fraction` of
    the input's rate (received + lost: what was sent)."""
    return lost > 0 and lost > fraction * (received + lost)
