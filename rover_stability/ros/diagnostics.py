"""/diagnostics of the ``stability_monitor`` node (diagnostic_msgs/DiagnosticArray).

Two statuses per period: ``stability_monitor: inputs`` (per input: rate over the last period,
age of the newest stamp, received, refused and lost messages since activation; WARN while an
input gets no message or loses more than ``loss_warn_fraction`` of its messages in the period,
ros/input_losses.py) and ``stability_monitor: stability`` (cycles, UNKNOWN
cycles, compute time per cycle, IMU-vs-kinematic tilt discrepancy, level, reason and the terrain
source of the latest cycle: topic or support_plane).

Beside them, the node's log: :class:`WarningThrottle` decides which warning about a kind of
problem is due (at most one per ``warning_throttle`` s per kind).
"""
from __future__ import annotations

import math
import re
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from std_msgs.msg import Header

from rover_stability.model.margins import ALARM, LEVEL_NAMES, OK, UNKNOWN, WARN
from rover_stability.pipeline.cycle_result import CycleResult
from rover_stability.pipeline.stamps import seconds
from rover_stability.ros.input_losses import LossCounter, losing

HARDWARE_ID = "rover_stability"
#: Kinds of problem WarningThrottle remembers (the least recently logged is forgotten first).
MAX_WARNING_KINDS = 256
#: The numbers in a reason (so "stamp went backwards by 0.004 s" and "... by 0.01 s" are one kind).
_NUMBER = re.compile(r"-?\d+(\.\d+)?(e-?\d+)?")
_DIAG_LEVEL: dict[int, bytes] = {OK: DiagnosticStatus.OK, WARN: DiagnosticStatus.WARN, ALARM: DiagnosticStatus.ERROR,
               UNKNOWN: DiagnosticStatus.STALE}


@dataclass
class InputStats:
    """Arrivals of one input topic (since the node's activation)."""

    count: int = 0             # since the last report
    total: int = 0
    bad: int = 0               # messages the pipeline refused
    newest_stamp: Optional[int] = None
    last_arrival: Optional[float] = None  # monotonic wall time
    losses: LossCounter = field(default_factory=LossCounter)

    def arrived(self, stamp: int, sequence: Optional[int] = None) -> None:
        """A message with header stamp `stamp` (ns) and publication sequence number `sequence`
        (None: the RMW gives none) arrived."""
        self.count += 1
        self.total += 1
        self.newest_stamp = stamp if self.newest_stamp is None else max(self.newest_stamp, stamp)
        self.last_arrival = time.monotonic()
        self.losses.arrived(stamp, sequence)

    def refused(self) -> None:
        self.bad += 1

    def undecodable(self, sequence: Optional[int] = None) -> None:
        """Bytes that are no such message arrived: refused, and their sequence number noted (so
        the next message shows no gap for them)."""
        self.bad += 1
        self.losses.arrived(None, sequence)


@dataclass
class CycleStats:
    """Cycles since the last report, and the latest state."""

    count: int = 0
    unknown: int = 0
    total: int = 0
    compute: list[float] = field(default_factory=list)
    latest: Optional[CycleResult] = None
    level: int = UNKNOWN
    reason: str = "no cycle yet"

    @property
    def discrepancy(self) -> float:
        """The latest cycle's attitude discrepancy (rad; NaN before the first): read here, once
        per report, so the pipeline computes it only for the cycles reported."""
        return math.nan if self.latest is None else float(self.latest.attitude_discrepancy)  # type: ignore[arg-type]

    def add(self, result: CycleResult) -> None:
        self.count += 1
        self.total += 1
        self.unknown += result.level == UNKNOWN
        self.compute.append(result.compute_time)
        self.latest = result
        self.level = result.level
        self.reason = result.reason


def _kv(key: str, value: object) -> KeyValue:
    if isinstance(value, float):
        text = "nan" if math.isnan(value) else f"{value:.6g}"
    else:
        text = str(value)
    return KeyValue(key=key, value=text)


