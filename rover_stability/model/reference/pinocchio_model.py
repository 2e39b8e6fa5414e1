"""An independent Pinocchio model of the rover, for cross-checking dynamics.py (tests, benchmarks).

Pinocchio (PyPI ``pin``) is a test/benchmark dependency only: it is imported lazily, inside the
functions, never at module import.

The model is built in the thesis's frames (x_U up, y_U forward, z_U = the thesis's "right"),
with Pinocchio's world frame = U and gravity (-g, 0, 0):

    universe
    └── platform (free flyer; its frame is O_0R; pose (A_U_OR, 0))
        ├── diff_R (θ1 about z of O_0R)  → conj_R (θ2) ─┬─ shoulder_RF (θ3) → wheel_RF (θ4 spin)
        │                                               └─ shoulder_RR (θ3) → wheel_RR (θ4 spin)
        └── diff_L (θ1 about z of O_0L = O_0R·diag(1,-1,-1)) → conj_L → {LF, LR} likewise

(thesis leg order/labels: 0 RF, 1 RR on the +z_U side, 2 LF, 3 LR; see frames.py.)

Placements. DH frame j of a leg is A_1 ... A_j with A_j = rotz(θ_j + offset_j) transz(d_j)
transx(a_j) rotx(α_j). Pinocchio's joint j frame is DH frame j-1 · rotz(offset_j) · rotz(q_j),
so joint j is placed at T_{j-1} · rotz(offset_j) in its parent joint's frame, with
T_j = transz(d_j) transx(a_j) rotx(α_j) (T_0 = the side's base rotation in O_0R), and link j's
body (mass, centre of mass params.rc[j] and inertia params.inertia[j], both given in DH frame j)
is appended to joint j at T_j. Pinocchio's kinematics then reproduce kinematics.leg_frames's
frames 0..3 exactly (the tests check it).

The wheel is special: leg_frames turns frame 4 by the "manipulated" geometric angle
θ4m = -θ1 - θ3 + sign (β_zs - pitch) (Kinematic.m), which only locates the contact point
(a4 from the wheel centre along the inward surface normal); it is not the wheel's spin.
Pinocchio's wheel joint value is the spin angle θ4; the wheel body's inertia must therefore
be invariant under a rotation about z3 (centre of mass on the axis, inertia axisymmetric about
it), which the thesis's wheel is; `build_model` refuses parameters where it is not. The
ground force on the wheel enters as an external force on the wheel body acting at the contact
point, so the contact point is not a point fixed in the wheel body.

State conventions. Pinocchio's free-flyer velocity/acceleration are in the base (local) frame
and rnea uses spatial accelerations. Our model uses absolute (classical) accelerations with
the platform origin's velocity zero; with the base linear velocity 0, the spatial and classical
accelerations of the base origin coincide. ω, ω̇ and a0 (given in U) are rotated into the
local frame with A_U_OR.

Outputs. `pin.rnea` returns, for each revolute joint, the torque its actuator exerts on its
child subtree about the joint axis (d'Alembert, the physical convention k = -1 of dynamics.py);
for the free flyer, the spatial force (linear, angular) the "joint" must exert on the platform,
in the platform frame about its origin. `rover_rnea` converts the latter to U (force, and the
moment about the platform origin = the origin of U). By the whole rover's Newton-Euler balance
the universal wrench of dynamics.universal_wrench (k = -1) is minus this base wrench.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from rover_stability.model.frames import THESIS_LEG_SIGN
from rover_stability.model.kinematics import R_OR_OL, attitude_rotation
from rover_stability.model.rover_parameters import RoverParams

#: Sides: (name, front thesis leg, rear thesis leg).
SIDES: tuple[tuple[str, int, int], ...] = (("R", 0, 1), ("L", 2, 3))
#: Thesis leg labels, in thesis order.
LEG_NAMES: tuple[str, str, str, str] = ("RF", "RR", "LF", "LR")


def import_pinocchio() -> Any:
    """Import Pinocchio (PyPI package ``pin``) or raise an ImportError saying what to install."""
    try:
        import pinocchio
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "rover_stability.model.reference.pinocchio_model needs Pinocchio (PyPI package 'pin', pinned in "
            "requirements/test.in), a test/benchmark dependency only: "
            "pip install pin==4.1.0  (or `make setup`)"
        ) from exc
    return pinocchio


@dataclass(frozen=True)
class RoverPinModel:
    """A Pinocchio model of the rover and the index maps into it.

    model: pinocchio.Model; params: the RoverParams it was built from.
    joint_ids: {name: joint id}, names "platform", "diff_R", "conj_R", "shoulder_RF", "wheel_RF", ...
    idx_q, idx_v: (4, 4) per thesis leg [θ1, θ2, θ3, θ4] the index of that joint's entry in
      q and in v (shared differential/conjunctional joints repeat for front and rear legs).
    wheel_joint: (4,) joint id of each thesis leg's wheel.
    dh_frame: (4, 5) frame id (pin model frame) of DH frame j of each thesis leg (j = 0..4; frame 4
      is attached to the wheel joint at the spin angle, so it is NOT leg_frames's frame 4).
    """

    model: Any
    params: RoverParams
    joint_ids: dict[str, int]
    idx_q: np.ndarray
    idx_v: np.ndarray
    wheel_joint: np.ndarray
    dh_frame: np.ndarray


def _rotz(t: float) -> np.ndarray:
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rotx(t: float) -> np.ndarray:
    c, s = np.cos(t), np.sin(t)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _dh_tail(params: RoverParams, j: int) -> tuple[np.ndarray, np.ndarray]:
    """T_j = transz(d_j) transx(a_j) rotx(α_j) for joint index j (0-based: joints 1..4)."""
    return _rotx(float(params.alpha[j])), np.array([float(params.a[j]), 0.0, float(params.d[j])])


def wheel_inertia_is_spin_invariant(params: RoverParams, tol: float = 1e-12) -> bool:
    """True if the wheel body's mass distribution, seen from the wheel-joint frame (DH frame 3
    turned about z3), does not depend on the turn angle: centre of mass on z3 and the inertia
    about it axisymmetric about z3. Then the wheel's spin angle and the geometric θ4m of
    leg_frames give the same wheel inertia (the thesis's wheel: COM at the wheel centre,
    diag(1/4, 1/4, 1/2) m r^2)."""
    Ra, p = _dh_tail(params, 3)
    c = p + Ra @ params.rc[4]
    inertia = Ra @ params.inertia[4] @ Ra.T
    if params.masses[4] == 0.0:
        return True
    scale = max(1.0, float(np.abs(inertia).max()))
    return bool(abs(c[0]) <= tol and abs(c[1]) <= tol
                and abs(inertia[0, 2]) <= tol * scale and abs(inertia[1, 2]) <= tol * scale
                and abs(inertia[0, 1]) <= tol * scale and abs(inertia[0, 0] - inertia[1, 1]) <= tol * scale)


def build_model(params: RoverParams) -> RoverPinModel:
    """Build the floating-base Pinocchio model of the rover from RoverParams (see the module doc)."""
    pin = import_pinocchio()
    if not wheel_inertia_is_spin_invariant(params):
        raise ValueError(
            "pinocchio_model: the wheel's centre of mass is off its axis or its inertia is not "
            "axisymmetric about z3; then dynamics.py's wheel inertia depends on the geometric "
            "angle θ4m, not on the spin, and this model (wheel joint = spin) is not equivalent")
    model = pin.Model()
    model.name = f"rover_{params.name}"
    model.gravity = pin.Motion(np.array([-params.gravity, 0.0, 0.0]), np.zeros(3))

    def inertia(j: int) -> Any:
        return pin.Inertia(float(params.masses[j]), np.asarray(params.rc[j], float),
                           np.asarray(params.inertia[j], float))

    ids: dict[str, int] = {}
    ids["platform"] = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "platform")
    model.appendBodyToJoint(ids["platform"], inertia(0), pin.SE3.Identity())
    dh_frame = np.zeros((4, 5), dtype=int)
    plat_frame = model.addFrame(pin.Frame("dh0_R", ids["platform"], pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    plat_frame_l = model.addFrame(pin.Frame("dh0_L", ids["platform"], pin.SE3(R_OR_OL.copy(), np.zeros(3)),
                                            pin.FrameType.OP_FRAME))

    def add_link(parent: int, j: int, parent_tail: Any, name: str) -> int:
        """Joint j (0-based) placed at parent_tail·rotz(offset_j) in `parent`, its link's body at T_j."""
        offset = pin.SE3(_rotz(float(params.theta_offset[j])), np.zeros(3))
        jid = model.addJoint(parent, pin.JointModelRZ(), parent_tail * offset, name)
        Ra, p = _dh_tail(params, j)
        tail = pin.SE3(Ra, p)
        model.appendBodyToJoint(jid, inertia(j + 1), tail)
        ids[name] = jid
        return jid

    for side, front, rear in SIDES:
        base = pin.SE3.Identity() if side == "R" else pin.SE3(R_OR_OL.copy(), np.zeros(3))
        d_id = add_link(ids["platform"], 0, base, f"diff_{side}")
        c_id = add_link(d_id, 1, pin.SE3(*_dh_tail(params, 0)), f"conj_{side}")
        for leg in (front, rear):
            s_id = add_link(c_id, 2, pin.SE3(*_dh_tail(params, 1)), f"shoulder_{LEG_NAMES[leg]}")
            add_link(s_id, 3, pin.SE3(*_dh_tail(params, 2)), f"wheel_{LEG_NAMES[leg]}")
            dh_frame[leg, 0] = plat_frame if side == "R" else plat_frame_l
    for leg in range(4):
        side = "R" if leg < 2 else "L"
        chain = [ids[f"diff_{side}"], ids[f"conj_{side}"], ids[f"shoulder_{LEG_NAMES[leg]}"],
                 ids[f"wheel_{LEG_NAMES[leg]}"]]
        for j, jid in enumerate(chain):
            name = f"dh{j + 1}_{LEG_NAMES[leg]}"
            if model.existFrame(name):
                dh_frame[leg, j + 1] = model.getFrameId(name)
                continue
            dh_frame[leg, j + 1] = model.addFrame(
                pin.Frame(name, jid, pin.SE3(*_dh_tail(params, j)), pin.FrameType.OP_FRAME))

    idx_q = np.zeros((4, 4), dtype=int)
    idx_v = np.zeros((4, 4), dtype=int)
    wheel_joint = np.zeros(4, dtype=int)
    for leg in range(4):
        side = "R" if leg < 2 else "L"
        names = (f"diff_{side}", f"conj_{side}", f"shoulder_{LEG_NAMES[leg]}", f"wheel_{LEG_NAMES[leg]}")
        for k, nm in enumerate(names):
            jm = model.joints[ids[nm]]
            idx_q[leg, k] = jm.idx_q
            idx_v[leg, k] = jm.idx_v
        wheel_joint[leg] = ids[f"wheel_{LEG_NAMES[leg]}"]
    return RoverPinModel(model=model, params=params, joint_ids=ids, idx_q=idx_q, idx_v=idx_v,
                         wheel_joint=wheel_joint, dh_frame=dh_frame)


