"""The model's API: step vs evaluate, fast path vs reference recursion, bad input, parameters."""
from __future__ import annotations

from dataclasses import fields, replace
from pathlib import Path

import numpy as np
import pytest
import yaml
from model_helpers import params, scenario, static_input

from rover_stability.model import frames as fr
from rover_stability.model.attitude import (
    QuaternionError,
    attitude_discrepancy,
    attitude_to_quaternion_rep,
    imu_attitude,
    kinematic_attitude,
    quaternion_to_rotation_rep,
)
from rover_stability.model.contact import ContactError
from rover_stability.model.dynamics import (
    contact_forces,
    forward_recursion,
    joint_torques,
    link_loads,
    universal_wrench,
)
from rover_stability.model.kinematics import leg_frames, surface_normals
from rover_stability.model.margins import ALARM, OK, UNKNOWN, WARN, LevelConfig, LevelMonitor
from rover_stability.model.reference.recursion import reference_step
from rover_stability.model.rover_model import InputError, ModelInput, RoverModel
from rover_stability.model.rover_parameters import (
    ParameterError,
    continuous_joint_limits,
    default_config_path,
    load_params,
    params_from_dict,
)
from rover_stability.scenarios.thesis_scenarios import list_scenarios


@pytest.mark.parametrize("convention", ["physical", "thesis"])
def test_step_equals_evaluate_on_all_scenarios(convention: str) -> None:
    """All 30 scenarios in one batch (large enough for the parallel kernel on the numba
    backend) against one step per sample, every 7th sample."""
    from rover_stability.model import kernel

    model = RoverModel(params(), convention)
    specs = list_scenarios()
    inp = ModelInput.concatenate([scenario(spec.case, spec.test).model_input() for spec in specs])
    assert len(inp) >= kernel.PARALLEL_MIN_SAMPLES
    batch = model.evaluate(inp)
    rows = range(0, len(inp), 7)
    steps = [model.step(inp.sample(i)) for i in rows]
    for f in fields(batch):
        if f.name in ("weight", "convention"):
            continue
        a = getattr(batch, f.name)[rows.start:rows.stop:rows.step]
        b = np.concatenate([getattr(one, f.name) for one in steps])
        np.testing.assert_allclose(np.asarray(b, float), np.asarray(a, float), rtol=0, atol=1e-12,
                                   err_msg=f"field {f.name} (rows = every 7th sample)")


def _random_state(rng: np.random.Generator, n: int):
    q = rng.normal(size=(n, 4, 4)) * 0.6
    qd = rng.normal(size=(n, 4, 4))
    qdd = rng.normal(size=(n, 4, 4))
    for a in (q, qd, qdd):
        a[:, 1, :2] = a[:, 0, :2]
        a[:, 3, :2] = a[:, 2, :2]
    return (q, qd, qdd, rng.normal(size=(n, 3)) * 0.3, rng.normal(size=(n, 3)), rng.normal(size=(n, 3)),
            rng.normal(size=(n, 3)), rng.normal(size=(n, 4)) * 0.3, rng.normal(size=(n, 4)) * 0.3,
            rng.uniform(0, 20, size=(n, 4)))


@pytest.mark.parametrize("convention,k", [("physical", -1.0), ("thesis", 1.0)])
def test_fast_recursion_equals_the_plain_reference(convention: str, k: float) -> None:
    rng = np.random.default_rng(7)
    n = 40
    q, qd, qdd, att, w0, wd0, a0, bz, by, nf = _random_state(rng, n)
    p = params()
    frames = leg_frames(p, q, bz, att)
    loads = link_loads(p, frames, forward_recursion(frames, qd, qdd, w0, wd0, a0), convention)
    fc = contact_forces(nf, surface_normals(bz, by))
    uw = universal_wrench(loads, frames.contact, fc)
    Q = joint_torques(frames, loads, fc)
    for i in range(n):
        ref = reference_step(p, q[i], qd[i], qdd[i], att[i], w0[i], wd0[i], a0[i], bz[i], fc[i], k)
        np.testing.assert_allclose(Q[i], ref["Q"], rtol=0, atol=1e-12)
        np.testing.assert_allclose(uw.force[i], ref["force"], rtol=0, atol=1e-12)
        np.testing.assert_allclose(uw.moment[i], ref["moment"], rtol=0, atol=1e-12)


def _bad(inp: ModelInput, name: str, value) -> ModelInput:
    kw = {f.name: getattr(inp, f.name) for f in fields(inp)}
    kw[name] = value
    return ModelInput(**kw)


