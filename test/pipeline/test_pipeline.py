"""rover_stability.pipeline.stability_pipeline (pure numpy, no ROS): estimators, input selection, bad input, offline
use. Expected numbers are computed independently of the pipeline (closed forms, or the model's
RoverModel.evaluate on inputs built here by hand)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from rover_stability.model.attitude import attitude_to_quaternion_rep
from rover_stability.model.frames import JOINTS, attitude_from_rep
from rover_stability.model.margins import ALARM, OK, UNKNOWN, WARN, LevelConfig
from rover_stability.model.rover_model import ModelInput, RoverModel
from rover_stability.model.rover_parameters import load_params
from rover_stability.pipeline.config import ConfigError, PipelineConfig
from rover_stability.pipeline.cycle_result import CycleResult
from rover_stability.pipeline.estimation import StampedBuffer
from rover_stability.pipeline.reference.estimators import JointAccelerationEstimator
from rover_stability.pipeline.stability_pipeline import StabilityPipeline, sort_messages
from rover_stability.pipeline.stamps import ns_from_seconds as ns

PARAMS = load_params()
G = PARAMS.gravity
#: Conf_0: shoulders physical RF = +45 deg, RR = -45 deg, LF = -45 deg, LR = +45 deg.
Q0 = np.zeros(12)
Q0[4:8] = [math.pi / 4, -math.pi / 4, -math.pi / 4, math.pi / 4]
#: Forward wheel spin direction per physical wheel (right wheels negative forward).
WHEEL_FWD = np.array([-1.0, -1.0, 1.0, 1.0])
IDENTITY = [0.0, 0.0, 0.0, 1.0]
AT_REST = [0.0, 0.0, G]
FLAT = {"ground_height": [0.0] * 4, "slope_longitudinal": [0.0] * 4, "slope_lateral": [0.0] * 4,
        "contact_hint": [0] * 4}


def joint_payload(position: np.ndarray = Q0, velocity: np.ndarray | None = None) -> dict[str, Any]:
    return {"names": list(JOINTS), "position": np.array(position, float),
            "velocity": np.zeros(12) if velocity is None else np.array(velocity, float)}


def imu_payload(q: Any = IDENTITY, cov0: float = 0.0, w: Any = (0.0, 0.0, 0.0),
                f: Any = AT_REST) -> dict[str, Any]:
    return {"orientation_xyzw": list(q), "orientation_covariance0": cov0,
            "angular_velocity_body": list(w), "linear_acceleration_body": list(f)}


def pipeline(**kw: Any) -> StabilityPipeline:
    """A pipeline with raw joint-acceleration differences unless the test sets a filter."""
    kw.setdefault("joint_accel_time_constant", 0.0)
    return StabilityPipeline(PARAMS, PipelineConfig(**kw))


def static_stream(n: int, dt: float = 0.02, t0: float = 100.0) -> list[tuple[str, int, Any]]:
    msgs: list[tuple[str, int, Any]] = [("terrain", ns(t0), FLAT)]
    for k in range(n):
        t = t0 + k * dt
        msgs += [("imu", ns(t), imu_payload()), ("joint_states", ns(t), joint_payload())]
    return msgs


def good_cycle(p: StabilityPipeline, t: float, velocity: np.ndarray | None = None) -> CycleResult:
    p.on_imu(ns(t), **imu_payload())
    p.on_terrain(ns(t), **FLAT)
    p.on_joint_state(ns(t), **joint_payload(velocity=velocity))
    return p.cycle(ns(t))


ZERO3 = np.zeros(3)


def hand_input(n: int = 1, joint_acceleration: np.ndarray | None = None,
               linear_acceleration: np.ndarray | None = ZERO3, attitude: Any = ZERO3) -> ModelInput:
    """A ModelInput built by hand (independently of the pipeline): Conf_0 on flat ground."""
    z4 = np.zeros((n, 4))
    qdd = np.zeros((n, 12)) if joint_acceleration is None else np.broadcast_to(joint_acceleration, (n, 12))
    return ModelInput(
        joint_position=np.tile(Q0, (n, 1)), joint_velocity=np.zeros((n, 12)), joint_acceleration=qdd,
        ground_height=z4, slope_longitudinal=z4, slope_lateral=z4, contact_hint=np.zeros((n, 4), np.uint8),
        attitude=None if attitude is None else np.tile(attitude, (n, 1)),
        angular_velocity=np.zeros((n, 3)), angular_acceleration=np.zeros((n, 3)),
        linear_acceleration=None if linear_acceleration is None else np.tile(linear_acceleration, (n, 1)))


def assert_outputs_equal(a: Any, b: Any, tol: float = 1e-9) -> None:
    for name in ("normal_force", "universal_force", "universal_moment", "moment_gravity", "moment_inertial",
                 "moment_normal", "moment_joint_torque", "critical_moments", "critical_normal_forces",
                 "margin", "margin_per_weight", "margin_min", "joint_torques", "attitude"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), atol=tol, rtol=0, err_msg=name)
    np.testing.assert_array_equal(a.contact_case, b.contact_case)
    np.testing.assert_array_equal(a.in_contact, b.in_contact)


# --- the static and accelerating rover -------------------------------------------------------------
def test_attitude_discrepancy_is_computed_on_first_read_and_kept() -> None:
    # the pipeline defers it (the node reads it once per diagnostics period): the same value
    # whenever it is read, after later cycles too, and a plain float once pickled
    import pickle

    p = pipeline(attitude_source="kinematic", acceleration_source="wheels")
    p.on_terrain(ns(0.0), **FLAT)
    pitch = 0.1
    p.on_imu(ns(0.0), **imu_payload(q=[0, math.sin(pitch / 2), 0, math.cos(pitch / 2)]))
    results = []
    for t in (0.0, 0.02, 0.04):
        p.on_joint_state(ns(t), **joint_payload())
        results.append(p.cycle(ns(t)))
    late = results[1]
    assert late.attitude_discrepancy == pytest.approx(pitch, abs=1e-9)
    copy = pickle.loads(pickle.dumps(results[2]))
    assert copy.attitude_discrepancy == results[2].attitude_discrepancy == late.attitude_discrepancy
    assert all(not callable(v) for v in vars(copy).values())
    assert math.isnan(CycleResult(stamp_ns=ns(0.0), level=UNKNOWN, reasons=(), output=None, model_input=None,
                                  compute_time=0.0).attitude_discrepancy)   # NaN by default


def test_static_rover_gives_a_quarter_of_the_weight_on_each_wheel() -> None:
    results = pipeline().run_messages(static_stream(5))
    assert len(results) == 5
    assert results[0].level == UNKNOWN and "estimating joint accelerations" in results[0].reason
    assert results[0].output is None
    for r in results[1:]:
        assert r.level == OK and r.reason == ""
        assert r.output is not None and len(r.output) == 1
        # weight 43.56 N (12 kg on Mars) shared equally: 10.89 N per wheel
        np.testing.assert_allclose(r.output.normal_force, [[10.89] * 4], atol=1e-9)
        assert r.attitude_discrepancy == pytest.approx(0.0, abs=1e-7)
        assert 0.0 < r.compute_time < math.inf      # measured (a wall time: no upper bound asserted)
    assert [r.stamp for r in results] == pytest.approx([100.0 + 0.02 * k for k in range(5)])


def test_accelerating_rover_imu_and_wheels_agree_with_the_model() -> None:
    """Wheel velocities ramp at 20 rad/s^2 (1 m/s^2 forward with 0.05 m wheels): the pipeline's
    accelerations are exact, and the IMU (specific force (1, 0, g)) and the wheel odometry give
    the same platform acceleration and so the same forces."""
    a_fwd, dt, t0 = 1.0, 0.02, 10.0
    qdd = np.zeros(12)
    qdd[8:12] = WHEEL_FWD * a_fwd / PARAMS.wheel_radius
    expected = RoverModel(PARAMS).evaluate(hand_input(1, qdd, np.array([a_fwd, 0.0, 0.0])))
    expected_wheels = RoverModel(PARAMS).evaluate(hand_input(1, qdd, None))
    assert_outputs_equal(expected, expected_wheels)
    assert expected.normal_force[0, 0] < 10.89 < expected.normal_force[0, 1]   # front unloads
    for source in ("imu", "wheels"):
        p = pipeline(acceleration_source=source)
        p.on_terrain(ns(t0), **FLAT)
        results = []
        for k in range(6):
            t = t0 + k * dt
            p.on_imu(ns(t), **imu_payload(f=[a_fwd, 0.0, G]))
            v = np.zeros(12)
            v[8:12] = qdd[8:12] * (k * dt)
            p.on_joint_state(ns(t), **joint_payload(velocity=v))
            results.append(p.cycle(ns(t)))
        assert results[0].level == UNKNOWN
        for r in results[1:]:
            assert r.level == OK, r.reason
            assert r.model_input is not None
            np.testing.assert_allclose(r.model_input.joint_acceleration[0], qdd, atol=1e-9)
            if source == "imu":
                np.testing.assert_allclose(r.model_input.linear_acceleration[0], [a_fwd, 0, 0], atol=1e-12)
            else:
                assert r.model_input.linear_acceleration is None
            assert_outputs_equal(r.output, expected)


# --- the joint-acceleration estimator -----------------------------------------------------------------
def test_raw_backward_difference_is_exact_on_a_velocity_ramp_with_uneven_stamps() -> None:
    est = JointAccelerationEstimator(0.0, max_gap=1.0)
    stamps = np.cumsum([0.0, 0.01, 0.013, 0.007, 0.02])
    accel = np.linspace(-3.0, 8.0, 12)
    outs = [est.update(ns(t), accel * t)[0] for t in stamps]
    assert outs[0] is None
    for a in outs[1:]:
        np.testing.assert_allclose(a, accel, rtol=1e-12)


@pytest.mark.parametrize("tau", [0.0, 0.05])
def test_low_pass_follows_an_acceleration_ramp_with_lag_tau_plus_half_dt(tau: float) -> None:
    """v = j t^2 / 2: the raw difference is j (t_k - dt/2); the filtered error obeys
    e_k = (1 - alpha)(e_{k-1} + j dt), e_1 = 0, i.e. e_k = j tau (1 - (1 - alpha)^(k - 1))."""
    j, dt = 2.0, 0.01
    est = JointAccelerationEstimator(tau, max_gap=1.0)
    alpha = dt / (tau + dt)
    t = np.arange(200) * dt
    assert est.update(ns(t[0]), np.full(12, 0.5 * j * t[0] ** 2))[0] is None
    for k in range(1, len(t)):
        a, note = est.update(ns(t[k]), np.full(12, 0.5 * j * t[k] ** 2))
        assert note == "" and a is not None
        raw = j * (t[k] - dt / 2)
        expected = raw - j * tau * (1 - (1 - alpha) ** (k - 1))
        np.testing.assert_allclose(a, expected, rtol=1e-9, atol=1e-12)
    # after the transient: the estimate is the true acceleration delayed by tau + dt/2
    assert a[0] == pytest.approx(j * (t[-1] - tau - dt / 2), rel=1e-6)


def test_low_pass_step_response() -> None:
    tau, dt = 0.03, 0.01
    est = JointAccelerationEstimator(tau, max_gap=1.0)
    est.update(ns(0.0), np.zeros(12))
    est.update(ns(dt), np.zeros(12))                 # acceleration 0 so far
    v = 0.0
    outs = []
    for k in range(2, 12):                       # then a constant 1 rad/s^2
        v += dt
        outs.append(est.update(ns(k * dt), np.full(12, v))[0][0])
    expected = [1 - (tau / (tau + dt)) ** (k + 1) for k in range(10)]
    np.testing.assert_allclose(outs, expected, rtol=1e-12)


def test_estimator_rejects_backward_stamps_and_resets_after_a_gap() -> None:
    est = JointAccelerationEstimator(0.0, max_gap=0.1)
    est.update(ns(1.0), np.zeros(12))
    assert est.rejects(ns(1.0)) and est.rejects(ns(0.9)) and not est.rejects(ns(1.01))
    a, _ = est.update(ns(1.05), np.full(12, 0.5))
    np.testing.assert_allclose(a, 10.0)
    a, note = est.update(ns(1.5), np.full(12, 1.0))  # gap 0.45 s > 0.1 s
    assert a is None and "gap" in note
    a, _ = est.update(ns(1.52), np.full(12, 1.2))
    np.testing.assert_allclose(a, 10.0)


def test_pipeline_uses_the_configured_filter() -> None:
    tau, dt, j = 0.04, 0.02, 5.0
    p = pipeline(joint_accel_time_constant=tau)
    ref = JointAccelerationEstimator(tau, 0.5)
    p.on_terrain(ns(0.0), **FLAT)
    for k in range(8):
        t = k * dt
        v = np.zeros(12)
        v[8:12] = WHEEL_FWD * 0.5 * j * t * t
        p.on_imu(ns(t), **imu_payload())
        p.on_joint_state(ns(t), **joint_payload(velocity=v))
        r = p.cycle(ns(t))
        a_ref, _ = ref.update(ns(t), v)
        if k == 0:
            assert r.level == UNKNOWN
        else:
            assert r.level == OK, r.reason
            np.testing.assert_allclose(r.model_input.joint_acceleration[0], a_ref, rtol=1e-12)


# --- IMU conversion -------------------------------------------------------------------------------
def test_imu_specific_force_and_rates_are_rotated_to_the_world_without_gravity() -> None:
    """A platform rolled by 0.2 rad at rest measures gravity in the body frame; a = 0. Its body
    rates map to the world by R; a ramp of omega gives a constant angular acceleration."""
    roll = 0.2
    q = [math.sin(roll / 2), 0.0, 0.0, math.cos(roll / 2)]
    R = np.array([[1, 0, 0], [0, math.cos(roll), -math.sin(roll)], [0, math.sin(roll), math.cos(roll)]])
    f_body = R.T @ np.array([0.0, 0.0, G])
    p = pipeline()
    p.on_terrain(ns(0.0), **FLAT)
    alpha_body = np.array([0.0, 0.3, 0.6])
    results = []
    for k in range(3):
        t = 0.01 * k
        p.on_imu(ns(t), **imu_payload(q=q, w=alpha_body * t, f=f_body))
        p.on_joint_state(ns(t), **joint_payload())
        results.append(p.cycle(ns(t)))
    inp = results[2].model_input
    assert inp is not None
    np.testing.assert_allclose(inp.attitude[0], [roll, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(inp.linear_acceleration[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(inp.angular_velocity[0], R @ (alpha_body * 0.02), atol=1e-12)
    np.testing.assert_allclose(inp.angular_acceleration[0], R @ alpha_body, atol=1e-9)
    np.testing.assert_allclose(results[1].model_input.angular_acceleration[0], R @ alpha_body, atol=1e-9)
    # the first IMU sample has no angular acceleration yet: zero (and the joint state is first too)
    assert results[0].level == UNKNOWN


def test_imu_heading_drops_out() -> None:
    """Turning the IMU's world frame about gravity (any heading) changes nothing."""
    att = np.array([0.1, -0.07, 0.0])
    R0 = attitude_to_quaternion_rep(attitude_from_rep(att))
    w_body, f_body = np.array([0.1, -0.2, 0.3]), np.array([0.4, 0.1, G])
    outs = []
    for heading in (0.0, 1.0, 2.5, -3.0):
        qz = np.array([0.0, 0.0, math.sin(heading / 2), math.cos(heading / 2)])
        q = quat_mul(qz, R0)     # world-side rotation about z
        p = pipeline()
        p.on_terrain(ns(0.0), **FLAT)
        for k in range(2):
            p.on_imu(ns(0.01 * k), **imu_payload(q=q, w=w_body, f=f_body))
            p.on_joint_state(ns(0.01 * k), **joint_payload())
        r = p.cycle(ns(0.01))
        assert r.level != UNKNOWN, r.reason
        np.testing.assert_allclose(r.model_input.attitude[0], att, atol=1e-12)
        outs.append(r)
    for r in outs[1:]:
        assert_outputs_equal(r.output, outs[0].output)
        np.testing.assert_allclose(r.model_input.linear_acceleration, outs[0].model_input.linear_acceleration, atol=1e-12)  # noqa: E501
        np.testing.assert_allclose(r.model_input.angular_velocity, outs[0].model_input.angular_velocity, atol=1e-12)


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of x, y, z, w quaternions."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ]
    )


