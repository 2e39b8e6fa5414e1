"""Issue 21, item 1: d(margin_min_per_weight)/d(joint) of the active edge, exact (complex step and
the implicit function theorem for the rest pose), against central differences of the model
itself (RoverModel.step, the rest pose by its own Newton solver for the IMU attitude), on the
suite's seeded random states inside the joint limits, and against a hand computation."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from model.test_support_margins import random_input
from model_helpers import params, static_input

from rover_stability.advisor import sensitivity as sens
from rover_stability.model import frames as fr
from rover_stability.model.rest_pose import rest_pose_soa
from rover_stability.model.rover_model import ModelInput, RoverModel

#: Central-difference step (rad): truncation ~ h^2 f''' ~ 1e-12, rounding ~ 1e-16 / h ~ 1e-10.
H = 1e-6


def rest_tilt(model: RoverModel, inp: ModelInput) -> np.ndarray:
    """[roll, pitch] (2,) of the rest pose by the model's own solver (rest_pose_soa)."""
    q = fr.joints_to_thesis_legs(inp.joint_position).transpose(1, 2, 0)
    roll, pitch, _, _ = rest_pose_soa(model.params, q, fr.wheels_from_physical(inp.ground_height).T,
                                      fr.wheels_from_physical(inp.slope_longitudinal).T)
    return np.array([roll[0], pitch[0]])


def varied(model: RoverModel, inp: ModelInput, j: int, dq: float) -> ModelInput:
    """The input with joint j moved by dq, the attitude following it as the issue defines."""
    q = inp.joint_position.copy()
    q[0, j] += dq
    out = replace(inp, joint_position=q)
    if inp.attitude is not None:
        att = inp.attitude.copy()
        att[0, :2] += rest_tilt(model, out) - rest_tilt(model, inp)
        out = replace(out, attitude=att)
    return out


def central_differences(model: RoverModel, inp: ModelInput) -> tuple[np.ndarray, bool]:
    """d margin_min_per_weight / dq (8,) by central differences of RoverModel.step, and whether
    every probe kept the support and the minimum's edge (no switch inside +-H)."""
    ref = model.step(inp)
    d = np.empty(8)
    same = True
    for j in range(8):
        plus, minus = (model.step(varied(model, inp, j, s * H)) for s in (1.0, -1.0))
        d[j] = (plus.margin_min_per_weight[0] - minus.margin_min_per_weight[0]) / (2 * H)
        for o in (plus, minus):
            same &= bool(o.margin_min_edge[0] == ref.margin_min_edge[0]) and bool((o.support == ref.support).all())
    return d, same


@pytest.mark.parametrize("source", ["kinematic", "imu"])
def test_sensitivity_matches_central_differences_on_random_states(source: str) -> None:
    model = RoverModel(params())
    inp = random_input(2121, 12)
    checked = 0
    for i in range(len(inp)):
        x = inp.sample(i)
        if source == "kinematic":
            x = replace(x, attitude=None)
        try:
            out = model.step(x)
        except ValueError:
            continue                                  # a state the model refuses (no rest pose, ...)
        s = sens.margin_sensitivity(model, x, out)
        if not s.valid:
            assert s.reason and np.isnan(s.derivative).all()
            continue
        assert s.active_edge == out.margin_min_edge_name(0)
        fd, same = central_differences(model, x)
        if s.at_switch or not same:
            continue                                  # at or near an edge or support switch
        np.testing.assert_allclose(s.derivative, fd, rtol=0, atol=1e-6)
        checked += 1
    assert checked >= 6, checked


def test_batch_equals_one_sample() -> None:
    model = RoverModel(params())
    inp = replace(random_input(2122, 12), attitude=None)
    out = model.evaluate(inp)
    batch = sens.margin_sensitivities(model, inp, out)
    for i in range(len(inp)):
        one = sens.margin_sensitivity(model, inp.sample(i), out.sample(i))
        assert one.valid == batch.valid[i] and one.reason == batch.reason[i]
        np.testing.assert_array_equal(one.derivative, batch.derivative[i])


def test_conf0_on_flat_ground_by_hand() -> None:
    """Conf_0 (shoulders 45 deg, conjunctional 0) at rest on flat ground. Splaying one side's
    conjunctional joint by dθ2 moves that side's contacts out by (a3 cos 45° + a4) dθ2 (the wheel
    cambers with the leg: its contact point moves a4 dθ2 too) and the centre of mass by
    2 (m3 a3 / 2 + m4 a3) cos 45° dθ2 / M towards them; so the side's edge margin grows by
    their difference and the other side's by the centre of mass's shift."""
    p = params()
    model = RoverModel(p)
    x = replace(static_input(), attitude=None, angular_velocity=None, angular_acceleration=None,
                linear_acceleration=None)
    s = sens.margin_sensitivity(model, x, model.step(x))
    a3, a4, m3, m4 = 0.4, 0.05, p.masses[3], p.masses[4]
    c45 = math.cos(math.radians(45.0))
    com_shift = 2 * (m3 * a3 / 2 + m4 * a3) * c45 / p.total_mass          # 0.04714 m/rad
    own = (a3 * c45 + a4) - com_shift                                       # 0.28570 m/rad
    left, right = 2, 3                                                      # support.PAIRS: lf-lr, rf-rr
    conj_r, conj_l = fr.JOINTS.index("conjunctional_r"), fr.JOINTS.index("conjunctional_l")
    assert s.valid and s.at_switch                                          # four wheels down, left = right
    assert s.edge_jacobian[left, conj_l] == pytest.approx(own, abs=1e-12)
    assert s.edge_jacobian[left, conj_r] == pytest.approx(com_shift, abs=1e-12)
    assert s.edge_jacobian[right, conj_r] == pytest.approx(own, abs=1e-12)
    assert s.edge_jacobian[right, conj_l] == pytest.approx(com_shift, abs=1e-12)
    np.testing.assert_allclose(s.attitude_jacobian[:, [conj_r, conj_l]], 0.0, atol=1e-12)   # level at θ2 = 0


def test_invalid_cases_say_why() -> None:
    x = replace(static_input(), attitude=None)
    thesis = RoverModel(params(), "thesis")
    s = sens.margin_sensitivity(thesis, x, thesis.step(x))
    assert not s.valid and "physical" in s.reason and np.isnan(s.derivative).all()
    model = RoverModel(params())
    one_wheel = replace(x, contact_hint=np.array([[1, 2, 2, 2]], np.uint8))
    s = sens.margin_sensitivity(model, one_wheel, model.step(one_wheel))
    assert not s.valid and "edge" in s.reason
