"""`rover-stability urdf`: the rover's URDF round trip through standard tools.

Pinocchio builds its own model from the URDF text (its urdfdom parser, a free-flyer root at
base_link) and its rnea must give the model's 12 joint torques and the base wrench
(= - the universal wrench, test_pinocchio.py derives the sign) to 1e-9 on random,
non-symmetric states; yourdfpy (a second, independent URDF library) must parse the file and
agree on joints, types, limits and total mass. The CLI writes the same text.
"""
from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from bag_helpers import cli_in_process
from model_helpers import random_states

from rover_stability.model import dynamics as dyn
from rover_stability.model import kinematics as kin
from rover_stability.model.frames import JOINTS, thesis_legs_to_joints
from rover_stability.model.rover_parameters import load_params
from rover_stability.tools import urdf as rurdf

TOL = 1e-9
#: v_rep = P v_thesis (x = y_U, y = z_U, z = x_U), written out here, not taken from the code.
P = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])


@pytest.fixture(scope="module")
def params():
    return load_params()


@pytest.fixture(scope="module")
def urdf_text(params):
    return rurdf.rover_urdf(params)


@pytest.fixture(scope="module")
def pin_model(urdf_text, params):
    model = pin.buildModelFromXML(urdf_text, pin.JointModelFreeFlyer())
    model.gravity = pin.Motion(np.array([0.0, 0.0, -params.gravity]), np.zeros(3))
    return model


def _set_joint(model, vec_q, vec_v, vec_a, name, q, v, a):
    jm = model.joints[model.getJointId(name)]
    if jm.nq == 2:                          # continuous joint: (cos, sin)
        vec_q[jm.idx_q:jm.idx_q + 2] = (math.cos(q), math.sin(q))
    else:
        vec_q[jm.idx_q] = q
    vec_v[jm.idx_v] = v
    vec_a[jm.idx_v] = a


def urdf_rnea(model, data, s, i, contact_u):
    """Joint torques (12, JOINTS order) and base wrench (in U, about the platform centre) of
    state i by pin.rnea on the URDF model. World frame = REP 103 axes of U (p_W = P p_U)."""
    A = kin.attitude_rotation(s["attitude"][i])           # O_0R -> U
    R_wb = P @ A @ P.T                                    # base_link (REP axes of O_0R) -> world
    q = pin.neutral(model)
    v = np.zeros(model.nv)
    a = np.zeros(model.nv)
    q[:7] = pin.SE3ToXYZQUAT(pin.SE3(R_wb, np.zeros(3)))
    v[3:6] = R_wb.T @ (P @ s["omega0"][i])
    a[0:3] = R_wb.T @ (P @ s["a0"][i])
    a[3:6] = R_wb.T @ (P @ s["omega0_dot"][i])
    q12, v12, a12 = (thesis_legs_to_joints(s[k][i]) for k in ("q", "qd", "qdd"))
    for k, name in enumerate(JOINTS):
        _set_joint(model, q, v, a, name, q12[k], v12[k], a12[k])
    pin.forwardKinematics(model, data, q)
    fext = [pin.Force.Zero() for _ in range(model.njoints)]
    for leg, wheel in enumerate(("wheel_lf", "wheel_lr", "wheel_rf", "wheel_rr")):   # thesis order
        jid = model.getJointId(wheel)
        f_w = P @ s["f_contact"][i, leg]
        p_w = P @ contact_u[leg]
        fext[jid] = data.oMi[jid].actInv(pin.Force(f_w, np.cross(p_w, f_w)))
    tau = np.array(pin.rnea(model, data, q, v, a, pin.StdVec_Force(fext)))
    torques = np.array([tau[model.joints[model.getJointId(nm)].idx_v] for nm in JOINTS])
    return torques, P.T @ (R_wb @ tau[0:3]), P.T @ (R_wb @ tau[3:6])


def test_pinocchio_from_urdf_matches_the_model(params, pin_model):
    """The model's 12 joint torques and the base wrench from Pinocchio built from the URDF,
    on 200 random non-symmetric states, to 1e-9."""
    n = 200
    s = random_states(n, seed=1313)
    frames = kin.leg_frames(params, s["q"], s["slope"], s["attitude"])
    motion = dyn.forward_recursion(frames, s["qd"], s["qdd"], s["omega0"], s["omega0_dot"], s["a0"])
    loads = dyn.link_loads(params, frames, motion, "physical")
    Q = thesis_legs_to_joints(dyn.joint_torques(frames, loads, s["f_contact"]))
    W = dyn.universal_wrench(loads, frames.contact, s["f_contact"])
    data = pin_model.createData()
    eq = ef = em = scale = 0.0
    for i in range(n):
        torques, force, moment = urdf_rnea(pin_model, data, s, i, frames.contact[i])
        eq = max(eq, np.abs(torques - Q[i]).max())
        ef = max(ef, np.abs(force + W.force[i]).max())
        em = max(em, np.abs(moment + W.moment[i]).max())
        scale = max(scale, np.abs(torques).max())
    print(f"\nURDF -> Pinocchio, {n} states: max |dQ| {eq:.1e} N*m, |dF| {ef:.1e} N, |dM| {em:.1e} N*m "
          f"(torques up to {scale:.1f} N*m)")
    assert scale > 10.0
    assert eq < TOL and ef < TOL and em < TOL