# --- input selection by stamp ------------------------------------------------------------------------
def test_latest_sample_at_or_before_the_joint_stamp_is_used() -> None:
    p = pipeline()
    rolls = {0.00: 0.01, 0.05: 0.02, 0.10: 0.03, 0.15: 0.04}
    for t, roll in rolls.items():
        p.on_imu(
            ns(t),
            **imu_payload(
                q=[math.sin(roll / 2), 0, 0, math.cos(roll / 2)], f=[0.0, G * math.sin(roll), G * math.cos(roll)]
            ),
        )
    p.on_terrain(ns(0.0), **FLAT)
    p.on_terrain(ns(0.12), **{**FLAT, "contact_hint": [1, 1, 1, 1]})
    p.on_joint_state(ns(0.09), **joint_payload())
    p.on_joint_state(ns(0.10), **joint_payload())
    r = p.cycle(ns(0.10))
    assert r.stamp == 0.10 and r.level == OK, r.reason
    assert r.model_input.attitude[0, 0] == pytest.approx(0.03, abs=1e-12)  # the sample at 0.10, not 0.15
    np.testing.assert_array_equal(r.model_input.contact_hint[0], [0, 0, 0, 0])  # terrain of 0.0, not 0.12
    p.on_joint_state(ns(0.125), **joint_payload())
    r = p.cycle(ns(0.125))
    assert r.model_input.attitude[0, 0] == pytest.approx(0.03, abs=1e-12)
    np.testing.assert_array_equal(r.model_input.contact_hint[0], [1, 1, 1, 1])


