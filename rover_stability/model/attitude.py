"""Platform attitude: from joints and per-wheel terrain (the rest pose, rest_pose.py) or from an IMU.

Thesis frames and leg order (see kinematics.py). The attitude is [psi, phi, theta]:
psi yaw about x_U (up), phi roll about y_U (forward), theta pitch about z_U, with
A_U_OR = roty(phi) rotz(theta) rotx(psi). In REP 103 terms (frames.py) that is
[yaw, roll, pitch] with R = Rx(roll) Ry(pitch) Rz(yaw), signs unchanged.
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from rover_stability.model import frames as fr
from rover_stability.model import vec3
from rover_stability.model.kinematics import attitude_rotation_soa, frames_soa, rot_y, rot_z
from rover_stability.model.rest_pose import HINT_CONTACT as HINT_CONTACT  # re-exported: the attitude API
from rover_stability.model.rest_pose import HINT_NO_CONTACT as HINT_NO_CONTACT
from rover_stability.model.rest_pose import HINT_UNKNOWN as HINT_UNKNOWN
from rover_stability.model.rest_pose import AttitudeError as AttitudeError
from rover_stability.model.rest_pose import kinematic_attitude_soa as kinematic_attitude_soa
from rover_stability.model.rover_parameters import RoverParams


def kinematic_attitude(params: RoverParams, q_legs: np.ndarray, ground_height: np.ndarray,
                       slope_zs: np.ndarray, contact_hint: np.ndarray | None = None) -> np.ndarray:
    """Attitude [psi, phi, theta] (N, 3) from joints and terrain: the rover's rest pose
    (rest_pose.kinematic_attitude_soa; it replaces the listing's eqs 2.34-2.56, which hold only
    for left/right and front/rear symmetric joints: docs/departures.md).

    q_legs: (N, 4, 4) per thesis leg [theta1, theta2, theta3, theta4 spin] (rad).
    ground_height: (N, 4) elevation of the ground under each wheel (m, along x_U).
    slope_zs: (N, 4) longitudinal surface angle beta_zs per wheel (rad).
    contact_hint: (N, 4) hints (HINT_*), used to choose the legs of the odometry yaw (2.59-2.60).
    """
    q = np.asarray(q_legs, dtype=float)
    n = q.shape[0]
    if contact_hint is None:
        contact_hint = np.zeros((n, 4), dtype=np.uint8)
    att = kinematic_attitude_soa(params, q.transpose(1, 2, 0), np.asarray(ground_height, dtype=float).T,
                                 np.asarray(slope_zs, dtype=float).T, np.asarray(contact_hint).T)
    return np.ascontiguousarray(att.T)


def listing_attitude_soa(params: RoverParams, q: np.ndarray, h: np.ndarray, bz: np.ndarray,
                           hint: np.ndarray) -> np.ndarray:
    """The listing's kinematic attitude (eqs 2.34-2.60, Processes.m) on sample-last arrays: q (4
    legs, 4 joints, N), h, bz, hint (4, N) -> [psi, phi, theta] (3, N). Kept only to generate the
    thesis scenarios as the thesis computed them (scenarios.thesis_scenarios); the model's
    kinematic attitude is the rest pose (rest_pose.py), which equals this wherever this puts
    the four wheels on their ground (docs/departures.md).

    Pitch (2.34-2.38): (theta1R - theta1L)/2 + asin((h_RR - h_RF) / (a3 (sin theta3RR - sin theta3RF))).
    Roll (2.39-2.56): cos(phi) dX + sin(phi) dZ = h_RK - h_LK with (dX, dZ) the K contacts'
    separation in O_0R. Yaw (2.59-2.60): (-a4 theta4_LK - a4 theta4_RK) / dZ."""
    n = q.shape[-1]
    a3, a4 = params.a[2], params.a[3]
    base = a3 * (np.sin(q[1, 2]) - np.sin(q[0, 2]))
    if np.any(np.abs(base) < 1e-9):
        raise AttitudeError("degenerate configuration: the left side's (thesis R) front and rear contacts coincide "
                            "longitudinally (a3 (sin theta3RR - sin theta3RF) = 0)")
    ratio = (h[1] - h[0]) / base
    if np.any(np.abs(ratio) > 1.0):
        i = int(np.argmax(np.abs(ratio) > 1.0))
        raise AttitudeError(f"sample {i}: the LR - LF elevation difference {h[1, i] - h[0, i]:.4f} m "
                            f"exceeds the leg base {base[i]:.4f} m: no pitch satisfies eq. 2.35")
    pitch = (q[0, 0] - q[2, 0]) / 2.0 + np.arcsin(ratio)
    off = hint == HINT_NO_CONTACT
    k_r = np.where(off[0] & ~off[1], 1, 0)   # supporting leg K (2.9.1): front unless known off while rear is not
    k_l = np.where(off[2] & ~off[3], 3, 2)
    rows = np.arange(n)
    # Contact positions in O_0R: legs' frames with the platform frame as U (no roll/yaw), but
    # with the pitch in the manipulated wheel angle, as Kinematic.m does. A_U_OR is rotz(pitch)
    # here; undo it to get O_0R coordinates.
    att0 = np.zeros((n, 3))
    att0[:, 2] = pitch
    rz = attitude_rotation_soa(att0)                            # (3, 3, N)
    _, o, _, _ = frames_soa(params, q, bz, pitch, rz, centres=False)
    c_or = vec3.matTvec(rz[:, :, None], o[:, :, 4])             # (3, 4, N)
    p_r = c_or[:, k_r, rows]
    p_l = c_or[:, k_l, rows]
    dx = p_r[0] - p_l[0]
    dz = p_r[2] - p_l[2]
    span = np.hypot(dx, dz)
    if np.any(span < 1e-9):
        raise AttitudeError("degenerate configuration: the left and right supporting contacts coincide")
    dh = h[k_r, rows] - h[k_l, rows]
    rr = dh / span
    if np.any(np.abs(rr) > 1.0):
        i = int(np.argmax(np.abs(rr) > 1.0))
        raise AttitudeError(f"sample {i}: the left/right elevation difference {dh[i]:.4f} m exceeds the "
                            f"lateral contact span {span[i]:.4f} m: no roll satisfies eq. 2.55")
    roll = np.arcsin(rr) - np.arctan2(dx, dz)
    yaw = (-a4 * q[k_l, 3, rows] - a4 * q[k_r, 3, rows]) / dz
    return np.array([yaw, roll, pitch])


def rotation_to_attitude(R_u: np.ndarray) -> np.ndarray:
    """Thesis attitude [psi, phi, theta] (..., 3) from rotations A_U_OR (..., 3, 3) in thesis
    axes (HT_2_RPY.m): R = roty(phi) rotz(theta) rotx(psi)."""
    R = np.asarray(R_u, dtype=float)
    phi = np.arctan2(-R[..., 2, 0], R[..., 0, 0])
    theta = np.arctan2(R[..., 1, 0], np.hypot(R[..., 0, 0], R[..., 2, 0]))
    psi = np.arctan2(-R[..., 1, 2], R[..., 1, 1])
    out = np.empty(phi.shape + (3,))
    out[..., 0], out[..., 1], out[..., 2] = psi, phi, theta
    return out


#: thesis coordinates = P @ REP coordinates: (x_U, y_U, z_U) = (z, x, y).
P_REP_TO_THESIS: np.ndarray = np.eye(3)[fr.REP_AXES_TO_THESIS]


class QuaternionError(ValueError):
    """An orientation quaternion is not finite, zero, or not of unit norm."""


def quaternion_to_rotation_rep(q_xyzw: np.ndarray, unit_tolerance: float = 1e-3) -> np.ndarray:
    """Rotation matrices (..., 3, 3) (REP 103 axes, body to world) from quaternions (..., 4)
    ordered x, y, z, w as in geometry_msgs/Quaternion. Raises QuaternionError unless
    | |q| - 1 | <= unit_tolerance (then q is normalised)."""
    q = np.asarray(q_xyzw, dtype=float)
    if not np.all(np.isfinite(q)):
        raise QuaternionError("orientation quaternion is not finite")
    norm = np.linalg.norm(q, axis=-1)
    if np.any(norm < 1e-12):
        raise QuaternionError("orientation quaternion is zero")
    if np.any(np.abs(norm - 1.0) > unit_tolerance):
        raise QuaternionError(f"orientation quaternion is not unit (|q| = {float(np.max(np.abs(norm - 1.0)) + 1.0):.6f})")  # noqa: E501
    q = q / norm[..., None]
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 0, 2] = 1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)
    R[..., 1, 0], R[..., 1, 1], R[..., 1, 2] = 2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)
    R[..., 2, 0], R[..., 2, 1], R[..., 2, 2] = 2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)
    return R


def quaternion_to_rotation_rep_one(
    x: float, y: float, z: float, w: float, unit_tolerance: float = 1e-3
) -> tuple[float, ...]:
    """quaternion_to_rotation_rep of one quaternion in scalar float arithmetic (the same
    operations in the same order, the norm summed as np.linalg.norm(axis=-1) sums it): the rotation as 9
    floats, row-major. Raises QuaternionError as quaternion_to_rotation_rep does."""
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z) and math.isfinite(w)):
        raise QuaternionError("orientation quaternion is not finite")
    norm = math.sqrt(x * x + y * y + z * z + w * w)  # np.linalg.norm(axis=-1)'s sum, in order
    if norm < 1e-12:
        raise QuaternionError("orientation quaternion is zero")
    if abs(norm - 1.0) > unit_tolerance:
        raise QuaternionError(f"orientation quaternion is not unit (|q| = {abs(norm - 1.0) + 1.0:.6f})")
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    return (
        1 - 2 * (y * y + z * z),
        2 * (x * y - z * w),
        2 * (x * z + y * w),
        2 * (x * y + z * w),
        1 - 2 * (x * x + z * z),
        2 * (y * z - x * w),
        2 * (x * z - y * w),
        2 * (y * z + x * w),
        1 - 2 * (x * x + y * y),
    )


def rotation_rep_to_rep_attitude_one(R: Sequence[float]) -> tuple[float, float, float]:
    """attitude_to_rep(rotation_to_attitude(rotation_rep_to_thesis(R))) for one REP 103 rotation
    given as 9 floats (row-major): [roll, pitch, yaw] from the same entries with numpy's scalar
    arctan2 and hypot (the same bits as the array functions)."""
    # thesis R_t[i][j] = R[o[i]][o[j]], o = (2, 0, 1): phi = atan2(-R_t[2,0], R_t[0,0]),
    # theta = atan2(R_t[1,0], hypot(R_t[0,0], R_t[2,0])), psi = atan2(-R_t[1,2], R_t[1,1])
    phi = np.arctan2(-R[5], R[8])
    theta = np.arctan2(R[2], np.hypot(R[8], R[5]))
    psi = np.arctan2(-R[1], R[0])
    return float(phi), float(theta), float(psi)


def rotation_rep_to_thesis(R_rep: np.ndarray) -> np.ndarray:
    """Body-to-world rotations in REP 103 axes (..., 3, 3) -> the same rotation in thesis axes:
    P R P^T with the permutation P_REP_TO_THESIS, i.e. rows and columns reordered (z, x, y)."""
    R = np.asarray(R_rep)
    return R[..., _REP_TO_THESIS_ORDER, :][..., :, _REP_TO_THESIS_ORDER]


#: P_REP_TO_THESIS as an index order: thesis axis i is REP axis _REP_TO_THESIS_ORDER[i].
_REP_TO_THESIS_ORDER = fr.REP_AXES_TO_THESIS
#: The inverse order: REP axis i is thesis axis _THESIS_TO_REP_ORDER[i].
_THESIS_TO_REP_ORDER = np.argsort(fr.REP_AXES_TO_THESIS)


def rotation_thesis_to_rep(R_thesis: np.ndarray) -> np.ndarray:
    """The inverse of rotation_rep_to_thesis: rotations in thesis axes (..., 3, 3) -> REP 103 axes."""
    R = np.asarray(R_thesis)
    return R[..., _THESIS_TO_REP_ORDER, :][..., :, _THESIS_TO_REP_ORDER]


# --- the heading frame: the one definition of the heading removal ----------------------------
# The model works in the gravity-aligned frame that turns with the rover (its geometry checks and
# edge axes take x as the platform's forward direction, and the loads do not depend on the
# heading): z up against gravity, y the horizontal projection of the platform's left (y) axis,
# x = y cross z. The world frame turned about z by the heading psi gives it: in it the body's
# orientation reads yaw = 0 in the model's convention, Rz(psi) R = Rx(roll) Ry(pitch); the tilt
# is unchanged. RoverModel removes the heading of its attitude (remove_heading_thesis,
# rotate_about_vertical_thesis: these functions in thesis axes; the compiled kernel carries a
# mirror of their operations, kernel._samples), the pipeline that of the IMU (its compiled
# scalar form pipeline/input_kernel.imu_rows; the numpy oracle
# pipeline/reference/estimators.imu_in_heading_frame_numpy).

def heading(R_world_body: np.ndarray) -> np.ndarray:
    """The heading psi (...,) rad of body orientations R (..., 3, 3) (body to a gravity-aligned
    world frame, REP 103 axes): psi = atan2(R[..., 0, 1], R[..., 1, 1]), the turn about z that
    makes (Rz(psi) R)[0, 1] = 0 with (Rz(psi) R)[1, 1] > 0 (|roll| < 90 deg)."""
    R = np.asarray(R_world_body, dtype=float)
    return np.arctan2(R[..., 0, 1], R[..., 1, 1])


def heading_rotation(psi: np.ndarray | float) -> np.ndarray:
    """Rz(psi) (..., 3, 3): world frame -> heading frame, for headings psi (...,) rad."""
    p = np.asarray(psi, dtype=float)
    c, s = np.cos(p), np.sin(p)
    H = np.zeros(p.shape + (3, 3))
    H[..., 0, 0], H[..., 0, 1], H[..., 1, 0], H[..., 1, 1], H[..., 2, 2] = c, -s, s, c, 1.0
    return H


def rotate_about_vertical(v: np.ndarray, psi: np.ndarray | float) -> np.ndarray:
    """Rz(psi) v for REP 103 vectors v (..., 3) and angles psi (...,) rad (broadcast), written
    out: (c x - s y, s x + c y, z) with c, s = cos(psi), sin(psi). With psi = heading(R) it takes
    world-frame vectors into the heading frame."""
    x, p = (np.asarray(a) if np.iscomplexobj(a) else np.asarray(a, dtype=float) for a in (v, psi))
    c, s = np.cos(p), np.sin(p)
    # complex in, complex out (the complex step of advisor/sensitivity.py)
    out = np.empty(np.broadcast_shapes(x.shape, p.shape + (3,)), dtype=np.result_type(x, p))
    out[..., 0] = c * x[..., 0] - s * x[..., 1]
    out[..., 1] = s * x[..., 0] + c * x[..., 1]
    out[..., 2] = x[..., 2]
    return out


def remove_heading(R_world_body: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Body orientations R (..., 3, 3) (body to a gravity-aligned world frame, REP 103) -> their
    heading psi (...,) rad (:func:`heading`) and the orientation in the heading frame,
    Rz(psi) R (..., 3, 3) (each column turned by :func:`rotate_about_vertical`'s operations)."""
    R = np.asarray(R_world_body, dtype=float)
    psi = heading(R)
    c, s = np.cos(psi)[..., None], np.sin(psi)[..., None]
    Rh = np.empty(R.shape)
    Rh[..., 0, :] = c * R[..., 0, :] - s * R[..., 1, :]
    Rh[..., 1, :] = s * R[..., 0, :] + c * R[..., 1, :]
    Rh[..., 2, :] = R[..., 2, :]
    return psi, Rh