def _shared_check(x: np.ndarray, what: str) -> None:
    for _, front, rear in SIDES:
        if not np.abs(x[front, :2] - x[rear, :2]).max() <= 1e-12:       # np.allclose's test, 20x faster
            raise ValueError(f"{what}: the front and rear legs of a side share the differential and "
                             f"conjunctional joints; legs {front} and {rear} differ: "
                             f"{x[front, :2]} vs {x[rear, :2]}")


@dataclass(frozen=True)
class PinState:
    """Pinocchio inputs for one rover state: q (nq,), v (nv,), a (nv,), fext (list of pin.Force,
    one per joint, in each joint's local frame), and A_U_OR (3, 3), contact points in U (4, 3)."""

    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    fext: Any
    A_U_OR: np.ndarray
    contact: np.ndarray


def pin_state(rpm: RoverPinModel, data: Any, attitude: np.ndarray, omega0: np.ndarray,
              omega0_dot: np.ndarray, a0: np.ndarray, q_legs: np.ndarray, qd_legs: np.ndarray,
              qdd_legs: np.ndarray, slope_zs: np.ndarray, f_contact: np.ndarray) -> PinState:
    """Pinocchio q, v, a and fext for one rover state (runs pin.forwardKinematics on `data`).

    attitude (3,) thesis [psi, phi, theta]; omega0, omega0_dot, a0 (3,) in U (a0 without
    gravity; the platform origin's velocity is taken as zero); q_legs, qd_legs, qdd_legs (4, 4)
    per thesis leg [θ1, θ2, θ3, θ4 spin]; slope_zs (4,) β_zs; f_contact (4, 3) ground force on
    each wheel in U, acting at the contact point (frame 4 origin of kinematics.leg_frames).
    """
    pin = import_pinocchio()
    model, params = rpm.model, rpm.params
    q_legs = np.asarray(q_legs, float)
    qd_legs = np.asarray(qd_legs, float)
    qdd_legs = np.asarray(qdd_legs, float)
    for x, nm in ((q_legs, "q_legs"), (qd_legs, "qd_legs"), (qdd_legs, "qdd_legs")):
        _shared_check(x, nm)
    A = attitude_rotation(np.asarray(attitude, float))
    q = np.zeros(model.nq)
    v = np.zeros(model.nv)
    a = np.zeros(model.nv)
    q[:7] = pin.SE3ToXYZQUAT(pin.SE3(A, np.zeros(3)))
    v[3:6] = A.T @ np.asarray(omega0, float)          # linear part stays 0
    a[0:3] = A.T @ np.asarray(a0, float)
    a[3:6] = A.T @ np.asarray(omega0_dot, float)
    q[rpm.idx_q] = q_legs
    v[rpm.idx_v] = qd_legs
    a[rpm.idx_v] = qdd_legs
    pin.forwardKinematics(model, data, q)
    # contact points: a4 from the wheel centre o3 along x of frame 3·rotz(θ4m) (plus d4 along z3)
    pitch = float(np.asarray(attitude, float)[2])
    theta4m = -q_legs[:, 0] - q_legs[:, 2] + THESIS_LEG_SIGN * (np.asarray(slope_zs, float) - pitch)
    contact = np.zeros((4, 3))
    fext = [pin.Force.Zero() for _ in range(model.njoints)]
    f_contact = np.asarray(f_contact, float)
    for leg in range(4):
        oMw = data.oMi[int(rpm.wheel_joint[leg])]            # frame 3 · rotz(θ4 spin)
        R3 = oMw.rotation @ _rotz(-float(q_legs[leg, 3]))
        c, s = np.cos(theta4m[leg]), np.sin(theta4m[leg])
        p = oMw.translation + R3 @ np.array([params.a[3] * c, params.a[3] * s, params.d[3]])
        contact[leg] = p
        f_world = pin.Force(f_contact[leg], np.cross(p, f_contact[leg]))   # about the U origin
        fext[int(rpm.wheel_joint[leg])] = oMw.actInv(f_world)
    return PinState(q=q, v=v, a=a, fext=pin.StdVec_Force(fext) if hasattr(pin, "StdVec_Force") else fext,
                    A_U_OR=A, contact=contact)