def test_only_newer_samples_or_none_is_unknown() -> None:
    p = pipeline(terrain_source="topic")
    p.on_joint_state(ns(1.0), **joint_payload())
    p.on_joint_state(ns(1.01), **joint_payload())
    r = p.cycle(ns(1.01))
    assert r.level == UNKNOWN and "no imu received" in r.reason and "no terrain received" in r.reason
    p.on_imu(ns(1.02), **imu_payload())
    p.on_terrain(ns(1.02), **FLAT)
    r = p.cycle(ns(1.01))
    assert "no imu at or before the joint-state stamp" in r.reason
    assert "no terrain at or before the joint-state stamp" in r.reason


@pytest.mark.parametrize("kind,timeout", [("imu", 0.2), ("terrain", 1.0)])
def test_stale_inputs_are_unknown_then_recover(kind: str, timeout: float) -> None:
    p = pipeline(max_stamp_gap=5.0, terrain_source="topic")
    assert good_cycle(p, 0.0).level == UNKNOWN
    assert good_cycle(p, 0.02).level == OK
    t = 0.02 + timeout + 0.05
    if kind == "imu":
        p.on_terrain(ns(t), **FLAT)
    else:
        p.on_imu(ns(t), **imu_payload())
    p.on_joint_state(ns(t), **joint_payload())
    r = p.cycle(ns(t))
    assert r.level == UNKNOWN and r.output is None
    assert r.reason == f"{kind} older than {timeout:g} s (age {timeout + 0.05:.3f} s)"
    r = good_cycle(p, t + 0.02)
    assert r.level == OK, r.reason