def test_urdf_structure_through_pinocchio(params, pin_model):
    assert pin_model.nv == 6 + 12
    assert sum(y.mass for y in pin_model.inertias) == pytest.approx(params.total_mass, abs=1e-12)
    for name in JOINTS:
        assert pin_model.existJointName(name), name
        jm = pin_model.joints[pin_model.getJointId(name)]
        assert jm.nq == (2 if name.startswith("wheel_") else 1), name


def test_urdf_parses_with_yourdfpy(urdf_text, params):
    import yourdfpy  # here, not at collection: it imports trimesh (~1 s in every xdist worker)

    robot = yourdfpy.URDF.load(_as_file(urdf_text), build_scene_graph=True, load_meshes=False)
    assert robot.validate()
    assert robot.base_link == "base_link"
    assert set(robot.joint_names) == set(JOINTS) and len(robot.joint_names) == 12
    limits = rurdf.joint_limits(params)
    for name in JOINTS:
        j = robot.joint_map[name]
        assert np.allclose(j.axis, [0.0, 0.0, 1.0])
        if name.startswith("wheel_"):
            assert j.type == "continuous"
        else:
            assert j.type == "revolute"
            assert (j.limit.lower, j.limit.upper) == limits[name]
    total = sum(link.inertial.mass for link in robot.robot.links if link.inertial is not None)
    assert total == pytest.approx(params.total_mass, abs=1e-12)
    # Conf_0 at rest: the four wheel centres lie a3 sin 45 deg fore/aft of the shoulders and
    # d1 to each side, a3 cos 45 deg below (hand computation, REP axes).
    conf0 = {"shoulder_lf": -math.pi / 4, "shoulder_lr": math.pi / 4,
             "shoulder_rf": math.pi / 4, "shoulder_rr": -math.pi / 4}
    robot_sg = robot
    robot_sg.update_cfg({n: conf0.get(n, 0.0) for n in robot_sg.actuated_joint_names})
    h = 0.4 / math.sqrt(2.0)
    expect = {"wheel_lf_link": (h, 0.2, -h), "wheel_lr_link": (-h, 0.2, -h),
              "wheel_rf_link": (h, -0.2, -h), "wheel_rr_link": (-h, -0.2, -h)}
    for link, xyz in expect.items():
        T = robot_sg.get_transform(link, "base_link")
        np.testing.assert_allclose(T[:3, 3], xyz, atol=1e-12, err_msg=link)


def _as_file(text: str):
    import io
    return io.StringIO(text)


def test_limits_switch_to_rover_params(params):
    """When RoverParams carries joint_limits (issue 12), the URDF takes them."""
    class WithLimits:
        def __init__(self, base):
            self._base = base
            self.joint_limits = {n: (-0.25, 0.5) for n in JOINTS if not n.startswith("wheel_")}

        def __getattr__(self, name):
            return getattr(self._base, name)

    lim = rurdf.joint_limits(WithLimits(params))
    assert lim["shoulder_rf"] == (-0.25, 0.5) and lim["wheel_rf"] is None
    lim = rurdf.joint_limits(params)                 # config/rover.yaml's limits (issue 12)
    for k, name in enumerate(JOINTS):
        row = params.joint_limits[k]
        assert lim[name] == (None if not np.all(np.isfinite(row)) else (float(row[0]), float(row[1]))), name


def test_rpy_round_trip():
    rng = np.random.default_rng(3)
    for _ in range(200):
        rpy = rng.uniform(-math.pi, math.pi, 3) * np.array([1.0, 0.5, 1.0])
        R = rurdf.matrix_from_rpy(*rpy)
        np.testing.assert_allclose(rurdf.matrix_from_rpy(*rurdf.rpy_from_matrix(R)), R, atol=1e-14)
    for R in (P, P.T, np.diag([1.0, -1.0, -1.0]) @ P, rurdf.rotx(math.pi / 2) @ rurdf.rotz(math.pi)):
        np.testing.assert_allclose(rurdf.matrix_from_rpy(*rurdf.rpy_from_matrix(R)), R, atol=1e-14)


def test_cli_writes_the_urdf(tmp_path, urdf_text):
    out = tmp_path / "rover.urdf"
    r = cli_in_process(["urdf", "--out", out])
    assert r.returncode == 0, r.stderr
    assert out.read_text() == urdf_text
    r = cli_in_process(["urdf", "--rover-config", tmp_path / "missing.yaml"])
    assert r.returncode == 1 and "not found" in r.stderr