def remove_heading_thesis(att: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Thesis attitudes (3, N) [psi, phi, theta] -> the same platform orientation seen from the
    heading frame (:func:`remove_heading`: the gravity-aligned frame turned about the vertical
    x_U by the heading), so that psi = 0; the tilt relative to gravity is unchanged. Returns
    (attitude (3, N) with psi = 0 unless the heading is 0, its A_U_OR (3, 3, N), heading (N,) rad
    or None when it is 0 everywhere: every thesis scenario). RoverModel applies it to its
    attitude; the compiled kernel mirrors it (kernel._samples)."""
    A = attitude_rotation_soa(att.T)
    psi, Rh = remove_heading(rotation_thesis_to_rep(np.moveaxis(A, -1, 0)))
    if not np.any(psi):
        return att, A, None
    Rp = rotation_rep_to_thesis(Rh)                              # (N, 3, 3) thesis axes
    out = np.empty_like(att)
    out[0] = 0.0
    out[1] = np.arctan2(-Rp[:, 2, 0], Rp[:, 0, 0])               # rotation_to_attitude
    out[2] = np.arctan2(Rp[:, 1, 0], np.hypot(Rp[:, 0, 0], Rp[:, 2, 0]))
    return out, attitude_rotation_soa(out.T), psi


def rotate_about_vertical_thesis(v: np.ndarray, heading: np.ndarray | None) -> np.ndarray:
    """Thesis vectors (3, N) into the heading frame (:func:`rotate_about_vertical` by the heading
    (N,) rad of :func:`remove_heading_thesis` about the vertical x_U; unchanged for None)."""
    if heading is None:
        return v
    return rotate_about_vertical(v[_THESIS_TO_REP_ORDER].T, heading).T[_REP_TO_THESIS_ORDER]


def imu_attitude(q_xyzw: np.ndarray, unit_tolerance: float = 1e-3) -> np.ndarray:
    """Thesis attitude [psi, phi, theta] (..., 3) from IMU orientation quaternions (..., 4),
    REP 145: the orientation of the platform (IMU frame = platform frame, REP 103 axes) in a
    gravity-aligned world frame."""
    return rotation_to_attitude(rotation_rep_to_thesis(quaternion_to_rotation_rep(q_xyzw, unit_tolerance)))


def attitude_to_quaternion_rep(attitude: np.ndarray) -> np.ndarray:
    """Quaternions (..., 4) x, y, z, w in REP 103 axes for thesis attitudes (..., 3)."""
    from rover_stability.model.kinematics import attitude_rotation

    R = P_REP_TO_THESIS.T @ attitude_rotation(attitude) @ P_REP_TO_THESIS
    # Shepperd's method, vectorised.
    m = R
    tr = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    cand = np.stack([tr, m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]], -1)
    k = np.argmax(cand, axis=-1)
    out = np.empty(R.shape[:-2] + (4,))

    def sel(mask: np.ndarray, vals: tuple[np.ndarray, ...]) -> None:
        for i, v in enumerate(vals):
            out[..., i] = np.where(mask, v, out[..., i])

    s0 = np.sqrt(np.maximum(1 + tr, 1e-300)) * 2
    sel(
        k == 0,
        (
            (m[..., 2, 1] - m[..., 1, 2]) / s0,
            (m[..., 0, 2] - m[..., 2, 0]) / s0,
            (m[..., 1, 0] - m[..., 0, 1]) / s0,
            0.25 * s0,
        ),
    )
    s1 = np.sqrt(np.maximum(1 + m[..., 0, 0] - m[..., 1, 1] - m[..., 2, 2], 1e-300)) * 2
    sel(
        k == 1,
        (
            0.25 * s1,
            (m[..., 0, 1] + m[..., 1, 0]) / s1,
            (m[..., 0, 2] + m[..., 2, 0]) / s1,
            (m[..., 2, 1] - m[..., 1, 2]) / s1,
        ),
    )
    s2 = np.sqrt(np.maximum(1 + m[..., 1, 1] - m[..., 0, 0] - m[..., 2, 2], 1e-300)) * 2
    sel(
        k == 2,
        (
            (m[..., 0, 1] + m[..., 1, 0]) / s2,
            0.25 * s2,
            (m[..., 1, 2] + m[..., 2, 1]) / s2,
            (m[..., 0, 2] - m[..., 2, 0]) / s2,
        ),
    )
    s3 = np.sqrt(np.maximum(1 + m[..., 2, 2] - m[..., 0, 0] - m[..., 1, 1], 1e-300)) * 2
    sel(
        k == 3,
        (
            (m[..., 0, 2] + m[..., 2, 0]) / s3,
            (m[..., 1, 2] + m[..., 2, 1]) / s3,
            0.25 * s3,
            (m[..., 1, 0] - m[..., 0, 1]) / s3,
        ),
    )
    # Canonical sign: w >= 0.
    return out * np.where(out[..., 3:4] < 0, -1.0, 1.0)


def attitude_discrepancy(att_a: np.ndarray, att_b: np.ndarray) -> np.ndarray:
    """Angle (rad) of the rotation between two attitudes (..., 3) -> (...,): a single number
    for how far an IMU attitude and a kinematic attitude disagree (yaw included)."""
    from rover_stability.model.kinematics import attitude_rotation

    Ra, Rb = attitude_rotation(att_a), attitude_rotation(att_b)
    rel = np.swapaxes(Ra, -1, -2) @ Rb
    c = (rel[..., 0, 0] + rel[..., 1, 1] + rel[..., 2, 2] - 1.0) / 2.0
    return np.arccos(np.clip(c, -1.0, 1.0))


def tilt_discrepancy(att_a: np.ndarray, att_b: np.ndarray) -> np.ndarray:
    """Angle (rad) between the platform's up axes of two attitudes (...,): roll/pitch only
    (a kinematic yaw is wheel odometry and drifts; the tilt is what stability depends on)."""
    ua, ub = _up_axis(att_a), _up_axis(att_b)
    dot = ua[0] * ub[0] + ua[1] * ub[1] + ua[2] * ub[2]
    return np.arccos(np.clip(dot, -1.0, 1.0))


def _up_axis(attitude: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The platform's up axis x_OR in U, the first column of A_U_OR = roty(phi) rotz(theta)
    rotx(psi) (rotx keeps x): (cos phi cos theta, sin theta, -sin phi cos theta), components (...)."""
    att = np.asarray(attitude, dtype=float)
    c, s = np.cos(att[..., 1:]), np.sin(att[..., 1:])
    return c[..., 0] * c[..., 1], s[..., 1], -s[..., 0] * c[..., 1]


def angular_motion(attitude: np.ndarray, rates: np.ndarray, accels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Platform angular velocity and acceleration in U (thesis axes) from attitude angles
    [psi, phi, theta] (N, 3), their rates and second derivatives (N, 3).

    For A_U_OR = roty(phi) rotz(theta) rotx(psi):
    omega = phi' y_U + theta' roty(phi) z_U + psi' roty(phi) rotz(theta) x_U.
    """
    att = np.asarray(attitude, float)
    rt = np.asarray(rates, float)
    ac = np.asarray(accels, float)
    ey = np.array([0.0, 1.0, 0.0])
    Ry = rot_y(att[:, 1])
    Rz = rot_z(att[:, 2])
    u_theta = Ry[:, :, 2]  # roty(phi) z
    u_psi = (Ry @ Rz)[:, :, 0]  # roty(phi) rotz(theta) x
    w_phi = rt[:, 1:2] * ey
    w_pt = w_phi + rt[:, 2:3] * u_theta
    omega = w_pt + rt[:, 0:1] * u_psi
    # d/dt of the moving axes: d(u_theta)/dt = w_phi x u_theta, d(u_psi)/dt = w_pt x u_psi
    omega_dot = (
        ac[:, 1:2] * ey
        + ac[:, 2:3] * u_theta
        + rt[:, 2:3] * np.cross(w_phi, u_theta)
        + ac[:, 0:1] * u_psi
        + rt[:, 0:1] * np.cross(w_pt, u_psi)
    )
    return omega, omega_dot
