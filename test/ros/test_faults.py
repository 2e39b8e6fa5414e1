"""Faults against the live ``stability_monitor`` (its own process, real DDS; docs/reliability.md):
a time jump back (a looping bag, a simulator reset) resumes on the new timeline, a small backward
step stays refused, and a soak at 200 Hz loses no margin and grows the node's memory by at most
5 MB (``soak``: 60 s, deselected by default like ``exhaustive``).

Expected levels and reasons are written out here from the issue's rules (a jump clears the
estimators: the first joint state of the new timeline has no acceleration yet), not taken from the
node's own pipeline.
"""
from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import pytest
from test_node import (  # noqa: F401 (fixtures)
    DT,
    T0,
    Driver,
    Monitor,
    driver_for,
    monitors,
    seconds,
    send_cycle,
)

from rover_stability.model.margins import OK, UNKNOWN

pytestmark = pytest.mark.ros


def _margin_at(d: Driver, t: float, timeout: float = 10.0) -> object:
    """The margin of the cycle stamped `t` (s), once it has arrived."""
    found: list[object] = []

    def arrived() -> bool:
        found[:] = [m for m in d.margins() if abs(seconds(m.header.stamp) - t) < 1e-9]
        return bool(found)

    d.spin_until(arrived, timeout, f"the margin stamped {t}")
    return found[-1]


def test_a_time_jump_back_resumes_on_the_new_timeline(monitors: Callable[..., Monitor],  # noqa: F811
                                                      driver_for: Callable[[Monitor], Driver],  # noqa: F811
                                                      ) -> None:
    mon = monitors(params={"terrain_source": "topic"})
    d = driver_for(mon)
    mon.wait_for_log("active")
    d.wait_connected()
    t = T0
    for _ in range(5):                      # normal operation: known margins from the second cycle on
        send_cycle(d, t)
        t += DT
    assert _margin_at(d, t - DT).level == OK
    # a small step back (0.5 s < time_jump_tolerance 1 s): refused as before, nothing cleared
    send_cycle(d, t - 0.5)
    small = _margin_at(d, t - 0.5)
    assert small.level == UNKNOWN and "went backwards" in small.reason, small.reason
    send_cycle(d, t)
    assert _margin_at(d, t).level == OK, "the old timeline goes on after a refused step"
    t += DT
    # the jump: the inputs restart 10 s in the past
    t_new = T0 - 10.0
    send_cycle(d, t_new)
    first = _margin_at(d, t_new)
    assert first.level == UNKNOWN and "estimating joint accelerations" in first.reason, first.reason
    send_cycle(d, t_new + DT)
    second = _margin_at(d, t_new + DT)
    assert second.level == OK, f"known one cycle after the new timeline's inputs: {second.reason!r}"
    for k in range(2, 5):
        send_cycle(d, t_new + k * DT)
    assert _margin_at(d, t_new + 4 * DT).level == OK
    assert "time jump" in mon.log().lower(), "the jump is logged"


def _rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise AssertionError("no VmRSS")


@pytest.mark.slow
@pytest.mark.soak
def test_soak_200hz_loses_no_margin_and_keeps_its_memory(monitors: Callable[..., Monitor],  # noqa: F811
                                                         driver_for: Callable[[Monitor], Driver],  # noqa: F811
                                                         ) -> None:
    """60 s at 200 Hz (12 000 cycles after a 5 s warm-up): every joint state gets its margin,
    consecutive sequence numbers where the message has them, and VmRSS grows by at most 5 MB."""
    mon = monitors(params={"terrain_source": "topic", "diagnostics_period": 1.0})
    d = driver_for(mon)
    mon.wait_for_log("active")
    d.wait_connected()
    rate, warmup, duration = 200.0, 5.0, 60.0
    t = T0
    start = time.monotonic()
    rss_start: float | None = None
    sent = first_counted = 0
    while True:
        elapsed = time.monotonic() - start
        if rss_start is None and elapsed >= warmup:
            rss_start = _rss_mb(mon.process.pid)
            first_counted = sent
        if elapsed >= warmup + duration:
            break
        _send_fast(d, t)
        sent += 1
        t += 1.0 / rate
        lag = start + sent / rate - time.monotonic()
        d.spin_for(max(lag, 0.0))
    d.flush()
    rss_end = _rss_mb(mon.process.pid)
    stamps = {round(seconds(m.header.stamp), 6) for m in d.margins()}
    expected = {round(T0 + k / rate, 6) for k in range(sent)}
    missing = expected - stamps
    assert not missing, f"{len(missing)} of {sent} margins lost (first {sorted(missing)[:3]})"
    seq = [m.sequence for m in d.margins()] if hasattr(d.margins()[0], "sequence") else []
    if seq:
        assert all(b == a + 1 for a, b in zip(seq, seq[1:])), "a gap in the margin's sequence"
    assert rss_start is not None
    growth = rss_end - rss_start
    print(f"soak: {sent - first_counted} cycles at {rate:g} Hz after the warm-up, VmRSS {rss_start:.1f} -> "
          f"{rss_end:.1f} MB ({growth:+.2f} MB)")
    assert growth <= 5.0, f"VmRSS grew by {growth:.2f} MB"


def _send_fast(d: Driver, t: float) -> None:
    """One input cycle without send_cycle's pause (the soak paces itself)."""
    from test_node import imu_msg, joint_msg, terrain_msg

    d.pubs["joint_states"].publish(joint_msg(t))
    d.pubs["terrain"].publish(terrain_msg(t))
    d.pubs["imu"].publish(imu_msg(t))