def test_joint_timeout_applies_to_the_cycle_time() -> None:
    p = pipeline(joint_timeout=0.1)
    good_cycle(p, 0.0)
    assert good_cycle(p, 0.02).level == OK
    r = p.cycle(ns(0.5))  # a timer cycle long after the last joint state
    assert r.level == UNKNOWN and "joint_states older than 0.1 s" in r.reason
    assert r.stamp == 0.02  # stamped with the inputs' joint-state stamp
    assert p.cycle(ns(0.1)).level == OK


def test_no_joint_state_at_all() -> None:
    r = pipeline(terrain_source="topic").cycle(ns(3.0))
    assert (r.level, r.reason, r.stamp) == (
        UNKNOWN,
        "no joint_states received; no imu received; no terrain received",
        3.0,
    )
    # terrain_source auto (the default): the support plane may stand in, so no terrain reason
    r = pipeline().cycle(ns(3.0))
    assert (r.level, r.reason, r.terrain_source) == (UNKNOWN, "no joint_states received; no imu received", "")


def test_auto_terrain_falls_back_to_the_support_plane_and_back() -> None:
    """auto: a fresh good terrain sample is used (terrain_source 'topic'); a stale or bad one, or
    none, gives the support plane ('support_plane'), with the same loads on flat ground; the
    stamp sync waits for terrain only once a terrain message has been received."""
    p = pipeline(max_stamp_gap=5.0)
    assert p.required_kinds() == ("imu",)
    p.on_imu(ns(0.0), **imu_payload())
    p.on_joint_state(ns(0.0), **joint_payload())
    p.on_imu(ns(0.02), **imu_payload())
    p.on_joint_state(ns(0.02), **joint_payload())
    plane = p.cycle(ns(0.02))
    assert (plane.level, plane.terrain_source) == (OK, "support_plane"), plane.reason
    topic = good_cycle(p, 0.04)
    assert (topic.level, topic.terrain_source) == (OK, "topic")
    assert p.required_kinds() == ("imu", "terrain")
    np.testing.assert_allclose(plane.output.normal_force, topic.output.normal_force, rtol=0, atol=1e-9)
    np.testing.assert_allclose(plane.output.margin, topic.output.margin, rtol=0, atol=1e-9)
    p.on_terrain(ns(0.06), **BAD_TERRAIN["bad_hint"][0])
    p.on_imu(ns(0.06), **imu_payload())
    p.on_joint_state(ns(0.06), **joint_payload())
    bad = p.cycle(ns(0.06))
    assert (bad.level, bad.terrain_source) == (OK, "support_plane")
    t = 0.06 + 1.0 + 0.05                                  # the last good terrain is stale by then
    p.on_imu(ns(t), **imu_payload())
    p.on_joint_state(ns(t), **joint_payload())
    assert p.cycle(ns(t)).terrain_source == "support_plane"
    assert good_cycle(p, t + 0.02).terrain_source == "topic"


def test_support_plane_needs_the_imu_attitude() -> None:
    with pytest.raises(ConfigError, match="support_plane needs the IMU attitude"):
        PipelineConfig(terrain_source="support_plane", attitude_source="kinematic")
    # auto with the kinematic attitude is the topic alone
    p = pipeline(attitude_source="kinematic", acceleration_source="wheels")
    p.on_joint_state(ns(0.0), **joint_payload())
    p.on_joint_state(ns(0.02), **joint_payload())
    assert "no terrain received" in p.cycle(ns(0.02)).reason
    assert p.required_kinds() == ("terrain",)


# --- bad input ------------------------------------------------------------------------------------
def _bad_joint(**changes: Any) -> dict[str, Any]:
    payload = joint_payload()
    payload.update(changes)
    return payload


NAN_POS = Q0.copy()
NAN_POS[4] = math.nan
INF_VEL = np.zeros(12)
INF_VEL[11] = math.inf

BAD_JOINTS = {
    "nan_position": (_bad_joint(position=NAN_POS), "joint_states position of joint 'shoulder_rf' is not finite"),
    "inf_velocity": (_bad_joint(velocity=INF_VEL), "joint_states velocity of joint 'wheel_lr' is not finite"),
    "missing_joint": (
        {"names": list(JOINTS[:-1]), "position": Q0[:-1], "velocity": np.zeros(11)},
        "joint_states lacks joint 'wheel_lr'",
    ),
    "short_position": (_bad_joint(position=Q0[:11]), "joint_states has 12 names but 11 positions"),
    "no_velocity": (_bad_joint(velocity=[]), "joint_states has no velocity"),
    "short_velocity": (_bad_joint(velocity=np.zeros(10)), "joint_states has 12 names but 10 velocities"),
    "duplicate_name": (
        {"names": list(JOINTS[:11]) + ["wheel_rf"], "position": Q0, "velocity": np.zeros(12)},
        "joint_states has the name 'wheel_rf' twice",
    ),
    "garbage": (_bad_joint(position=["a"] * 12), "joint_states position/velocity is not numeric"),
}


@pytest.mark.parametrize("case", sorted(BAD_JOINTS))
def test_bad_joint_states_are_unknown_then_recover(case: str) -> None:
    payload, reason = BAD_JOINTS[case]
    p = pipeline()
    good_cycle(p, 0.0)
    v1 = np.zeros(12)
    v1[8:12] = 0.2 * WHEEL_FWD
    assert good_cycle(p, 0.02, v1).level == OK
    p.on_imu(ns(0.04), **imu_payload())
    assert p.on_joint_state(ns(0.04), **payload) == reason
    r = p.cycle(ns(0.04))
    assert (r.level, r.reason, r.output, r.model_input) == (UNKNOWN, reason, None, None)
    # recovery at once; the rejected message did not touch the estimator (0.02 -> 0.06)
    v2 = np.zeros(12)
    v2[8:12] = 0.6 * WHEEL_FWD
    r = good_cycle(p, 0.06, v2)
    assert r.level == OK, r.reason
    np.testing.assert_allclose(r.model_input.joint_acceleration[0, 8:12], 10.0 * WHEEL_FWD, rtol=1e-9)


