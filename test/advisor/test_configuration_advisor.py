"""Issue 21, item 2: the configuration advisor. On the suite's seeded random states inside the
joint limits the advice stays in the limits and the step, keeps three wheels on the ground, is
never worse than the current configuration, and its prediction is the model's margin recomputed
from a ModelInput with the recommended joints; a symmetric case reaches the optimum known by hand."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from model.test_support_margins import random_input
from model_helpers import params, static_input

from rover_stability.advisor.configuration_advisor import (
    AdviceRequest,
    AdviceStatus,
    ConfigurationAdvisor,
    restored_hints,
)
from rover_stability.model import frames as fr
from rover_stability.model.attitude import HINT_NO_CONTACT
from rover_stability.model.rest_pose import contact_clearance, rest_pose_soa
from rover_stability.model.rover_model import ModelInput, ModelOutput, RoverModel

TOLERANCE = 0.02            # PipelineConfig.contact_height_tolerance's default (m)


def step_with_contact_from_geometry(model: RoverModel, inp: ModelInput
                                    ) -> tuple[ModelInput, ModelOutput, tuple[str, ...]]:
    """The pipeline's rule written out (StabilityPipeline._step_with_contact_from_geometry): a
    wheel more than TOLERANCE above its ground at the step's pose is NO_CONTACT, step again."""
    out = model.step(inp)
    lifted = contact_clearance(out.contact_points[..., 2], inp.ground_height)[0] > TOLERANCE
    if not lifted.any():
        return inp, out, ()
    hint = inp.contact_hint.copy()
    hint[0, lifted] = HINT_NO_CONTACT
    inp = replace(inp, contact_hint=hint)
    return inp, model.step(inp), tuple(w.upper() for w, off in zip(fr.WHEELS, lifted) if off)


def rest_tilt(model: RoverModel, q: np.ndarray, inp: ModelInput) -> np.ndarray:
    roll, pitch, _, _ = rest_pose_soa(model.params, fr.joints_to_thesis_legs(q[None]).transpose(1, 2, 0),
                                      fr.wheels_from_physical(inp.ground_height).T,
                                      fr.wheels_from_physical(inp.slope_longitudinal).T)
    return np.array([roll[0], pitch[0]])


def cycles(source: str, n: int, seed: int) -> list[tuple[ModelInput, ModelInput, ModelOutput, tuple[str, ...]]]:
    """Random cycles (the suite's sampler, random_input) the model accepts: every hint 0 (the
    sampler's random NO_CONTACT hints leave fewer than three wheels most of the time); for the IMU
    attitude, the rest pose's tilt plus up to 0.5 deg of noise (an IMU on that terrain; the
    sampler's +-25 deg tilts lift wheels off random terrain). Returns (the cycle's input, the
    input the model ran on, its output, the lifted wheels)."""
    model = RoverModel(params())
    inp = random_input(seed, n)
    inp = replace(inp, contact_hint=np.zeros_like(inp.contact_hint))
    rng = np.random.default_rng(seed)
    found = []
    for i in range(n):
        x = replace(inp.sample(i), attitude=None)
        try:
            if source == "imu":
                att = np.zeros((1, 3))
                att[0, :2] = rest_tilt(model, x.joint_position[0], x) + rng.uniform(-1, 1, 2) * math.radians(0.5)
                x = replace(x, attitude=att)
            ran, out, lifted = step_with_contact_from_geometry(model, x)
        except ValueError:
            continue
        found.append((x, ran, out, lifted))
    return found


@pytest.mark.parametrize("source", ["kinematic", "imu"])
def test_random_states_advice_in_limits_never_worse_and_the_models_own_margin(source: str) -> None:
    model = RoverModel(params())
    advisor = ConfigurationAdvisor(model, contact_height_tolerance=TOLERANCE)
    lim = params().joint_limits[:8]
    request = AdviceRequest(max_step=0.15)
    statuses = []
    n, seed = (5, 2131) if source == "kinematic" else (6, 2132)
    for x, ran, out, lifted in cycles(source, n, seed):
        advice = advisor.advise(ran, request, lifted_wheels=lifted)
        statuses.append(advice.status)
        assert advice.status in (AdviceStatus.IMPROVED, AdviceStatus.ALREADY_BEST), advice.reason
        cur, rec = advice.current, advice.recommended
        assert cur is not None and rec is not None
        # the current prediction is the cycle itself (same acceleration, hints restored)
        assert cur.margin_min_per_weight == pytest.approx(float(out.margin_min_per_weight[0]), abs=1e-9)
        q0 = x.joint_position[0, :8]
        assert (rec.joint_position >= lim[:, 0]).all() and (rec.joint_position <= lim[:, 1]).all()
        assert np.abs(rec.joint_position - q0).max() <= 0.15 + 1e-12
        assert rec.support_count >= 3
        assert rec.margin_min_per_weight >= cur.margin_min_per_weight
        # the model recomputed from a ModelInput with the recommended joints
        q = x.joint_position.copy()
        q[0, :8] = rec.joint_position
        again = replace(x, joint_position=q)
        if source == "imu":
            att = x.attitude.copy()
            att[0, :2] += rest_tilt(model, q[0], x) - rest_tilt(model, x.joint_position[0], x)
            again = replace(again, attitude=att)
        _, recomputed, _ = step_with_contact_from_geometry(model, again)
        assert rec.margin_min_per_weight == pytest.approx(float(recomputed.margin_min_per_weight[0]), abs=1e-9)
        np.testing.assert_allclose(rec.attitude, recomputed.attitude[0], rtol=0, atol=1e-9)
        assert int(recomputed.support_count[0]) == rec.support_count
    assert len(statuses) >= 4 and AdviceStatus.IMPROVED in statuses


