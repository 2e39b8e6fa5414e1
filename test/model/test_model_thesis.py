"""Chapter 5's printed numbers (the thesis's leg labels in comments; physical labels in code).

Physical wheel order RF, RR, LF, LR: the thesis's RF/RR legs are our LF/LR (index 2, 3), its
LF/LR legs our RF/RR (index 0, 1).
"""
from __future__ import annotations

import numpy as np
import pytest
from model_helpers import intervals, params, run, static_input

from rover_stability.model.rover_model import RoverModel
from rover_stability.scenarios.thesis_scenarios import configuration
from rover_stability.scenarios.trajectories import delay_times

RF, RR, LF, LR = 0, 1, 2, 3


# --- convention-free ---------------------------------------------------------------------------

@pytest.mark.parametrize("convention", ["physical", "thesis"])
def test_static_rover_carries_a_quarter_of_its_weight_per_wheel(convention: str) -> None:
    out = RoverModel(params(), convention).evaluate(static_input())
    np.testing.assert_allclose(out.normal_force[0], [12 * 3.63 / 4] * 4, rtol=0, atol=1e-9)
    assert abs(12 * 3.63 / 4 - 10.89) < 1e-12
    assert out.in_contact.all()


@pytest.mark.parametrize("test,expected", [(1, 0.0338), (2, 0.0677), (3, 0.0846)])
def test_table_5_2_wheel_torques(test: int, expected: float) -> None:
    # Table 5.2 prints I_zz theta4'' per wheel: +0.0338 on the thesis's R wheels (our left),
    # -0.0338 on its L wheels (our right), the physical actuator torque (joint order ...wheel_rf,
    # wheel_rr, wheel_lf, wheel_lr).
    _, out = run(4, test, "physical")
    for k in (50, 100, 150):
        got = np.round(out.joint_torques[k, 8:12], 4)
        np.testing.assert_array_equal(got, [-expected, -expected, expected, expected])


@pytest.mark.parametrize("conf,vv,expected", [(0, 0.5, 1.5042), (13, 0.5, 1.2649), (12, 0.5, 0.7454),
                                              (15, 1.0, 0.8944), (15, 2.0, 0.6325), (15, 3.0, 0.5164)])
def test_delay_times_examples_4_and_5(conf: int, vv: float, expected: float) -> None:
    d_r, d_l = delay_times(configuration(conf)[:, 2], 0.4, vv)
    assert round(d_r, 4) == expected and round(d_l, 4) == expected


@pytest.mark.parametrize("test", [1, 2, 3])
def test_example_5_pitch_amplitude(test: int) -> None:
    _, out = run(9, test, "thesis")
    pitch = np.degrees(out.attitude[:, 1])
    assert round(pitch.max(), 2) == 11.31 and round(pitch.min(), 2) == -11.31


def test_example_6_pitch_and_zero_attitude_intervals() -> None:
    s, out = run(10, 1, "thesis")
    pitch = np.degrees(out.attitude[:, 1])
    assert round(pitch[100], 2) == -55.22
    assert round(pitch[178], 2) == 48.26
    assert intervals(np.abs(out.attitude).max(axis=1) < 1e-12, s.t) == [(0, 16), (111, 134), (179, 200)]


def test_example_3_attitude_congruent_with_incline() -> None:
    for test in (1, 2, 3):
        _, out = run(7, test, "thesis")
        np.testing.assert_allclose(np.degrees(out.attitude[:, 1]), -20.70808185, atol=1e-9)


# --- thesis convention, the listing's 1 s sampling ----------------------------------------------

def test_example_1_rear_wheels_at_200s_4mps2() -> None:
    _, out = run(4, 2, "thesis")
    assert round(out.normal_force[200, RR], 4) == 0.5294
    assert round(out.normal_force[200, LR], 4) == 0.5294


def test_example_1_rear_contact_lost_from_123s_5mps2() -> None:
    s, out = run(4, 3, "thesis")
    rear_off = (out.normal_force[:, RR] <= 0) & (out.normal_force[:, LR] <= 0)
    assert intervals(rear_off, s.t) == [(123, 200)]
    # the universal moment has reached the front-edge critical moment (the rear wheels lifted)
    assert np.all(np.abs(out.margin[rear_off, 0]) < 1e-9)
    assert np.all(out.margin[~rear_off, 0] > 0)


def test_example_2_test_3_thesis_right_front_lost_at_118_119s() -> None:
    s, out = run(6, 3, "thesis")
    off = intervals(out.normal_force[:, LF] <= 0, s.t)       # thesis RF = our LF
    assert len(off) == 1 and off[0][0] in (118, 119) and off[0][1] == 200
    for test in (1, 2):                                      # it keeps contact in tests 1 and 2
        _, o = run(6, test, "thesis")
        assert np.all(o.normal_force[:, LF] > 0)


def test_example_3_test_3_rear_lost_from_137s() -> None:
    s, out = run(7, 3, "thesis")
    assert intervals(out.normal_force[:, RR] <= 0, s.t) == [(137, 200)]
    assert intervals(out.normal_force[:, LR] <= 0, s.t) == [(137, 200)]
    for test in (1, 2):
        _, o = run(7, test, "thesis")
        assert np.all(o.normal_force > 0)


def test_example_5_rear_unloading_grows_with_acceleration() -> None:
    fractions = []
    for test in (1, 2, 3):
        _, out = run(9, test, "thesis")
        fractions.append(float(np.mean(out.normal_force[:, RR] <= 0)))
    assert fractions[0] == 0.0                 # never unloaded at 1 m/s^2
    assert 0.0 < fractions[1] < 0.5            # part of the time at 2
    assert fractions[2] > 0.5                  # most of the time at 3


def test_example_6_lift_off_intervals() -> None:
    s, out = run(10, 1, "thesis")               # 0.05 m/s^2
    assert intervals(out.normal_force[:, RF] <= 0, s.t) == [(86, 100)]
    assert intervals(out.normal_force[:, RR] <= 0, s.t) == [(169, 178)]
    s, out = run(10, 3, "thesis")               # 1 m/s^2
    assert intervals(out.normal_force[:, RF] <= 0, s.t) == []
    assert intervals(out.normal_force[:, RR] <= 0, s.t) == [(164, 178)]