@pytest.mark.parametrize("back", [0.0, 0.01])
def test_joint_stamp_backwards_or_repeated_is_rejected_and_the_estimator_kept(back: float) -> None:
    p = pipeline()
    good_cycle(p, 1.0)
    v1 = np.full(12, 0.1)
    assert good_cycle(p, 1.02, v1).level == OK
    t_bad = 1.02 - back
    p.on_joint_state(ns(t_bad), **joint_payload(velocity=np.full(12, 99.0)))
    r = p.cycle(ns(t_bad))
    assert r.level == UNKNOWN and r.reason.startswith("joint_states stamp went backwards")
    assert r.stamp == t_bad
    r = good_cycle(p, 1.04, np.full(12, 0.3))
    assert r.level == OK
    np.testing.assert_allclose(r.model_input.joint_acceleration[0], 10.0, rtol=1e-9)


def test_a_gap_resets_the_joint_estimator() -> None:
    p = pipeline(max_stamp_gap=0.1)
    good_cycle(p, 0.0)
    assert good_cycle(p, 0.02).level == OK
    r = good_cycle(p, 0.5)
    assert r.level == UNKNOWN and r.reason.startswith("estimating joint accelerations (estimator reset")
    assert good_cycle(p, 0.52).level == OK


def _q_nonunit() -> list[float]:
    return [0.0, 0.0, 0.0, 1.1]


BAD_IMU = {
    "zero_quaternion": (imu_payload(q=[0, 0, 0, 0]), "imu orientation quaternion is zero"),
    "non_unit_quaternion": (imu_payload(q=_q_nonunit()), "imu orientation quaternion is not unit (|q| = 1.100000)"),
    "nan_quaternion": (imu_payload(q=[0, math.nan, 0, 1]), "imu orientation quaternion is not finite"),
    "no_orientation": (imu_payload(cov0=-1.0), "imu has no orientation (orientation_covariance[0] = -1)"),
    "nan_rate": (imu_payload(w=[0, math.nan, 0]), "imu angular_velocity is not finite"),
    "inf_accel": (imu_payload(f=[0, 0, math.inf]), "imu linear_acceleration is not finite"),
    "short_quaternion": (imu_payload(q=[0, 0, 1]), "imu orientation has 3 values, expected 4"),
}


@pytest.mark.parametrize("case", sorted(BAD_IMU))
def test_bad_imu_is_unknown_then_recovers(case: str) -> None:
    payload, reason = BAD_IMU[case]
    p = pipeline()
    good_cycle(p, 0.0)
    assert good_cycle(p, 0.02).level == OK
    assert p.on_imu(ns(0.04), **payload) == reason
    p.on_joint_state(ns(0.04), **joint_payload())
    r = p.cycle(ns(0.04))
    assert (r.level, r.reason, r.output) == (UNKNOWN, reason, None)
    assert good_cycle(p, 0.06).level == OK


def test_imu_stamp_backwards_is_unknown_until_a_newer_sample() -> None:
    p = pipeline()
    good_cycle(p, 0.0)
    assert good_cycle(p, 0.02).level == OK
    assert p.on_imu(ns(0.01), **imu_payload()).startswith("imu stamp went backwards")
    p.on_joint_state(ns(0.03), **joint_payload())
    r = p.cycle(ns(0.03))
    assert r.level == UNKNOWN and r.reason.startswith("imu stamp went backwards")
    assert good_cycle(p, 0.04).level == OK


def test_imu_is_optional_for_kinematic_attitude_and_wheel_acceleration() -> None:
    p = pipeline(attitude_source="kinematic", acceleration_source="wheels")
    assert p.required_kinds() == ("terrain",)
    p.on_terrain(ns(0.0), **FLAT)
    for t in (0.0, 0.02):
        p.on_joint_state(ns(t), **joint_payload())
        r = p.cycle(ns(t))
    assert r.level == OK, r.reason
    assert r.model_input.attitude is None and r.model_input.angular_velocity is None
    assert r.model_input.linear_acceleration is None and math.isnan(r.attitude_discrepancy)
    np.testing.assert_allclose(r.output.normal_force, [[10.89] * 4], atol=1e-9)
    # a bad IMU does not matter then, a good tilted one gives the discrepancy (the tilt)
    p.on_imu(ns(0.03), **imu_payload(q=[0, 0, 0, 0]))
    p.on_joint_state(ns(0.04), **joint_payload())
    r = p.cycle(ns(0.04))
    assert r.level == OK and math.isnan(r.attitude_discrepancy)
    pitch = 0.1
    p.on_imu(ns(0.05), **imu_payload(q=[0, math.sin(pitch / 2), 0, math.cos(pitch / 2)]))
    p.on_joint_state(ns(0.06), **joint_payload())
    r = p.cycle(ns(0.06))
    assert r.level == OK and r.attitude_discrepancy == pytest.approx(pitch, abs=1e-9)
    assert r.model_input.attitude is None and r.model_input.angular_velocity is None


def test_kinematic_attitude_with_imu_acceleration_needs_the_imu() -> None:
    p = pipeline(attitude_source="kinematic", acceleration_source="imu")
    assert p.required_kinds() == ("imu", "terrain")
    p.on_terrain(ns(0.0), **FLAT)
    p.on_joint_state(ns(0.0), **joint_payload())
    p.on_joint_state(ns(0.02), **joint_payload())
    assert p.cycle(ns(0.02)).reason == "no imu received"
    r = good_cycle(p, 0.04)
    assert r.level == OK and r.model_input.attitude is None
    np.testing.assert_allclose(r.model_input.linear_acceleration, 0.0, atol=1e-12)


BAD_TERRAIN = {
    "nan_height": ({**FLAT, "ground_height": [0, 0, math.nan, 0]}, "terrain ground_height is not finite at wheel lf"),
    "bad_hint": ({**FLAT, "contact_hint": [0, 3, 0, 0]}, "terrain contact_hint must be 0, 1 or 2, got 3 at wheel rr"),
    "short_slope": ({**FLAT, "slope_lateral": [0, 0, 0]}, "terrain slope_lateral has 3 values, expected 4"),
}


@pytest.mark.parametrize("case", sorted(BAD_TERRAIN))
def test_bad_terrain_is_unknown_then_recovers(case: str) -> None:
    payload, reason = BAD_TERRAIN[case]
    p = pipeline(terrain_source="topic")
    good_cycle(p, 0.0)
    assert good_cycle(p, 0.02).level == OK
    assert p.on_terrain(ns(0.04), **payload) == reason
    p.on_imu(ns(0.04), **imu_payload())
    p.on_joint_state(ns(0.04), **joint_payload())
    r = p.cycle(ns(0.04))
    assert (r.level, r.reason) == (UNKNOWN, reason)
    assert good_cycle(p, 0.06).level == OK


