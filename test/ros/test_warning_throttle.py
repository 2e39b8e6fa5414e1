"""ros/diagnostics.WarningThrottle: which warnings about bad input the node logs (one per period
per kind of problem, a new kind at once), on a hand-driven clock."""
from __future__ import annotations

from rover_stability.ros.diagnostics import MAX_WARNING_KINDS, WarningThrottle


class _Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_one_warning_per_period_per_kind_and_a_new_kind_at_once() -> None:
    clock = _Clock()
    throttle = WarningThrottle(2.0, clock)
    stale = WarningThrottle.kind("imu older than 0.2 s")
    assert stale == WarningThrottle.kind("imu older than 0.35 s") == "imu older than # s"
    assert WarningThrottle.kind("stamp went backwards by -1.5e-3 s") == "stamp went backwards by # s"
    assert throttle.due(stale) is True
    clock.t += 1.99
    assert throttle.due(stale) is False                      # within the period: suppressed
    assert throttle.due("imu orientation quaternion is zero") is True   # another kind: at once
    clock.t += 0.01
    assert throttle.due(stale) is True                       # 2.0 s after the last one logged
    clock.t += 1.0
    assert throttle.due(stale) is False
    throttle.period_s = 0.5                                  # a parameter change applies at once
    assert throttle.due(stale) is True


def test_the_least_recently_logged_kind_is_forgotten_first() -> None:
    clock = _Clock()
    throttle = WarningThrottle(10.0, clock)
    kinds = [f"problem {chr(65 + i % 26)}{i // 26}" for i in range(MAX_WARNING_KINDS)]
    assert all(throttle.due(k) for k in kinds)
    clock.t += 1.0
    assert throttle.due(kinds[0]) is False                   # remembered (and not moved: not logged)
    assert throttle.due("one kind too many") is True         # forgets kinds[0], the least recent
    assert throttle.due(kinds[0]) is True                    # forgotten: a new kind again
    assert throttle.due(kinds[2]) is False                   # still remembered
