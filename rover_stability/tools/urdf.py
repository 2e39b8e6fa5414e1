"""The rover as a URDF, generated from the same RoverParams the model runs on.

For robot_state_publisher, RViz2, Foxglove and any URDF tool (Pinocchio, yourdfpy, KDL): a real
stack describes its robot with a URDF, and this one is the model's own, so the picture and the
physics cannot drift apart. ``rover-stability urdf`` writes it (rover_stability/cli/commands/urdf.py).

Tree (REP 103, physical labels; the thesis's R legs are the physical left ones, frames.py)::

    base_link                       platform centre, x forward, y left, z up (REP 103)
    ├── differential_l (θ1)  → differential_l_link
    │   └── conjunctional_l (θ2) → conjunctional_l_link
    │       ├── shoulder_lf (θ3) → shoulder_lf_link ── wheel_lf (θ4, continuous) → wheel_lf_link
    │       └── shoulder_lr (θ3) → shoulder_lr_link ── wheel_lr (θ4, continuous) → wheel_lr_link
    └── differential_r (θ1)  → ... likewise for rf, rr

Joint names and value signs are the product's (frames.JOINTS, each leg's DH signs, like
/joint_states), so a /joint_states message drives this URDF as it drives the model.

Placement (the DH chain of kinematics.py / reference/pinocchio_model.py, in REP axes): joint j of
a leg is placed at T_{j-1} · rotz(offset_j) in its parent link's frame, with
T_j = transz(d_j) transx(a_j) rotx(α_j) and, for the differential joint, T_0 = P · B_side where
P maps the thesis's axes to REP 103 (x = y_U, y = z_U, z = x_U) and B_side is the identity
(thesis R side, physical left) or diag(1, -1, -1) (thesis L side, physical right). The joint axis
is z (the DH z axis). Link j's inertial frame is T_j · transl(rc_j) with the inertia as
RoverParams gives it (about the centre of mass, in DH frame j). The wheel joint's value is the
spin angle θ4; the model's wheel is axisymmetric about z3 (pinocchio_model.py checks it), so
its spin does not change the dynamics.

Joint limits: `joint_limits` (the one place to switch them) takes ``params.joint_limits`` when
RoverParams carries them (issue 12 adds them to config/rover.yaml), else DEFAULT_JOINT_LIMITS.
Effort and velocity limits are not rover parameters: URDF requires them for a revolute joint,
so URDF_EFFORT_LIMIT and URDF_VELOCITY_LIMIT are generous placeholders, documented as such.

Visuals and collisions are simple: the platform as a box (2 half_length x 2 d1 x
2 half_thickness), rods along the differential and shoulder links, the wheels as cylinders
of radius a4 and width WHEEL_WIDTH.
"""
from __future__ import annotations

import math
from typing import Any
from xml.sax.saxutils import quoteattr

import numpy as np

from rover_stability.model.frames import JOINTS
from rover_stability.model.kinematics import R_OR_OL
from rover_stability.model.rover_parameters import RoverParams

#: Thesis axes -> REP 103 axes: v_rep = P_REP_THESIS @ v_thesis (x = y_U, y = z_U, z = x_U).
P_REP_THESIS: np.ndarray = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])

#: Joint limits (rad) when RoverParams has none yet: (lower, upper) per joint, None = continuous.
#: They keep the contact geometry of the model valid (issue 12's rule: the wheel below the
#: platform, its axis lateral): the differential and conjunctional joints within ±0.6 rad
#: (the range of the random-state tests, the chain stays a side frame), the shoulders within
#: ±(π/2 - 0.1) (θ3 = ±π/2 puts the wheel level with the platform; Conf_0 is ±π/4).
DEFAULT_JOINT_LIMITS: dict[str, tuple[float, float] | None] = {
    **{f"differential_{s}": (-0.6, 0.6) for s in ("r", "l")},
    **{f"conjunctional_{s}": (-0.6, 0.6) for s in ("r", "l")},
    **{f"shoulder_{w}": (-(math.pi / 2 - 0.1), math.pi / 2 - 0.1) for w in ("rf", "rr", "lf", "lr")},
    **{f"wheel_{w}": None for w in ("rf", "rr", "lf", "lr")},
}
#: URDF <limit effort velocity>: required by the format, not rover parameters (N*m, rad/s).
URDF_EFFORT_LIMIT = 1000.0
URDF_VELOCITY_LIMIT = 100.0
#: Visual/collision width of a wheel (m): not a model parameter (the model's wheel is a disc).
WHEEL_WIDTH = 0.04
#: Visual radius of the link rods (m).
ROD_RADIUS = 0.01

#: (physical side, thesis side index into B_side, (front leg, rear leg) physical wheel names).
_SIDES: tuple[tuple[str, int, tuple[str, str]], ...] = (("l", 0, ("lf", "lr")), ("r", 1, ("rf", "rr")))