@dataclass(frozen=True)
class PinResult:
    """Pinocchio's inverse dynamics for one rover state.

    Q: (4, 4) joint torques per thesis leg [differential, conjunctional, shoulder, wheel] (N·m),
      shared joints repeated for the front and rear legs of a side (like dynamics.joint_torques).
    base_force, base_moment: (3,) the wrench the free flyer must exert on the platform, in U,
      the moment about the platform origin (N, N·m).
    tau: (nv,) pin.rnea's raw output; contact: (4, 3) contact points used (U, m).
    """

    Q: np.ndarray
    base_force: np.ndarray
    base_moment: np.ndarray
    tau: np.ndarray
    contact: np.ndarray


def rover_rnea(rpm: RoverPinModel, attitude: np.ndarray, omega0: np.ndarray, omega0_dot: np.ndarray,
               a0: np.ndarray, q_legs: np.ndarray, qd_legs: np.ndarray, qdd_legs: np.ndarray,
               slope_zs: np.ndarray, f_contact: np.ndarray, data: Any | None = None) -> PinResult:
    """Joint torques and base wrench of one rover state by `pin.rnea` with external forces
    (arguments as in `pin_state`)."""
    pin = import_pinocchio()
    if data is None:
        data = rpm.model.createData()
    st = pin_state(rpm, data, attitude, omega0, omega0_dot, a0, q_legs, qd_legs, qdd_legs,
                   slope_zs, f_contact)
    tau = np.array(pin.rnea(rpm.model, data, st.q, st.v, st.a, st.fext))
    A = st.A_U_OR
    return PinResult(Q=tau[rpm.idx_v], base_force=A @ tau[0:3], base_moment=A @ tau[3:6],
                     tau=tau, contact=st.contact)


def benchmark_inputs(params: RoverParams, seed: int = 0) -> tuple[Any, Any, np.ndarray, np.ndarray, np.ndarray, Any]:
    """(model, data, q, v, a, fext) of a random but valid rover state, ready for
    ``pin.rnea(model, data, q, v, a, fext)`` (e.g. to time the "compiled floor")."""
    rpm = build_model(params)
    data = rpm.model.createData()
    rng = np.random.default_rng(seed)
    q_legs = rng.uniform(-0.5, 0.5, (4, 4))
    qd_legs = rng.normal(0.0, 1.0, (4, 4))
    qdd_legs = rng.normal(0.0, 1.0, (4, 4))
    for x in (q_legs, qd_legs, qdd_legs):
        x[1, :2] = x[0, :2]
        x[3, :2] = x[2, :2]
    st = pin_state(rpm, data, rng.uniform(-0.3, 0.3, 3), rng.normal(0, 0.5, 3), rng.normal(0, 0.5, 3),
                   rng.normal(0, 1.0, 3), q_legs, qd_legs, qdd_legs, rng.uniform(-0.3, 0.3, 4),
                   rng.normal(0, 10.0, (4, 3)))
    return rpm.model, data, st.q, st.v, st.a, st.fext
