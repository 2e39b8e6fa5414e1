"""The live node on a jump back in time (issue 20 item 1): inputs whose stamps restart 10 s in
the past (a bag that loops, a simulator reset) are not refused until the new timeline passes the
old one: the node clears its buffers and estimators, logs the jump once, counts it in
/diagnostics, and gives known margins again from the second cycle of the new timeline. Each
margin carries its first reason as data (reason_code)."""
from __future__ import annotations

from collections.abc import Callable

import pytest
import test_node
from test_node import DT, T0, Driver, Monitor, send_cycle, stamp_of

monitors, driver_for = test_node.monitors, test_node.driver_for      # the fixtures

pytestmark = pytest.mark.ros

#: StabilityMargin.REASON_* values (written out: the message's constants, test_reasons checks the enum)
REASON_NONE, REASON_JOINT_ACCELERATION_PENDING = 0, 29


def test_a_jump_back_resumes_on_the_new_timeline(monitors: Callable[..., Monitor],
                                                  driver_for: Callable[[Monitor], Driver]) -> None:
    mon = monitors()
    d = driver_for(mon)
    mon.wait_for_log("active")
    d.wait_connected()
    old = [T0 + k * DT for k in range(10)]
    new = [T0 - 10.0 + k * DT for k in range(10)]
    for t in old + new:
        send_cycle(d, t)
    d.spin_until(lambda: len(d.margins()) >= 20, 20.0, "20 margins")     # (no flush: its probe would jump)
    margins = d.margins()
    assert [m.header.stamp for m in margins] == [stamp_of(t) for t in old + new]
    first_old, first_new = margins[0], margins[10]
    for first in (first_old, first_new):        # no joint acceleration yet: each timeline's first cycle
        assert first.level == 3 and first.reason.startswith("estimating joint accelerations (first joint state)")
        assert first.reason_code == REASON_JOINT_ACCELERATION_PENDING and first.reason_edge == ""
    assert all(m.level == 0 and m.reason == "" and m.reason_code == REASON_NONE
               for m in margins[1:10] + margins[11:]), [m.reason for m in margins]
    mon.wait_for_log("time jump:")
    jump_lines = [line for line in mon.log().splitlines() if "time jump:" in line]
    assert len(jump_lines) == 1 and "stamp 990.000000000 s" in jump_lines[0], jump_lines

    def jumps() -> list[str]:
        return [kv.value for arr in d.received["diagnostics"] for st in arr.status for kv in st.values
                if kv.key == "time jumps"]

    d.spin_until(lambda: "1" in jumps(), 5.0, "a /diagnostics report counting the jump")
    assert set(jumps()) <= {"0", "1"}
