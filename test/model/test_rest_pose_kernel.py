"""The compiled kinematic attitude (rest_pose_kernel.py) against the numpy reference
(rest_pose.kinematic_attitude_soa): the same attitude to 1e-12 rad on the seeded random in-limit
states (random hints: the choice between equilibria, the odometry yaw's supporting legs), every
thesis scenario and the reproducers; the same refusals (no rest pose, non-finite input); the model
with the kinematic attitude on both backends. No timing here (the bench measures it:
step_kinematic_us_p50)."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from model_helpers import params, scenario
from test_rest_pose import REPRODUCERS, model_input
from test_support_margins import random_input

from rover_stability.model import rover_model as rm
from rover_stability.model.attitude import kinematic_attitude_soa
from rover_stability.model.rest_pose_kernel import STATUS_INPUT, STATUS_NO_POSE, STATUS_OK, kinematic_attitude_rows
from rover_stability.model.rover_model import ModelInput, RoverModel
from rover_stability.scenarios.thesis_scenarios import list_scenarios


def compiled(inp: ModelInput) -> tuple[np.ndarray, np.ndarray]:
    par = rm._kernel_params(params(), "physical")
    return kinematic_attitude_rows(np.ascontiguousarray(inp.joint_position), np.ascontiguousarray(inp.ground_height),
                                   np.ascontiguousarray(inp.slope_longitudinal),
                                   np.ascontiguousarray(inp.contact_hint), par.leg_joints, par.wheel_order,
                                   rm._THESIS_ATTITUDE_TO_REP_INT, par.dh, par.leg_sign, par.rc, par.masses,
                                   par.total_mass)


def reference(inp: ModelInput) -> np.ndarray:
    """The numpy path's kinematic attitude (N, 3) REP [roll, pitch, yaw] (one vectorised call, as
    RoverModel's numpy backend computes it)."""
    att = kinematic_attitude_soa(params(), rm._legs(inp.joint_position), rm._wheels(inp.ground_height),
                                 rm._wheels(inp.slope_longitudinal), rm._wheels(inp.contact_hint))
    return att.T[:, rm._THESIS_ATTITUDE_TO_REP]


def test_random_kinematic_states_agree_with_the_numpy_rest_pose() -> None:
    inp = random_input(20261222, 400)
    att, status = compiled(inp)
    ref = reference(inp)
    assert (status == STATUS_OK).all()
    np.testing.assert_allclose(att, ref, rtol=0, atol=1e-12)
    # the draws exercise the odometry yaw and the hints
    assert (np.abs(att[:, 2]) > 1e-3).mean() > 0.5 and (inp.contact_hint == 2).any(axis=1).mean() > 0.3


def test_thesis_scenarios_and_reproducers_agree() -> None:
    parts = [scenario(s.case, s.test).model_input("kinematic") for s in list_scenarios()]
    parts += [replace(model_input(REPRODUCERS[name]), attitude=None) for name in ("E1", "E2", "E3", "H")]
    inp = ModelInput.concatenate([replace(p, attitude=None, angular_velocity=None, angular_acceleration=None,
                                          linear_acceleration=None) for p in parts])
    att, status = compiled(inp)
    assert (status == STATUS_OK).all()
    np.testing.assert_allclose(att, reference(inp), rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.degrees(att[-1, :2]), [5.739, -5.097], atol=1e-3)     # H, the hinted wheel up


def test_refusals_are_left_to_the_numpy_path() -> None:
    """No rest pose (E3 with RR and LR 0.9 m up) and a non-finite input get a status, and the
    model (numba backend) raises what the numpy path raises."""
    e3 = model_input(REPRODUCERS["E3"])
    steep = replace(e3, ground_height=np.array([[0.0, 0.9, 0.0, 0.9]]))
    nan = replace(e3, ground_height=np.array([[0.0, math.nan, 0.0, 0.0]]))
    both = ModelInput.concatenate([e3, steep, nan])
    _, status = compiled(both)
    assert status.tolist() == [STATUS_OK, STATUS_NO_POSE, STATUS_INPUT]
    for bad in (steep, nan):
        errors = []
        for backend in ("numba", "numpy"):
            with pytest.raises(ValueError) as exc:
                RoverModel(params(), backend=backend).step(bad)
            errors.append((type(exc.value), str(exc.value)))
        assert errors[0] == errors[1]


def test_model_with_the_kinematic_attitude_agrees_on_both_backends() -> None:
    """RoverModel.step and evaluate with the kinematic attitude: the numba backend (the compiled
    attitude, then the kernel) against the numpy path, on random states the model accepts."""
    inp = replace(random_input(7, 60), attitude=None)
    fast, slow = RoverModel(params(), backend="numba"), RoverModel(params(), backend="numpy")
    kept = []
    for i in range(len(inp)):
        one = inp.sample(i)
        try:
            ref = slow.step(one)
        except ValueError:
            continue
        kept.append(i)
        out = fast.step(one)
        np.testing.assert_allclose(out.attitude, ref.attitude, rtol=0, atol=1e-12)
        np.testing.assert_allclose(out.normal_force, ref.normal_force, rtol=0, atol=1e-12 * ref.weight)
        np.testing.assert_array_equal(out.support, ref.support)
    assert len(kept) > 40
    batch = ModelInput(**{k: (None if v is None else v[kept]) for k, v in inp.__dict__.items()})
    np.testing.assert_allclose(fast.evaluate(batch).edge_margin, slow.evaluate(batch).edge_margin, rtol=0,
                               atol=1e-12 * slow.params.weight)
