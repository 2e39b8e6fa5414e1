"""Header stamps: integer nanoseconds end to end (the one place for stamp conversions).

A ROS header stamp (builtin_interfaces/Time: sec, nanosec) is held as one Python int of
nanoseconds from the node's or the bag's messages to the CycleResult and back into the output
headers, so a stamp round-trips exactly. Seconds (float) appear only for durations (dt, ages,
timeouts) and for the results table's time axis.
"""
from __future__ import annotations

NS_PER_S = 1_000_000_000


def stamp_ns(sec: int, nanosec: int) -> int:
    """builtin_interfaces/Time fields -> nanoseconds (int, exact)."""
    return int(sec) * NS_PER_S + int(nanosec)


def split_ns(ns: int) -> tuple[int, int]:
    """Nanoseconds -> (sec, nanosec) of builtin_interfaces/Time (0 <= nanosec < 1e9)."""
    sec, nanosec = divmod(int(ns), NS_PER_S)
    return sec, nanosec


def seconds(ns: int) -> float:
    """Nanoseconds (a stamp or a duration) -> seconds (float)."""
    return int(ns) * 1e-9


def ns_from_seconds(t: float) -> int:
    """Seconds (float) -> nanoseconds, rounded to the nearest (durations, timeouts, scenario times)."""
    return int(round(float(t) * NS_PER_S))


def format_stamp(ns: int) -> str:
    """A stamp as exact seconds with nine decimals (``1700000000.050000000``) for messages."""
    sec, nanosec = split_ns(ns)
    return f"{sec}.{nanosec:09d}"