def test_model_errors_are_unknown_with_the_model_message_then_recover() -> None:
    """A front/rear elevation difference of 1 m (longer than the leg base) admits no kinematic
    attitude (no rest pose): the model's AttitudeError message becomes the reason."""
    p = pipeline(attitude_source="kinematic", acceleration_source="wheels")
    p.on_terrain(ns(0.0), **FLAT)
    p.on_joint_state(ns(0.0), **joint_payload())
    p.on_joint_state(ns(0.02), **joint_payload())
    assert p.cycle(ns(0.02)).level == OK
    p.on_terrain(ns(0.03), **{**FLAT, "ground_height": [0.0, 1.0, 0.0, 1.0]})
    p.on_joint_state(ns(0.04), **joint_payload())
    r = p.cycle(ns(0.04))
    assert r.level == UNKNOWN and r.output is None and r.model_input is not None
    assert "admit no rest pose" in r.reason and "RF, RR, LF, LR [0.0000, 1.0000, 0.0000, 1.0000] m" in r.reason
    p.on_terrain(ns(0.05), **FLAT)
    p.on_joint_state(ns(0.06), **joint_payload())
    assert p.cycle(ns(0.06)).level == OK


def test_level_monitor_restarts_after_unknown() -> None:
    """With warn above the static margin the level is WARN; leaving WARN needs min_duration,
    but after an UNKNOWN cycle the monitor restarts and takes the current level at once."""
    static_min = 8.712 / 43.56  # thesis Conf_0 side margin per weight (m)
    levels = LevelConfig(warn=static_min + 0.01, alarm=0.01, hysteresis=0.0, min_duration=10.0)
    p = pipeline(levels=levels)
    good_cycle(p, 0.0)
    r = good_cycle(p, 0.02)
    assert r.level == WARN and "left edge" in r.reason
    p.on_joint_state(ns(0.03), **_bad_joint(position=NAN_POS))
    assert p.cycle(ns(0.03)).level == UNKNOWN
    r = good_cycle(p, 0.04)
    assert r.level == WARN
    assert p.policy_state.level == WARN
    # the same stream through a fresh pipeline with a lower warn level gives OK at once
    p2 = pipeline(levels=LevelConfig(warn=0.05, alarm=0.02, min_duration=10.0))
    good_cycle(p2, 0.0)
    assert good_cycle(p2, 0.02).level == OK


def test_alarm_when_margin_below_alarm_threshold() -> None:
    p = pipeline(levels=LevelConfig(warn=0.5, alarm=0.3))
    good_cycle(p, 0.0)
    assert good_cycle(p, 0.02).level == ALARM


# --- joint names --------------------------------------------------------------------------------------
def test_joint_name_map_order_and_extra_joints() -> None:
    names = {j: f"rover/{j}_joint" for j in JOINTS}
    p = pipeline(joint_names=names)
    order = np.random.default_rng(3).permutation(12)
    msg_names = [names[JOINTS[i]] for i in order] + ["camera_pan"]
    p.on_terrain(ns(0.0), **FLAT)
    for k, t in enumerate((0.0, 0.02)):
        vel = np.zeros(12)
        vel[8:12] = WHEEL_FWD * k * 0.4
        p.on_imu(ns(t), **imu_payload())
        p.on_joint_state(ns(t), msg_names, list(Q0[order]) + [1.0], list(vel[order]) + [math.nan])
        r = p.cycle(ns(t))
    assert r.level == OK, r.reason
    np.testing.assert_allclose(r.model_input.joint_position[0], Q0)
    np.testing.assert_allclose(r.model_input.joint_acceleration[0, 8:12], WHEEL_FWD * 20.0)
    p.on_joint_state(ns(0.04), list(JOINTS), Q0, np.zeros(12))
    assert p.cycle(ns(0.04)).reason == "joint_states lacks joint 'differential_r' (name 'rover/differential_r_joint')"


# --- offline use ----------------------------------------------------------------------------------------
def _mixed_stream() -> list[tuple[str, int, Any]]:
    rng = np.random.default_rng(7)
    msgs: list[tuple[str, int, Any]] = [("terrain", ns(0.0), FLAT)]
    for k in range(30):
        t = 0.01 * k
        roll, pitch = 0.05 * math.sin(3 * t), 0.03 * math.cos(2 * t)
        q = attitude_to_quaternion_rep(attitude_from_rep(np.array([roll, pitch, 0.0])))
        msgs.append(("imu", ns(t + 0.003), imu_payload(q=q, w=rng.normal(0, 0.1, 3), f=[rng.normal(0, 0.2), 0.0, G])))
        if k % 2 == 0:
            vel = np.zeros(12)
            vel[8:12] = WHEEL_FWD * 4.0 * math.sin(5 * t)
            msgs.append(("joint_states", ns(t), joint_payload(velocity=vel)))
        if k == 13:  # one bad IMU sample, the latest before the joint state at 0.14
            msgs.append(("imu", ns(t + 0.005), imu_payload(q=[0, 0, 0, 0])))
        if k == 20:
            msgs.append(("terrain", ns(t), {**FLAT, "slope_lateral": [0.02] * 4}))
    return msgs


def test_sort_messages_puts_imu_and_terrain_first_at_equal_stamps() -> None:
    msgs = [
        ("joint_states", ns(1.0), "j1"),
        ("imu", ns(1.0), "i1"),
        ("terrain", ns(0.5), "t0"),
        ("imu", ns(1.0), "i2"),
        ("joint_states", ns(0.5), "j0"),
    ]
    assert [m[2] for m in sort_messages(msgs)] == ["t0", "j0", "i1", "i2", "j1"]
    with pytest.raises(ValueError, match="unknown message kind"):
        sort_messages([("odom", 0.0, None)])


def test_feed_accepts_positional_payloads() -> None:
    p = pipeline()
    assert p.feed("terrain", ns(0.0), ([0] * 4, [0] * 4, [0] * 4, [0] * 4)) is None
    assert p.feed("imu", ns(0.0), (IDENTITY, 0.0, [0, 0, 0], AT_REST)) is None
    r = p.feed("joint_states", ns(0.0), (list(JOINTS), Q0, np.zeros(12)))
    assert isinstance(r, CycleResult) and r.level == UNKNOWN