def joint_limits(params: RoverParams) -> dict[str, tuple[float, float] | None]:
    """Per joint name (frames.JOINTS): (lower, upper) in rad, or None for a continuous joint.

    The one place the URDF's limits come from: ``params.joint_limits`` if RoverParams has it
    (a mapping name -> (lower, upper) or None), else DEFAULT_JOINT_LIMITS. Wheels are always
    continuous."""
    given: Any = getattr(params, "joint_limits", None)
    if isinstance(given, np.ndarray):          # RoverParams.joint_limits: (12, 2), +-inf = continuous
        given = {name: (None if not np.all(np.isfinite(given[k])) else (float(given[k, 0]), float(given[k, 1])))
                 for k, name in enumerate(JOINTS)}
    out: dict[str, tuple[float, float] | None] = {}
    for name in JOINTS:
        if name.startswith("wheel_"):
            out[name] = None
            continue
        value = given.get(name) if given is not None else DEFAULT_JOINT_LIMITS[name]
        if value is None:
            out[name] = None
            continue
        lo, hi = (float(v) for v in value)
        if not lo < hi:
            raise ValueError(f"joint limits of {name}: lower {lo} not below upper {hi}")
        out[name] = (lo, hi)
    return out


def rotz(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotx(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rpy_from_matrix(R: np.ndarray) -> tuple[float, float, float]:
    """URDF roll, pitch, yaw of a rotation matrix, R = Rz(yaw) Ry(pitch) Rx(roll); exact to
    rounding, including pitch = ±π/2 (then roll carries the whole turn about the common axis)."""
    R = np.asarray(R, dtype=float)
    pitch = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
    if math.hypot(R[0, 0], R[1, 0]) > 1e-9:
        roll = math.atan2(R[2, 1], R[2, 2])
        yaw = math.atan2(R[1, 0], R[0, 0])
    else:                                   # gimbal lock: yaw = 0
        yaw = 0.0
        roll = math.atan2(-R[1, 2], R[1, 1])
    return roll, pitch, yaw


def matrix_from_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) (URDF joint origin, REP 103)."""
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                              math.cos(yaw), math.sin(yaw))
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def _f(x: float) -> str:
    """A float written so that it reads back bit for bit (repr), -0.0 as 0."""
    x = float(x)
    return "0" if x == 0.0 else repr(x)


def _origin(R: np.ndarray, p: np.ndarray) -> str:
    rpy = rpy_from_matrix(R)
    if np.abs(matrix_from_rpy(*rpy) - R).max() > 1e-12:      # pragma: no cover - a bug guard
        raise AssertionError("rpy_from_matrix does not reproduce the rotation")
    return (f'<origin xyz="{_f(p[0])} {_f(p[1])} {_f(p[2])}" '
            f'rpy="{_f(rpy[0])} {_f(rpy[1])} {_f(rpy[2])}"/>')


def _inertial(mass: float, R: np.ndarray, c: np.ndarray, inertia: np.ndarray) -> str:
    i = np.asarray(inertia, dtype=float)
    return (f"    <inertial>\n      {_origin(R, c)}\n      <mass value=\"{_f(mass)}\"/>\n"
            f"      <inertia ixx=\"{_f(i[0, 0])}\" ixy=\"{_f(i[0, 1])}\" ixz=\"{_f(i[0, 2])}\" "
            f"iyy=\"{_f(i[1, 1])}\" iyz=\"{_f(i[1, 2])}\" izz=\"{_f(i[2, 2])}\"/>\n    </inertial>\n")


def _shape(kind: str, geometry: str, R: np.ndarray, p: np.ndarray, material: str | None) -> str:
    mat = f'\n      <material name="{material}"/>' if material else ""
    return f"    <{kind}>\n      {_origin(R, p)}\n      <geometry>{geometry}</geometry>{mat}\n    </{kind}>\n"


def _rod(p_end: np.ndarray, material: str, *, collision: bool = False) -> str:
    """A cylinder from the link origin to p_end (link frame); '' for a zero length."""
    p_end = np.asarray(p_end, dtype=float)
    length = float(np.linalg.norm(p_end))
    if length < 1e-9:
        return ""
    z = p_end / length
    x = np.cross([0.0, 1.0, 0.0], z) if abs(z[1]) < 0.9 else np.cross([1.0, 0.0, 0.0], z)
    x = x / np.linalg.norm(x)
    R = np.column_stack([x, np.cross(z, x), z])
    geometry = f'<cylinder radius="{_f(ROD_RADIUS)}" length="{_f(length)}"/>'
    out = _shape("visual", geometry, R, p_end / 2.0, material)
    if collision:
        out += _shape("collision", geometry, R, p_end / 2.0, None)
    return out


def _dh_tail(params: RoverParams, j: int) -> tuple[np.ndarray, np.ndarray]:
    """T_j = transz(d_j) transx(a_j) rotx(α_j), joint index j = 0..3 (joints 1..4)."""
    return rotx(float(params.alpha[j])), np.array([float(params.a[j]), 0.0, float(params.d[j])])


def rover_urdf(params: RoverParams, *, robot_name: str | None = None) -> str:
    """The URDF (XML text) of the rover described by `params` (see the module docstring)."""
    limits = joint_limits(params)
    name = robot_name or f"rover_{params.name}"
    parts: list[str] = [
        '<?xml version="1.0"?>\n',
        (f"<!-- Generated by `rover-stability urdf` from the rover parameters '{params.name}' "
         "(rover_stability/tools/urdf.py). REP 103: base_link at the platform centre, x forward, "
         "y left, z up. Joint names and signs as /joint_states (docs/reference.md, Topics). -->\n"),
        f"<robot name={quoteattr(name)}>\n",
        '  <material name="platform"><color rgba="0.55 0.57 0.6 1"/></material>\n',
        '  <material name="leg"><color rgba="0.25 0.4 0.7 1"/></material>\n',
        '  <material name="wheel"><color rgba="0.12 0.12 0.12 1"/></material>\n',
    ]
    eye = np.eye(3)
    zero = np.zeros(3)
    # base_link: the platform, inertia expressed in REP axes (P I P^T about its centre of mass).
    P = P_REP_THESIS
    box = (f'<box size="{_f(2 * params.platform_half_length)} {_f(2 * params.d[0])} '
           f'{_f(2 * params.platform_half_thickness)}"/>')
    parts.append('  <link name="base_link">\n')
    parts.append(_inertial(float(params.masses[0]), eye, P @ params.rc[0], P @ params.inertia[0] @ P.T))
    parts.append(_shape("visual", box, eye, zero, "platform"))
    parts.append(_shape("collision", box, eye, zero, None))
    parts.append("  </link>\n")

    def link(link_name: str, j: int, material: str, *, wheel: bool = False) -> str:
        """Link of joint j (0-based: 0 differential .. 3 wheel): inertial at T_j · rc_j."""
        Ra, p = _dh_tail(params, j)
        body = [f'  <link name="{link_name}">\n']
        m = float(params.masses[j + 1])
        if m > 0.0:
            body.append(_inertial(m, Ra, p + Ra @ params.rc[j + 1], params.inertia[j + 1]))
        if wheel:
            geometry = f'<cylinder radius="{_f(params.wheel_radius)}" length="{_f(WHEEL_WIDTH)}"/>'
            body.append(_shape("visual", geometry, eye, zero, "wheel"))
            body.append(_shape("collision", geometry, eye, zero, None))
        else:
            body.append(_rod(p, material))
        body.append("  </link>\n")
        return "".join(body)

    def joint(joint_name: str, parent: str, child: str, R: np.ndarray, p: np.ndarray) -> str:
        lim = limits[joint_name]
        kind = "continuous" if lim is None else "revolute"
        limit = (f'    <limit effort="{_f(URDF_EFFORT_LIMIT)}" velocity="{_f(URDF_VELOCITY_LIMIT)}"/>\n'
                 if lim is None else
                 f'    <limit lower="{_f(lim[0])}" upper="{_f(lim[1])}" effort="{_f(URDF_EFFORT_LIMIT)}" '
                 f'velocity="{_f(URDF_VELOCITY_LIMIT)}"/>\n')
        return (f'  <joint name="{joint_name}" type="{kind}">\n    <parent link="{parent}"/>\n'
                f'    <child link="{child}"/>\n    {_origin(R, p)}\n    <axis xyz="0 0 1"/>\n{limit}'
                "  </joint>\n")

    def placement(j: int, R_prev: np.ndarray, p_prev: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joint j's origin in its parent link: T_{j-1} · rotz(offset_j)."""
        return R_prev @ rotz(float(params.theta_offset[j])), p_prev

    base_side = (eye, R_OR_OL)
    for side, thesis_side, wheels in _SIDES:
        diff, conj = f"differential_{side}", f"conjunctional_{side}"
        parts.append(joint(diff, "base_link", f"{diff}_link", *placement(0, P @ base_side[thesis_side], zero)))
        parts.append(link(f"{diff}_link", 0, "leg"))
        parts.append(joint(conj, f"{diff}_link", f"{conj}_link", *placement(1, *_dh_tail(params, 0))))
        parts.append(link(f"{conj}_link", 1, "leg"))
        for w in wheels:
            parts.append(joint(f"shoulder_{w}", f"{conj}_link", f"shoulder_{w}_link",
                               *placement(2, *_dh_tail(params, 1))))
            parts.append(link(f"shoulder_{w}_link", 2, "leg"))
            parts.append(joint(f"wheel_{w}", f"shoulder_{w}_link", f"wheel_{w}_link",
                               *placement(3, *_dh_tail(params, 2))))
            parts.append(link(f"wheel_{w}_link", 3, "wheel", wheel=True))
    parts.append("</robot>\n")
    return "".join(parts)