@pytest.mark.parametrize("name", ["joint_position", "joint_velocity", "joint_acceleration", "ground_height",
                                  "slope_longitudinal", "slope_lateral", "attitude", "angular_velocity",
                                  "angular_acceleration", "linear_acceleration"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_input_is_refused_by_name(name: str, bad: float) -> None:
    inp = static_input()
    arr = np.array(getattr(inp, name), dtype=float)
    arr[0, -1] = bad
    with pytest.raises(InputError, match=name):
        RoverModel(params()).evaluate(_bad(inp, name, arr))


def test_wrong_shapes_and_codes_are_refused() -> None:
    inp = static_input()
    with pytest.raises(InputError, match="joint_position"):
        RoverModel(params()).evaluate(_bad(inp, "joint_position", np.zeros((1, 11))))
    with pytest.raises(InputError, match="ground_height"):
        RoverModel(params()).evaluate(_bad(inp, "ground_height", np.zeros((2, 4))))
    with pytest.raises(InputError, match="contact_hint"):
        RoverModel(params()).evaluate(_bad(inp, "contact_hint", np.full((1, 4), 7)))
    with pytest.raises(InputError, match="one sample"):
        RoverModel(params()).step(static_input(n=2))
    with pytest.raises(ValueError, match="convention"):
        RoverModel(params(), "braking")


def test_degenerate_configurations_raise_a_contact_error() -> None:
    # the joint limits refuse these joint sets first; without limits the geometry check does,
    # naming the wheels physically
    free = replace(params(), joint_limits=continuous_joint_limits())
    # shoulders at 0 deg: every leg straight down, front and rear contacts of a side coincide
    with pytest.raises(ContactError, match="degenerate configuration: the LF and LR contact points coincide"):
        RoverModel(free).evaluate(static_input((0, 0, 0, 0)))
    # crossed legs: front contacts behind the rear ones
    with pytest.raises(ContactError, match="the LF contact is not ahead of the LR contact"):
        RoverModel(free).evaluate(static_input((-45, 45, 45, -45)))
    with pytest.raises(InputError, match=r"shoulder_rf at -0.7854 rad outside \[0.1571, 1.134\] rad"):
        RoverModel(params()).evaluate(static_input((-45, 45, 45, -45)))


def test_kinematic_attitude_refuses_impossible_terrain() -> None:
    inp = static_input()
    inp = _bad(inp, "attitude", None)
    inp = _bad(inp, "ground_height", np.array([[0.0, 0.0, 2.0, 0.0]]))   # LF 2 m above LR
    heights = r"ground heights RF, RR, LF, LR \[0.0000, 0.0000, 2.0000, 0.0000\] m"
    with pytest.raises(ValueError, match=r"no rest pose.*" + heights):
        RoverModel(params()).evaluate(inp)


def _doc() -> dict:
    return yaml.safe_load(Path(default_config_path()).read_text())


@pytest.mark.parametrize("path,value,match", [
    (("masses", "m3"), -1.0, "must not be negative"),
    (("gravity",), 0.0, "gravity"),
    (("dh", "a3"), -0.4, "a3"),
    (("dh", "alpha"), [0.0, 1.0], "alpha"),
    (("inertias",), [[[1, 0, 0], [0, -1, 0], [0, 0, 1]]] * 5, "positive semi-definite"),
    (("masses", "m0"), "four", "must be a number"),
])
def test_parameter_validation(path, value, match) -> None:
    doc = _doc()
    node = doc["rover"]
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    with pytest.raises(ParameterError, match=match):
        params_from_dict(doc)


def test_missing_key_and_zero_weight() -> None:
    doc = _doc()
    del doc["rover"]["masses"]["m4"]
    with pytest.raises(ParameterError, match="rover.masses.m4"):
        params_from_dict(doc)
    doc = _doc()
    doc["rover"]["masses"] = {f"m{i}": 0.0 for i in range(5)}
    with pytest.raises(ParameterError, match="zero weight"):
        params_from_dict(doc)
    p = load_params(gravity=9.81)
    assert p.gravity == 9.81 and abs(p.weight - 12 * 9.81) < 1e-12


def test_load_params_copies_and_rereads(tmp_path: Path) -> None:
    """load_params remembers a file's parse, but every call gets its own arrays and an edited
    file (or a bad one) counts at once."""
    path = tmp_path / "rover.yaml"
    doc = _doc()
    path.write_text(yaml.safe_dump(doc))
    a, b = load_params(path), load_params(path)
    assert a.masses is not b.masses and a.inertia is not b.inertia
    a.masses[0] = 99.0
    assert load_params(path).masses[0] == doc["rover"]["masses"]["m0"]
    doc["rover"]["masses"]["m0"] = 3.0
    path.write_text(yaml.safe_dump(doc))
    assert load_params(path).masses[0] == 3.0
    path.write_text("rover: [")
    with pytest.raises(ParameterError, match="not valid YAML"):
        load_params(path)
    with pytest.raises(ParameterError, match="not found"):
        load_params(tmp_path / "missing.yaml")


def test_default_parameters_match_the_thesis() -> None:
    p = params()
    assert p.total_mass == 12.0 and p.gravity == 3.63
    np.testing.assert_allclose(p.rc[3], [-0.2, 0.0, 0.0])
    # wheel: annulus, outer disc minus inner disc (Dynamics.m): I_zz = rho pi (a4^4 - r_in^4) / 2
    np.testing.assert_allclose(p.inertia[4, 2, 2], 98.999999 * np.pi * (0.05 ** 4 - 0.03 ** 4) / 2, rtol=1e-14)
    np.testing.assert_allclose(p.inertia[0], (4 / 3) * np.diag([0.09 + 0.04, 0.0004 + 0.04, 0.09 + 0.0004]))


def test_imu_quaternion_round_trip_and_refusals() -> None:
    rng = np.random.default_rng(3)
    att = rng.uniform(-1.2, 1.2, size=(100, 3))
    back = imu_attitude(attitude_to_quaternion_rep(att))
    np.testing.assert_allclose(back, att, atol=1e-12)
    # REP 103: a quaternion for pitch = -0.3 about y (nose up) gives thesis theta = -0.3
    q = np.array([0.0, np.sin(-0.15), 0.0, np.cos(-0.15)])
    np.testing.assert_allclose(fr.attitude_to_rep(imu_attitude(q[None]))[0], [0.0, -0.3, 0.0], atol=1e-12)
    for bad, match in ((np.zeros(4), "zero"), (np.array([0, 0, 0, 1.1]), "not unit"), (np.array([np.nan, 0, 0, 1]), "finite")):  # noqa: E501
        with pytest.raises(QuaternionError, match=match):
            quaternion_to_rotation_rep(bad)
    assert attitude_discrepancy(att, att).max() < 1e-7


def test_kinematic_attitude_matches_an_independent_plane_fit() -> None:
    # A rover standing on a plane (elevations from the plane under each contact) has the plane's
    # tilt: compare roll/pitch with an independent least-squares plane through the contacts.
    p = params()
    q = np.zeros((1, 4, 4))
    q[0, :, 2] = np.radians([-45, 45, 45, -45])
    for roll_true, pitch_true in ((0.1, -0.2), (-0.25, 0.15)):
        att_true = np.array([[0.0, roll_true, pitch_true]])
        f = leg_frames(p, q, np.full((1, 4), pitch_true * 0), att_true)
        h = f.contact[0, :, 0][None] + 3.0
        att = kinematic_attitude(p, q, h, np.zeros((1, 4)))
        # the rest pose puts all four contacts on the plane: its tilt exactly (the thesis's
        # decoupled eqs 2.34-2.56 were within 0.05 rad of it)
        assert abs(att[0, 2] - pitch_true) < 1e-12 and abs(att[0, 1] - roll_true) < 1e-12


def test_level_monitor_hysteresis_and_minimum_duration() -> None:
    mon = LevelMonitor(LevelConfig(warn=0.05, alarm=0.02, hysteresis=0.01, min_duration=1.0))
    seq = [
        (0.0, 0.10, False, OK),
        (0.1, 0.04, False, WARN),
        (0.2, 0.055, False, WARN),  # within hysteresis
        (0.3, 0.07, False, WARN),
        (1.2, 0.07, False, WARN),
        (1.31, 0.07, False, OK),  # held 1 s then OK
        (1.4, 0.01, False, ALARM),
        (1.5, 0.5, False, ALARM),
        (2.6, 0.5, False, OK),
        (2.7, 0.5, True, ALARM),
    ]
    for t, m, reached, want in seq:
        assert mon.update(t, m, reached) == want, (t, m)
    mon.reset()
    assert mon.level == UNKNOWN
    with pytest.raises(ValueError, match="alarm"):
        LevelMonitor(LevelConfig(warn=0.01, alarm=0.02))


@pytest.mark.parametrize("convention", ["physical", "thesis"])
def test_outputs_do_not_depend_on_the_heading(convention: str) -> None:
    # the same tilted, accelerating rover turned about the world vertical: identical loads
    from rover_stability.model.attitude import rotation_to_attitude
    from rover_stability.model.kinematics import attitude_rotation, rot_x

    base = static_input()
    rng = np.random.default_rng(11)
    att0 = np.array([[0.0, 0.12, -0.08]])  # thesis [psi, phi, theta]
    w = rng.normal(size=(1, 3)) * 0.3
    wd = rng.normal(size=(1, 3)) * 0.3
    a = rng.normal(size=(1, 3)) * 0.5
    ref = None
    for h in (0.0, 0.7, 2.5, -3.0, 6.0):
        Rh = rot_x(np.array([h]))  # about x_U, the world vertical
        att = rotation_to_attitude(Rh @ attitude_rotation(att0))
        def rot(v: np.ndarray, Rh: np.ndarray = Rh) -> np.ndarray:
            return fr.vec_to_rep(np.einsum("nab,nb->na", Rh, fr.vec_from_rep(v)))

        inp = _bad(
            _bad(
                _bad(_bad(base, "attitude", fr.attitude_to_rep(att)), "angular_velocity", rot(w)),
                "angular_acceleration",
                rot(wd),
            ),
            "linear_acceleration",
            rot(a),
        )
        out = RoverModel(params(), convention).evaluate(inp)
        if ref is None:
            ref = out
            continue
        for name in ("normal_force", "margin", "critical_moments", "universal_moment", "joint_torques"):
            np.testing.assert_allclose(getattr(out, name), getattr(ref, name), atol=1e-9, err_msg=f"{name} h={h}")
        np.testing.assert_allclose(out.attitude[:, :2], ref.attitude[:, :2], atol=1e-12)


def test_remove_heading_is_the_turn_about_gravity() -> None:
    """attitude.remove_heading (the one heading removal: the model, the IMU pipeline and the
    batch use it) against a hand construction: R = Rz(yaw) Rx(roll) Ry(pitch) is the tilted
    body Rx(roll) Ry(pitch) turned about the world vertical by yaw, so its heading is -yaw and
    the body in the heading frame is Rx(roll) Ry(pitch); vectorised over any leading axes."""
    from scipy.spatial.transform import Rotation

    from rover_stability.model.attitude import heading_rotation, remove_heading, rotate_about_vertical

    rng = np.random.default_rng(23)
    roll, pitch = rng.uniform(-1.4, 1.4, (2, 5, 7))
    yaw = rng.uniform(-np.pi, np.pi, (5, 7))
    tilt = Rotation.from_euler("XY", np.stack([roll, pitch], -1).reshape(-1, 2)).as_matrix().reshape(5, 7, 3, 3)
    turn = Rotation.from_euler("Z", yaw.reshape(-1, 1)).as_matrix().reshape(5, 7, 3, 3)
    R = turn @ tilt
    psi, Rh = remove_heading(R)
    assert psi.shape == (5, 7) and Rh.shape == (5, 7, 3, 3)
    np.testing.assert_allclose(np.angle(np.exp(1j * (psi + yaw))), 0.0, atol=1e-14)
    np.testing.assert_allclose(Rh, tilt, atol=1e-14)
    np.testing.assert_allclose(Rh, heading_rotation(psi) @ R, atol=1e-15)
    v = rng.normal(size=(5, 7, 3))
    np.testing.assert_allclose(rotate_about_vertical(v, psi), (heading_rotation(psi) @ v[..., None])[..., 0],
                               atol=1e-14)
    one_psi, one = remove_heading(R[2, 3])
    assert one_psi == psi[2, 3] and np.array_equal(one, Rh[2, 3])       # the same bits one by one


def test_kinematic_yaw_from_wheel_odometry_changes_no_load() -> None:
    # turning on the spot: all wheel angles at 6 rad give a kinematic yaw but the same loads
    inp = _bad(static_input(), "attitude", None)
    ref = RoverModel(params()).evaluate(inp)
    q = np.array(inp.joint_position)
    q[0, 8:12] = 6.0
    out = RoverModel(params()).evaluate(_bad(inp, "joint_position", q))
    assert abs(out.attitude[0, 2]) > 0.1
    np.testing.assert_allclose(out.normal_force, ref.normal_force, atol=1e-9)
    np.testing.assert_allclose(out.margin, ref.margin, atol=1e-9)


def test_min_edge_ties_take_the_first_edge() -> None:
    out = RoverModel(params()).evaluate(static_input())
    assert out.margin[0, 2] == pytest.approx(out.margin[0, 3], abs=1e-12)
    assert out.min_edge[0] == 2