def build(now_ns: int, period: float, inputs: dict[str, InputStats], cycles: CycleStats,
          required: tuple[str, ...], held: int, header: Header, *, loss_warn_fraction: float = 0.01,
          time_jumps: int = 0) -> DiagnosticArray:
    """The DiagnosticArray of one period (now_ns: ROS time in ns); resets the per-period counters.
    time_jumps: the jumps back in time since the pipeline started (pipeline/time_jump.py)."""
    status_in = DiagnosticStatus(name="stability_monitor: inputs", hardware_id=HARDWARE_ID)
    missing, lossy = [], []
    for name, st in inputs.items():
        age = math.nan if st.newest_stamp is None else seconds(now_ns - st.newest_stamp)
        received, lost = st.losses.period()
        status_in.values += [_kv(f"{name} rate (Hz)", st.count / period), _kv(f"{name} age (s)", age),
                             _kv(f"{name} received", st.total), _kv(f"{name} refused", st.bad),
                             _kv(f"{name} lost", st.losses.lost)]
        if st.count == 0 and (name in required or name == "joint_states"):
            missing.append(name)
        if losing(received, lost, loss_warn_fraction):
            lossy.append(f"{name} {lost} of {received + lost}")
        st.count = 0
    status_in.values.append(_kv("joint states held for sync", held))
    status_in.values.append(_kv("time jumps", time_jumps))
    status_in.level = DiagnosticStatus.WARN if missing or lossy else DiagnosticStatus.OK
    problems = ((["no message in the last period: " + ", ".join(missing)] if missing else [])
                + (["messages lost in the last period: " + ", ".join(lossy)] if lossy else []))
    status_in.message = "; ".join(problems) if problems else "inputs arriving"

    status_st = DiagnosticStatus(name="stability_monitor: stability", hardware_id=HARDWARE_ID)
    comp = cycles.compute
    mean = sum(comp) / len(comp) if comp else math.nan
    status_st.values = [
        _kv("cycles (Hz)", cycles.count / period), _kv("cycles", cycles.total),
        _kv("unknown cycles in period", cycles.unknown),
        _kv("compute time mean (ms)", mean * 1e3), _kv("compute time max (ms)", max(comp) * 1e3 if comp else math.nan),
        _kv("attitude discrepancy (rad)", cycles.discrepancy),
        _kv("attitude discrepancy (deg)", math.degrees(cycles.discrepancy)),
        _kv("level", LEVEL_NAMES[cycles.level]), _kv("reason", cycles.reason),
        _kv("lifted wheels", ", ".join(cycles.latest.lifted_wheels) if cycles.latest is not None
            and cycles.latest.lifted_wheels else "none"),
        _kv("terrain source", (getattr(cycles.latest, "terrain_source", "") or "none") if cycles.latest else "none"),
        _kv("terrain fallback", "; ".join(getattr(cycles.latest, "terrain_notes", ())) or "none"
            if cycles.latest is not None else "none"),
    ]
    status_st.level = _DIAG_LEVEL[cycles.level]
    status_st.message = LEVEL_NAMES[cycles.level] + (f": {cycles.reason}" if cycles.reason else "")
    cycles.count = 0
    cycles.unknown = 0
    cycles.compute = []
    return DiagnosticArray(header=header, status=[status_in, status_st])


class WarningThrottle:
    """Which warnings about bad input are due: at most one per `period_s` (monotonic wall time)
    per kind of problem, a kind being the reason with its numbers replaced (:meth:`kind`); a
    new kind is due at once.

    The node asks before it calls the logger, because rclpy's own throttling
    (``throttle_duration_sec``) decides only after it has located the call site through the
    Python stack, which costs ~0.8 ms per call here, suppressed or not: a warning on every
    cycle of bad input (an UNKNOWN cycle at 500 Hz) would take most of the cycle's time."""

    def __init__(self, period_s: float, clock: Callable[[], float] = time.monotonic) -> None:
        self.period_s = float(period_s)
        self._clock = clock
        self._logged_at: dict[str, float] = {}   # kind -> when last logged, least recent first

    @staticmethod
    def kind(reason: str) -> str:
        """The kind of problem of `reason`: its numbers replaced by '#'."""
        return _NUMBER.sub("#", reason)

    def due(self, kind: str) -> bool:
        """Whether a warning of `kind` may be logged now (then it counts as logged)."""
        now = self._clock()
        last = self._logged_at.get(kind)
        if last is not None and now - last < self.period_s:
            return False
        if last is not None:
            del self._logged_at[kind]             # to the end: the most recently logged
        elif len(self._logged_at) >= MAX_WARNING_KINDS:
            del self._logged_at[next(iter(self._logged_at))]
        self._logged_at[kind] = now
        return True
