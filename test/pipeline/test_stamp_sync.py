"""The node's stamp synchronisation and the input stage's stamp guard, without DDS."""
from __future__ import annotations

from typing import Optional

from test_time_jump import FLAT, IMU, JOINT

from rover_stability.model.margins import OK, UNKNOWN
from rover_stability.model.rover_parameters import load_params
from rover_stability.pipeline.config import PipelineConfig
from rover_stability.pipeline.input_stage import StampGuard
from rover_stability.pipeline.reasons import Reason, ReasonCode, reason_text
from rover_stability.pipeline.stability_pipeline import StabilityPipeline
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


# --- a held joint state and the time-jump check (pipeline/stamp_sync.py, time_jump.py) ------------
S = 1_000_000_000
#: the node's handshake probes (test/ros/test_node.py PROBE_T0) and a replay's stamps long after
PROBE, DATA, DT = 100 * S, 1_700_000_099 * S, 50_000_000


def _data_steps(n: int) -> list[tuple[str, int, dict]]:
    """n steps of the test_time_jump inputs (IMU and terrain, then the joint state, at one stamp)."""
    return [m for k in range(n) for m in (("imu", DATA + k * DT, IMU), ("terrain", DATA + k * DT, FLAT),
                                          ("joint_states", DATA + k * DT, JOINT))]


def _node_order(messages: list[tuple[str, int, dict]], *, check_at_arrival: bool) -> list:
    """The node's stamp-sync path (ros/node.StabilityMonitor._on_message/_drain) on a pipeline,
    messages in arrival order: inputs taken in at once, joint states held until the IMU and the
    terrain have a stamp at or after them (no timeout here: the probes wait, as with a long
    sync_timeout), then taken in and cycled. check_at_arrival: the time-jump check of a held joint
    state when it arrives (the fix); False: when it is taken in (the node before, whose first
    cycles after the probes lost their IMU and terrain)."""
    p = StabilityPipeline(load_params(), PipelineConfig(terrain_source="topic"))
    sync = StampSynchronizer(1e9, clock=lambda: 0.0)
    results = []

    def drain(held) -> None:
        for stamp, payload in held:
            p.on_joint_state(stamp, **payload, time_checked=check_at_arrival)
            results.append(p.cycle(stamp))

    for kind, ns, payload in messages:
        if len(sync) and kind != "joint_states" and p.starts_new_timeline(ns):
            drain(sync.flush())
        if kind == "joint_states":
            if check_at_arrival:
                p.check_time(kind, ns)
            sync.hold(ns, payload)
        else:
            p.feed(kind, ns, payload)
        drain(sync.release(p.latest_stamp, p.required_kinds()))
    return results


def test_joint_states_held_across_a_forward_jump_keep_the_inputs_of_the_cycles_after_them() -> None:
    """Probe joint states (no IMU, no terrain: held) before a replay's data: released by the data's
    first inputs, they are older than those by far more than time_jump_tolerance; checked when
    taken in they were a jump back in time that cleared the data's first inputs."""
    probes = [("joint_states", PROBE, JOINT)] * 3
    data = _data_steps(6)
    # the data's joint states are published first within a step (the map test's order)
    arrival = probes + [m for k in range(6) for m in (data[3 * k + 2], data[3 * k], data[3 * k + 1])]
    expected = StabilityPipeline(load_params(), PipelineConfig(terrain_source="topic")).run_messages(data)
    got = _node_order(arrival, check_at_arrival=True)
    assert len(got) == 3 + 6
    # the first data cycle: UNKNOWN as the reference's, the joint estimator reset by the stamp gap
    # after the probes (the reference has no probes: "first joint state")
    assert got[3].level == UNKNOWN and got[3].reason.startswith("estimating joint accelerations")
    assert [(r.stamp_ns, r.level, r.reason) for r in got[4:]] == [(r.stamp_ns, r.level, r.reason) for r in expected[1:]]
    assert [r.level for r in expected] == [UNKNOWN] + [OK] * 5
    # the cause, shown: the same arrival with the check when the joint state is taken in
    before = _node_order(arrival, check_at_arrival=False)
    assert "no imu at or before the joint-state stamp" in before[3].reason
    assert sum(r.level == UNKNOWN for r in before[3:]) > 1


def test_a_jump_back_releases_the_held_joint_states_first() -> None:
    """A held joint state of the old timeline is cycled before a jump's message clears the buffers."""
    data = _data_steps(3)
    later = DATA + 3 * DT
    arrival = data + [("imu", later, IMU), ("joint_states", later + DT, JOINT),      # held: no terrain yet
                      ("imu", DATA - 10 * S, IMU)]                                    # a loop: 10 s back
    got = _node_order(arrival, check_at_arrival=True)
    assert [r.stamp_ns for r in got] == [DATA, DATA + DT, DATA + 2 * DT, later + DT]
    assert "no terrain received" not in got[-1].reason      # cycled on the old timeline, its terrain stale
    sync = StampSynchronizer(1.0, clock=lambda: 0.0)
    sync.hold(1, "a")
    sync.hold(2, "b")
    assert list(sync.flush()) == [(1, "a"), (2, "b")] and len(sync) == 0
