"""The node's stamp synchronisation and the input stage's stamp guard, without DDS."""
from __future__ import annotations

from typing import Optional

from rover_stability.pipeline.input_stage import StampGuard
from rover_stability.pipeline.reasons import Reason, ReasonCode, reason_text
from rover_stability.pipeline.stamp_sync import StampSynchronizer
from rover_stability.pipeline.stamps import format_stamp, ns_from_seconds, seconds, split_ns, stamp_ns


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_held_joint_states_wait_for_every_required_input() -> None:
    clock = Clock()
    sync = StampSynchronizer(0.1, clock=clock)
    latest: dict[str, Optional[int]] = {"imu": None, "terrain": None}
    sync.hold(10, "j10")
    sync.hold(20, "j20")
    assert list(sync.release(latest.get, ("imu", "terrain"))) == []
    latest["imu"] = 25
    assert list(sync.release(latest.get, ("imu", "terrain"))) == []      # terrain still missing
    latest["terrain"] = 15
    assert list(sync.release(latest.get, ("imu", "terrain"))) == [(10, "j10")]  # 20 waits for terrain
    assert len(sync) == 1
    latest["terrain"] = 20
    assert list(sync.release(latest.get, ("imu", "terrain"))) == [(20, "j20")]
    assert len(sync) == 0


def test_a_held_joint_state_is_released_after_the_timeout_in_order() -> None:
    clock = Clock()
    sync = StampSynchronizer(0.1, clock=clock)
    sync.hold(10, "a")
    clock.t += 0.05
    sync.hold(20, "b")
    assert list(sync.release(lambda kind: None, ("terrain",))) == []
    clock.t += 0.06                                   # a has waited 0.11 s, b 0.06 s
    assert list(sync.release(lambda kind: None, ("terrain",))) == [(10, "a")]
    clock.t += 0.05
    assert list(sync.release(lambda kind: None, ("terrain",))) == [(20, "b")]
    sync.hold(30, "c")
    sync.clear()
    assert len(sync) == 0


def test_stamp_guard_refuses_repeated_and_older_stamps() -> None:
    guard = StampGuard("imu")
    assert guard.check(5) is None
    guard.accept(1_700_000_000_050_000_000)
    assert guard.check(1_700_000_000_050_000_001) is None
    assert reason_text([guard.check(1_700_000_000_050_000_000)]) == (
        "imu stamp went backwards (1700000000.050000000 s after the last accepted 1700000000.050000000 s)")
    assert reason_text([guard.check(1)]).startswith("imu stamp went backwards (0.000000001 s")
    assert guard.check(1) == Reason(ReasonCode.IMU_BACKWARDS, "", 1, 1_700_000_000_050_000_000)


def test_stamps_round_trip_exactly() -> None:
    for sec, nanosec in ((0, 0), (1_700_000_000, 50_000_000), (2**31 - 1, 999_999_999)):
        ns = stamp_ns(sec, nanosec)
        assert split_ns(ns) == (sec, nanosec)
        assert format_stamp(ns) == f"{sec}.{nanosec:09d}"
    assert ns_from_seconds(0.05) == 50_000_000 and seconds(50_000_000) == 0.05