def conf0_flat(conjunctional: float = 0.0) -> ModelInput:
    x = replace(static_input(), attitude=None, angular_velocity=None, angular_acceleration=None,
                linear_acceleration=None)
    x.joint_position[0, 2:4] = conjunctional
    return x


def test_symmetric_case_reaches_the_optimum_known_by_hand() -> None:
    """Conf_0 at rest on flat ground, only the two conjunctional joints free, step 0.2 rad. The
    side edges bind (0.2 m against 0.283 m front and rear); splaying both sides by θ2 moves the
    contacts out by (a3 cos 45° + a4) sin θ2 each (the wheel cambers with the leg) and leaves the
    centre of mass on the centre line and the front/rear margins unchanged, so the side margin
    d1 + (a3 cos 45° + a4) sin θ2 grows with θ2 up to the box's edge: the optimum is θ2 = 0.2 rad
    on both sides, margin 0.2 + 0.33284 sin 0.2 = 0.26613 m (still below the front's 0.283 m)."""
    model = RoverModel(params())
    advisor = ConfigurationAdvisor(model, contact_height_tolerance=TOLERANCE)
    advice = advisor.advise(conf0_flat(), AdviceRequest(joints=("conjunctional_r", "conjunctional_l")))
    assert advice.status == AdviceStatus.IMPROVED
    rec = advice.recommended
    assert rec is not None
    np.testing.assert_allclose(rec.joint_position[2:4], [0.2, 0.2], rtol=0, atol=1e-9)
    fixed = [0, 1, 4, 5, 6, 7]
    np.testing.assert_array_equal(rec.joint_position[fixed], conf0_flat().joint_position[0, fixed])
    hand = 0.2 + (0.4 * math.cos(math.radians(45)) + 0.05) * math.sin(0.2)
    assert rec.margin_min_per_weight == pytest.approx(hand, abs=1e-9)
    assert advice.current is not None and advice.current.margin_min_per_weight == pytest.approx(0.2, abs=1e-12)
    assert advice.gain == pytest.approx(hand - 0.2, abs=1e-9)


def test_already_best_when_the_free_joints_cannot_help() -> None:
    """Splayed to the limit (65 deg) the side margins (0.50 m) exceed the front/rear (0.283 m),
    which the conjunctional joints do not move: nothing to gain."""
    model = RoverModel(params())
    x = conf0_flat(params().joint_limits[2, 1])
    advice = ConfigurationAdvisor(model, contact_height_tolerance=TOLERANCE).advise(
        x, AdviceRequest(joints=("conjunctional_r", "conjunctional_l")))
    assert advice.status == AdviceStatus.ALREADY_BEST
    assert advice.recommended is not None and advice.current is not None
    np.testing.assert_array_equal(advice.recommended.joint_position, x.joint_position[0, :8])
    assert advice.gain == 0.0


def test_infeasible_and_unknown_say_why() -> None:
    model = RoverModel(params())
    advisor = ConfigurationAdvisor(model, contact_height_tolerance=TOLERANCE)
    two = replace(conf0_flat(), contact_hint=np.array([[1, 2, 1, 2]], np.uint8))   # the rear wheels known off
    advice = advisor.advise(two)
    assert advice.status == AdviceStatus.INFEASIBLE and "three" in advice.reason.replace("3", "three")
    assert advice.recommended is not None and advice.recommended.support_count == 2
    for request, words in ((AdviceRequest(joints=("wheel_rf",)), "unknown joints"),
                           (AdviceRequest(max_step=0.0), "max_step"),
                           (AdviceRequest(criterion="force_angle"), "not supported"),
                           (AdviceRequest(linear_acceleration=np.array([np.nan, 0, 0])), "linear_acceleration")):
        advice = advisor.advise(conf0_flat(), request)
        assert advice.status == AdviceStatus.UNKNOWN and words in advice.reason and advice.recommended is None
    thesis = ConfigurationAdvisor(RoverModel(params(), "thesis"), contact_height_tolerance=TOLERANCE)
    assert "physical" in thesis.advise(conf0_flat()).reason


def test_restored_hints_undo_the_geometrys_lift() -> None:
    x = replace(conf0_flat(), contact_hint=np.array([[1, 2, 0, 2]], np.uint8))
    np.testing.assert_array_equal(restored_hints(x, ("RR",)).contact_hint, [[1, 0, 0, 2]])