# --- config -------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs,field",
    [
        ({"imu_timeout": -1.0}, "imu_timeout"),
        ({"terrain_timeout": math.nan}, "terrain_timeout"),
        ({"joint_accel_time_constant": -0.1}, "joint_accel_time_constant"),
        ({"attitude_source": "gps"}, "attitude_source"),
        ({"acceleration_source": "imu2"}, "acceleration_source"),
        ({"convention": "newton"}, "convention"),
        ({"max_stamp_gap": 0}, "max_stamp_gap"),
        ({"quaternion_tolerance": 2.0}, "quaternion_tolerance"),
        ({"joint_names": {j: j for j in JOINTS[:-1]}}, "joint_names.wheel_lr"),
        ({"joint_names": {**{j: j for j in JOINTS}, "wheel_lr": "wheel_rf"}}, "joint_names.wheel_lr"),
        ({"joint_names": {**{j: j for j in JOINTS}, "tail": "x"}}, "joint_names.tail"),
        ({"levels": LevelConfig(warn=0.01, alarm=0.02)}, "levels.alarm"),
        ({"levels": LevelConfig(min_duration=-1.0)}, "levels.min_duration"),
    ],
)
def test_config_errors_name_the_field(kwargs: dict[str, Any], field: str) -> None:
    with pytest.raises(ConfigError) as info:
        PipelineConfig(**kwargs)
    assert info.value.field == field
    assert str(info.value).startswith(field)


def test_thesis_convention_runs() -> None:
    results = pipeline(convention="thesis").run_messages(static_stream(3))
    assert results[-1].level == OK
    np.testing.assert_allclose(results[-1].output.normal_force, [[10.89] * 4], atol=1e-9)


def test_stamped_buffer_prunes_but_keeps_one_older_sample() -> None:
    buf: StampedBuffer[int] = StampedBuffer(1.0)
    for k in range(50):
        buf.append(ns(0.1 * k), k)
    assert len(buf) <= 12
    assert buf.latest_at(ns(4.9 - 1.0 - 0.05)) is not None
    assert buf.latest_at(ns(4.9)) == (ns(4.9), 49)
    assert buf.latest_at(ns(4.45))[1] == 44
    with pytest.raises(ValueError):
        buf.append(ns(1.0), 0)


# --- peer criteria, the driving criterion and the time to tip ---------------------------------------
from rover_stability.criteria import peer_criteria as crit  # noqa: E402
from rover_stability.criteria.reference.time_to_tip import TimeToTip as ReferenceTimeToTip  # noqa: E402

#: Side margin per weight of Conf_0 at rest (m), and its change per m/s^2 of lateral acceleration:
#: computed here by the model on hand-built inputs (the margin is linear in the applied load).
_M0 = float(RoverModel(PARAMS).evaluate(hand_input(1)).margin_min_per_weight[0])
_M_PER_A = (
    float(
        RoverModel(PARAMS)
        .evaluate(hand_input(1, linear_acceleration=np.array([0.0, 1.0, 0.0])))
        .margin_min_per_weight[0]
    )
    - _M0
)


def lateral_run(
    p: StabilityPipeline, margins: np.ndarray, dt: float = 0.02, t0: float = 50.0, hint: Any = (0, 0, 0, 0)
) -> tuple[list[CycleResult], np.ndarray, np.ndarray]:
    """Cycles with the IMU's lateral specific force chosen for the given thesis margins per weight
    (m); returns the results, the stamps and the lateral accelerations."""
    accel = (np.asarray(margins, float) - _M0) / _M_PER_A
    stamps = t0 + dt * np.arange(len(accel))
    results = []
    for t, a in zip(stamps, accel):
        p.on_imu(ns(t), **imu_payload(f=(0.0, a, G)))
        p.on_terrain(ns(t), **{**FLAT, "contact_hint": list(hint)})
        p.on_joint_state(ns(t), **joint_payload())
        results.append(p.cycle(ns(t)))
    return results, stamps, accel


def hand_lateral(accel: np.ndarray, hint: Any = (0, 0, 0, 0)) -> tuple[Any, ModelInput]:
    """The model on hand-built inputs with the lateral accelerations (independent of the pipeline)."""
    n = len(accel)
    lin = np.zeros((n, 3))
    lin[:, 1] = accel
    inp = hand_input(n, linear_acceleration=np.zeros(3))
    inp.linear_acceleration[:] = lin
    inp.contact_hint[:] = np.asarray(hint, np.uint8)
    return RoverModel(PARAMS).evaluate(inp), inp


def test_cycles_carry_the_peer_criteria_and_the_time_to_tip() -> None:
    """criteria() of the model output on the hint's support polygon, and the time to tip of the
    thesis margin series (the reference TimeToTip on the model's margins): equal to 1e-9; UNKNOWN: none, NaN."""
    margins = np.linspace(0.2, 0.1, 60)
    results, stamps, accel = lateral_run(pipeline(), margins)
    assert results[0].level == UNKNOWN and results[0].criteria is None and math.isnan(results[0].time_to_tip)
    out, inp = hand_lateral(accel[1:])
    np.testing.assert_allclose([r.output.margin_min_per_weight[0] for r in results[1:]], margins[1:], atol=1e-12)
    peers = crit.criteria(out, crit.support_from_hint(inp.contact_hint))
    for name in (
        "force_angle",
        "static_margin",
        "energy_margin",
        "dynamic_margin",
        "force_angle_min",
        "static_margin_min",
        "energy_margin_min",
        "dynamic_margin_min",
    ):
        got = np.concatenate([getattr(r.criteria, name) for r in results[1:]])
        np.testing.assert_allclose(got, getattr(peers, name), atol=1e-9, rtol=0, err_msg=name)
    expected = ReferenceTimeToTip().run(stamps[1:], out.margin_min_per_weight)
    got = np.array([r.time_to_tip for r in results[1:]])
    assert np.all(np.isinf(got[:4])) and np.all(np.isfinite(got[4:]))  # min_samples = 5
    np.testing.assert_allclose(got, expected, atol=1e-9, rtol=0)
    # a linear fall: the linear fit predicts the crossing exactly (m / slope)
    slope = (margins[-1] - margins[0]) / (stamps[-1] - stamps[0])
    assert got[-1] == pytest.approx(margins[-1] / -slope, rel=1e-6)


