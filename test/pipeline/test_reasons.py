"""Reasons as data (pipeline/reasons.py): the codes are the message's REASON_* constants, every
code is worded, and the words are today's (the texts the tests of the pipeline and the node
assert on, written out here, not produced by the code under test)."""
from __future__ import annotations

import math
import re

import pytest
from conftest import REPO_ROOT

from rover_stability.pipeline.reasons import Reason, ReasonCode, edge_phrase, message_value, reason_text

MSG = REPO_ROOT / "msg_defs" / "rover_stability_msgs" / "msg" / "StabilityMargin.msg"


def test_the_codes_are_the_message_constants() -> None:
    constants = {m.group(1): int(m.group(2))
                 for m in re.finditer(r"^uint8 REASON_(\w+)=(\d+)", MSG.read_text(), flags=re.MULTILINE)}
    assert constants == {c.name: int(c) for c in ReasonCode}


def test_every_code_has_words() -> None:
    for code in ReasonCode:
        if code == ReasonCode.NONE:
            continue
        text = reason_text([Reason(code, "rf-lr", 1.0, 2.0, "thesis" if code in (1, 2) else "x")])
        assert text, code


@pytest.mark.parametrize(("reason", "text"), [
    (Reason(ReasonCode.BELOW_WARN, "rf-rr", 0.04321, 0.05, "thesis"),
     "minimum margin 0.0432 m at the right edge (rf-rr)"),
    (Reason(ReasonCode.BELOW_ALARM, "rf-lr", 0.01, 0.02, "thesis"), "minimum margin 0.0100 m at the rf-lr edge"),
    (Reason(ReasonCode.BELOW_ALARM, "", 0.0, 0.02, "thesis"), "minimum margin 0.0000 m at the no edge"),
    (Reason(ReasonCode.BELOW_WARN, "right", 0.03, 0.05, "dynamic_margin"),
     "minimum dynamic_margin 0.0300 m at the right edge"),
    (Reason(ReasonCode.BELOW_WARN, "left", 0.1, 0.2, "force_angle"),
     "minimum force_angle / weight 0.1000 rad at the left edge"),
    (Reason(ReasonCode.TIME_TO_TIP, "", 1.234, 3.0), "time to tip 1.23 s below 3 s"),
    (Reason(ReasonCode.KNIFE_EDGE, "rf-lr"), "knife-edge support rf-lr"),
    (Reason(ReasonCode.ONE_WHEEL), "no support: 1 wheel"),
    (Reason(ReasonCode.AIRBORNE), "airborne"),
    (Reason(ReasonCode.TIPPING, "rr-lf"),
     "tipping about the rr-lf edge: no non-negative normal-force distribution balances the load"),
    (Reason(ReasonCode.NO_SUPPORT_POLYGON), "no support polygon (fewer than two wheels can support the rover)"),
    (Reason(ReasonCode.NO_JOINT_STATES), "no joint_states received"),
    (Reason(ReasonCode.NO_IMU), "no imu received"),
    (Reason(ReasonCode.TERRAIN_NOT_BEFORE), "no terrain at or before the joint-state stamp"),
    (Reason(ReasonCode.IMU_STALE, "", 0.25, 0.2), "imu older than 0.2 s (age 0.250 s)"),
    (Reason(ReasonCode.JOINT_STATES_BACKWARDS, "", 1_000_000_000, 1_500_000_000),
     "joint_states stamp went backwards (1.000000000 s after the last accepted 1.500000000 s)"),
    (Reason(ReasonCode.JOINT_MISSING, "differential_r", detail="rover/differential_r_joint"),
     "joint_states lacks joint 'differential_r' (name 'rover/differential_r_joint')"),
    (Reason(ReasonCode.JOINT_STATES_WRONG_SIZE, "positions", 11, 12), "joint_states has 12 names but 11 positions"),
    (Reason(ReasonCode.JOINT_NOT_FINITE, "shoulder_rf", detail="position"),
     "joint_states position of joint 'shoulder_rf' is not finite"),
    (Reason(ReasonCode.JOINT_ACCELERATION_PENDING), "estimating joint accelerations (first joint state)"),
    (Reason(ReasonCode.JOINT_ACCELERATION_PENDING, "", 0.6),
     "estimating joint accelerations (estimator reset after a gap of 0.600 s)"),
    (Reason(ReasonCode.IMU_WRONG_SIZE, "orientation", 3, 4), "imu orientation has 3 values, expected 4"),
    (Reason(ReasonCode.IMU_NO_ORIENTATION), "imu has no orientation (orientation_covariance[0] = -1)"),
    (Reason(ReasonCode.TERRAIN_BAD_HINT, "lf", 3.0), "terrain contact_hint must be 0, 1 or 2, got 3 at wheel lf"),
    (Reason(ReasonCode.TERRAIN_NOT_FINITE, "rr", detail="ground_height"),
     "terrain ground_height is not finite at wheel rr"),
    (Reason(ReasonCode.INACTIVE), "stability_monitor inactive"),
])
def test_todays_words(reason: Reason, text: str) -> None:
    assert reason_text([reason]) == text


def test_several_reasons_join_and_the_first_is_the_data() -> None:
    items = [Reason(ReasonCode.NO_JOINT_STATES), Reason(ReasonCode.NO_IMU)]
    assert reason_text(items) == "no joint_states received; no imu received"
    assert reason_text([]) == ""
    assert edge_phrase("rf-lf") == "front edge (rf-lf)" and edge_phrase("rear") == "rear edge"
    stamp = Reason(ReasonCode.IMU_BACKWARDS, "", 1_700_000_000_123_456_789, 1_700_000_000_200_000_000)
    assert message_value(stamp) == pytest.approx(1_700_000_000.123456789, abs=1e-6)
    assert math.isnan(message_value(Reason(ReasonCode.NO_IMU)))
