"""The live ``stability_monitor`` over a long run (its own process, real DDS; docs/reliability.md):
a soak at 200 Hz loses no margin and grows the node's memory by at most 5 MB (``soak``: 60 s,
deselected by default like ``exhaustive``). The other faults have their tests beside the code
they exercise (test_node_time_jump, test_node's losses, test_replay's killed recording,
test_supervisor_trust)."""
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

pytestmark = pytest.mark.ros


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
    with consecutive sequence numbers (StabilityMargin.sequence), and VmRSS grows by at most 5 MB."""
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
    seq = [int(m.sequence) for m in d.margins()]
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