def test_time_to_tip_warns_early_on_a_ramp_then_the_level_monitor_leaves_warn() -> None:
    """The margin falls at 0.05 m/s from 0.2 m to 0.1 m, then holds. With time_to_tip_warn = 3 s the
    level is WARN from the first cycle predicting a tip within 3 s (m ~0.15 m, far above the 0.05 m
    threshold); once the prediction is above 3 s again (the fit's window has left the ramp) WARN is
    kept for level_min_duration, then OK. Without it the same run stays OK."""
    dt, window, warn_time = 0.02, 1.0, 3.0
    ramp = 0.2 - 0.05 * dt * np.arange(101)  # 2 s down to 0.1 m
    margins = np.concatenate([ramp, np.full(150, ramp[-1])])  # then 3 s constant
    levels = LevelConfig(warn=0.05, alarm=0.02, hysteresis=0.005, min_duration=0.5)
    early, stamps, _ = lateral_run(
        pipeline(levels=levels, time_to_tip_window=window, time_to_tip_warn=warn_time), margins
    )
    plain, _, _ = lateral_run(pipeline(levels=levels, time_to_tip_window=window), margins)
    assert {r.level for r in plain[1:]} == {OK}
    ttt = np.array([r.time_to_tip for r in early])
    np.testing.assert_array_equal(ttt[1:], [r.time_to_tip for r in plain[1:]])  # same prediction
    below = np.flatnonzero(ttt < warn_time)
    first, last = int(below[0]), int(below[-1])
    lv = [r.level for r in early]
    assert lv[1:first] == [OK] * (first - 1)
    assert lv[first] == WARN and early[first].reason.startswith(f"time to tip {ttt[first]:.2f} s below 3 s")
    assert margins[first] > 0.14 and stamps[first] - stamps[1] < 1.2  # ~1 s into the ramp
    assert set(lv[first : last + 1]) == {WARN} and np.all(ttt[first : last + 1] < warn_time)
    assert last > 100 and margins[last] == ramp[-1]  # the fit still sees the ramp
    # leaving WARN: OK after min_duration (0.5 s) of a prediction above 3 s
    back = next(k for k in range(last + 1, len(lv)) if lv[k] == OK)
    assert stamps[back] - stamps[last + 1] == pytest.approx(0.5, abs=1e-9)
    assert set(lv[last + 1 : back]) == {WARN} and set(lv[back:]) == {OK}


def test_time_to_tip_restarts_after_unknown() -> None:
    """An UNKNOWN cycle resets the time-to-tip history (like the level monitor): afterwards the
    prediction is TimeToTip on the new samples only (+inf until 5 samples)."""
    margins = np.linspace(0.2, 0.1, 40)
    p = pipeline()
    before, _, _ = lateral_run(p, margins[:20])
    assert np.isfinite(before[-1].time_to_tip)
    t_bad = 50.0 + 0.02 * 20
    p.on_joint_state(ns(t_bad), **_bad_joint(position=NAN_POS))
    bad = p.cycle(ns(t_bad))
    assert bad.level == UNKNOWN and math.isnan(bad.time_to_tip) and bad.criteria is None
    after, stamps, accel = lateral_run(p, margins[21:], t0=t_bad + 0.02)
    out, _ = hand_lateral(accel)
    expected = ReferenceTimeToTip().run(stamps, out.margin_min_per_weight)
    got = np.array([r.time_to_tip for r in after])
    assert np.all(np.isinf(got[:4])) and np.isfinite(got[4])
    np.testing.assert_allclose(got, expected, atol=1e-9, rtol=0)


@pytest.mark.parametrize(
    "criterion,name",
    [
        ("dynamic_margin", "dynamic_margin"),
        ("static_margin", "static_margin"),
        ("energy_margin", "energy_margin"),
        ("force_angle", "force_angle"),
    ],
)
def test_the_criterion_drives_the_level(criterion: str, name: str) -> None:
    """Lateral acceleration brings the thesis margin (and DSM, equal on level ground) to 0.03 m:
    WARN; the static margin and the energy margin ignore the inertial load (OK); the force-angle
    measure per weight (rad) follows the load."""
    margins = np.full(8, 0.03)
    results, stamps, accel = lateral_run(pipeline(criterion=criterion), margins)
    out, inp = hand_lateral(accel[1:])
    peers = crit.criteria(out, crit.support_from_hint(inp.contact_hint))
    value = {
        "dynamic_margin": peers.dynamic_margin_min,
        "static_margin": peers.static_margin_min,
        "energy_margin": peers.energy_margin_min,
        "force_angle": peers.force_angle_min / out.weight,
    }[criterion]
    ttt = ReferenceTimeToTip().run(stamps[1:], value)
    for r, v, tt in zip(results[1:], value, ttt):
        assert r.time_to_tip == tt
        expected = ALARM if v <= 0.02 else WARN if v <= 0.05 else OK
        assert r.level == expected, (criterion, v)
        if expected != OK:
            unit = "rad" if criterion == "force_angle" else "m"
            what = "force_angle / weight" if criterion == "force_angle" else name
            assert r.reason == f"minimum {what} {v:.4f} {unit} at the right edge"
    assert {r.level for r in results[1:]} == ({WARN} if criterion == "dynamic_margin" else {OK})
    if criterion == "force_angle":
        # beta / W is ~0.1 rad here: WARN with a 0.2 rad threshold (the level_* values read in rad)
        assert np.all((value > 0.05) & (value < 0.2))
        warned, _, _ = lateral_run(pipeline(criterion=criterion, levels=LevelConfig(warn=0.2, alarm=0.05)), margins)
        assert {r.level for r in warned[1:]} == {WARN} and warned[-1].reason.endswith("rad at the right edge")
    assert PipelineConfig(criterion=criterion).criterion_name == name
    assert PipelineConfig().criterion_name == "thesis_moment"


def test_a_peer_criterion_without_support_polygon_is_alarm() -> None:
    """Three wheels known to be off the ground: no support polygon, the peer criteria are NaN; the
    thesis criterion still has its margin (0 here: ALARM), a peer criterion gives ALARM with the
    reason, time to tip 0."""
    hint = (2, 2, 2, 0)
    for criterion in ("thesis", "static_margin"):
        results, _, _ = lateral_run(pipeline(criterion=criterion), np.full(4, 0.2), hint=hint)
        for r in results[1:]:
            assert r.level == ALARM and np.all(np.isnan(r.criteria.static_margin))
            if criterion == "static_margin":
                assert r.reason == "no support polygon (fewer than two wheels can support the rover)"
                assert r.time_to_tip == 0.0
            else:
                assert r.reason == "no support: 1 wheel"


@pytest.mark.parametrize(
    "kwargs,field",
    [
        ({"criterion": "fasm"}, "criterion"),
        ({"time_to_tip_window": 0.0}, "time_to_tip_window"),
        ({"time_to_tip_order": 3}, "time_to_tip_order"),
        ({"time_to_tip_order": 1.0}, "time_to_tip_order"),
        ({"time_to_tip_warn": -1.0}, "time_to_tip_warn"),
    ],
)
def test_criterion_and_time_to_tip_config_errors_name_the_field(kwargs: dict[str, Any], field: str) -> None:
    with pytest.raises(ConfigError) as info:
        PipelineConfig(**kwargs)
    assert info.value.field == field
