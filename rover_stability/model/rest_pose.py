"""Where the rover rests on the terrain: the kinematic attitude for any joint set, and the wheels
that a given (IMU) attitude lifts off the ground.

Thesis frames and leg order (kinematics.py); sample-last arrays (vec3.py). The ground under
wheel w is given by its height h_w (m, along x_U, from any datum common to the four wheels) and
its longitudinal slope beta_zs (which only places the contact point on the wheel: the manipulated
theta4 of Kinematic.m). The platform centre is the origin of U; its height above the datum is z.
A wheel's contact point c_w (kinematics.frames_soa) touches its ground when c_w,x + z = h_w and
is above it when c_w,x + z > h_w.

Rest pose (`rest_pose_soa`, the kinematic attitude): the platform roll phi, pitch theta and height
z at which at least three wheels touch their ground and none is below it.

* Per candidate triple (the four wheels less one), the three contact equations
  H_k(phi, theta) + z = h_k are solved by Newton's method with the analytic Jacobian, from
  phi = theta = 0, z eliminated (a 2 x 2 solve per step). In O_0R the contact point of leg w at
  pitch theta is p_w = o3_w + d4 z3_w + a4 (cos t4 x3_w + sin t4 y3_w), t4 = t4_0 - sign_w theta
  (frames 0..3 of the leg do not depend on the attitude); H_w = x-row of roty(phi) rotz(theta) p_w.
  A candidate counts when its residual is below RESIDUAL_TOL (m), its 2 x 2 Jacobian is regular
  and |phi|, |theta| < pi / 2.
* It qualifies when its fourth wheel is at or above its ground (clearance >= -CLEARANCE_TOL).
  All four qualify, with one pose, when the four contacts are consistent (four touching).
* Choice rule when two or more poses qualify (a rover that can rock about a diagonal), in this
  order: (1) the static equilibria (the support triangle holds the centre of mass's vertical
  projection); (2) among them the poses that rest on the fewest wheels hinted NO_CONTACT (a wheel
  "rests" when its clearance is at most CLEARANCE_TOL): a pose resting on a hinted-off wheel is
  not chosen while another equilibrium lifts exactly that wheel (reproducer H); (3) the lowest
  centre of mass (least potential energy: the one gravity settles it in); (4) the first candidate
  (triple without RF, RR, LF, LR in thesis order). The centre of mass is taken in O_0R at pitch 0
  (exact when each wheel's centre of mass lies on its spin axis, as the thesis's does). When four
  wheels touch, every candidate is the same pose and the hints change nothing.
* No qualifying candidate: AttitudeError naming the sample.

The yaw is the thesis's wheel odometry (eqs 2.59-2.60) as before. The model removes the heading
about the vertical before it computes (attitude.remove_heading_thesis); the attitude handed out is
rotx(yaw) roty(phi) rotz(theta) in the thesis's Euler angles, so that removing the heading gives
back the rest tilt exactly (for yaw = 0 it is [0, phi, theta] itself).

Wheel contact from geometry (`wheel_clearance_soa`): with the attitude given (IMU) the platform
height is unknown; the rover rests on its lowest contact relative to its ground,
z = max_w (h_w - c_w,x), and each wheel's clearance is c_w,x + z - h_w >= 0. A wheel whose
clearance exceeds a tolerance is off the ground (`lifted_wheels`).
"""
from __future__ import annotations

import numpy as np

from rover_stability.model import vec3
from rover_stability.model.frames import (
    THESIS_LEG_SIGN,
    THESIS_TO_PHYSICAL,
    attitude_from_rep,
    joints_to_thesis_legs,
    wheels_from_physical,
    wheels_to_physical,
)
from rover_stability.model.kinematics import (
    attitude_rotation_soa,
    centre_of_mass_soa,
    frames_soa,
)
from rover_stability.model.rover_parameters import RoverParams


class AttitudeError(ValueError):
    """The joints and terrain admit no attitude (no three wheels can rest on their ground)."""


#: Contact hint values (as in TerrainContact.msg).
HINT_UNKNOWN, HINT_CONTACT, HINT_NO_CONTACT = 0, 1, 2

#: Candidate triples: TRIPLES[k] = the thesis legs other than k (k = the fourth wheel).
TRIPLES: np.ndarray = np.array([[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]])
#: A candidate pose counts when its three contact equations hold to this (m).
RESIDUAL_TOL = 1e-11
#: The fourth wheel is "at or above its ground" down to this clearance (m).
CLEARANCE_TOL = 1e-9
#: Newton iterations at most (from the closed form's start 2-3 do; a candidate still moving
#: after this many is not converging and does not count: its residual decides).
MAX_ITERATIONS = 12
#: Largest Newton step per angle (rad): keeps the first steps of a steep start in range.
MAX_STEP = 0.5
#: Fixed-point steps of the closed form before Newton (the contact points move on the wheel with
#: the pitch by a4 / leg length ~ 0.1 of it: one step brings Newton well inside its basin).
FIXED_POINT_STEPS = 1
#: A rest pose tilts less than this (rad) about either axis: beyond it the rover is not resting.
MAX_TILT = 1.2
#: Newton stops for a candidate after a step below this (rad) in both angles: convergence is
#: quadratic, so the error left after that step is of order its square (1e-18 rad).
STEP_TOL = 1e-9
#: The centre of mass "lies in" a support triangle down to this distance outside it (m).
EQUILIBRIUM_TOL = 1e-9
#: A candidate's 2 x 2 systems (the closed form's Gram determinant, m^4, and Newton's Jacobian
#: determinant, m^2) count as regular above this.
DETERMINANT_TOL = 1e-12
#: The closed form's triangle normal counts as non-zero above this length (m^2).
NORMAL_TOL = 1e-9



class _LegGeometry:
    """The attitude-independent part of the four contact points, sample-last: b = o3 + d4 z3,
    x3, y3 (3, 4, N) in O_0R, t4_0 (4, N) the manipulated wheel angle at pitch 0, a4, and the
    centre of mass in O_0R at pitch 0 (3, N)."""

    def __init__(self, params: RoverParams, q: np.ndarray, bz: np.ndarray) -> None:
        n = q.shape[-1]
        eye = np.broadcast_to(np.eye(3)[:, :, None], (3, 3, n))
        R, o, com, theta = frames_soa(params, q, bz, np.zeros(n), eye, centres=True)
        self.b = o[:, :, 3] + params.d[3] * R[:, 2, :, 3]
        self.x3 = R[:, 0, :, 3]
        self.y3 = R[:, 1, :, 3]
        self.t4_0 = theta[:, 3]
        self.a4 = float(params.a[3])
        assert com is not None
        self.com = centre_of_mass_soa(params, com)

    def take(self, wheels: np.ndarray) -> _Contacts:
        """The contact geometry of the wheels wheels[k, j] (K groups of J wheels) of every sample,
        as M = K N pairs m = k N + s."""
        def pick(a: np.ndarray) -> np.ndarray:            # (..., 4, N) -> (..., K N, J)
            g = a[..., wheels, :]                                     # (..., K, J, N)
            return np.swapaxes(g, -1, -2).reshape(a.shape[:-2] + (-1, wheels.shape[1]))
        t4 = pick(self.t4_0)
        c0, s0 = np.cos(t4), np.sin(t4)
        sign = pick(np.broadcast_to(_SIGN_FLAT[:, None], self.t4_0.shape))
        x3, y3 = pick(self.x3), pick(self.y3)
        return _Contacts(pick(self.b), self.a4 * (c0 * x3 + s0 * y3), (self.a4 * sign) * (s0 * x3 - c0 * y3))


class _Contacts:
    """Contact points of J wheels for M (candidate, sample) pairs as functions of the pitch:
    p = b + cos(pitch) v1 + sin(pitch) v2 (3, M, J), since the manipulated wheel angle is
    t4_0 - sign pitch: a4 (cos t4 x3 + sin t4 y3) = cos(pitch) a4 (cos t4_0 x3 + sin t4_0 y3)
    + sin(pitch) a4 sign (sin t4_0 x3 - cos t4_0 y3)."""

    def __init__(self, b: np.ndarray, v1: np.ndarray, v2: np.ndarray) -> None:
        self.b, self.v1, self.v2 = b, v1, v2

    def subset(self, idx: np.ndarray) -> _Contacts:
        return _Contacts(self.b[:, idx], self.v1[:, idx], self.v2[:, idx])

    def at(self, pitch: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Contact points p (3, M, J) in O_0R at pitch (M,) and dp / dpitch."""
        c, s = np.cos(pitch)[:, None], np.sin(pitch)[:, None]
        p = self.b + c * self.v1 + s * self.v2
        dp = c * self.v2 - s * self.v1
        return p, dp


#: THESIS_LEG_SIGN by wheel (4,).
_SIGN_FLAT = THESIS_LEG_SIGN


def _heights(p: np.ndarray, dp: np.ndarray, roll: np.ndarray, pitch: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Heights H = x-row of roty(roll) rotz(pitch) p (M, J) of points p (3, M, J) for roll, pitch
    (M,), and their derivatives by roll and pitch (dp = dp / dpitch)."""
    cr, sr = np.cos(roll)[:, None], np.sin(roll)[:, None]
    cp, sp = np.cos(pitch)[:, None], np.sin(pitch)[:, None]
    u = cp * p[0] - sp * p[1]
    h = cr * u + sr * p[2]
    d_roll = -sr * u + cr * p[2]
    d_pitch = cr * (-sp * p[0] - cp * p[1] + cp * dp[0] - sp * dp[1]) + sr * dp[2]
    return h, d_roll, d_pitch


def _horizontal(p: np.ndarray, roll: np.ndarray, pitch: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal world coordinates (y_U, z_U) of O_0R points p (3, M, ...) turned by
    roty(roll) rotz(pitch), roll and pitch (M,)."""
    ex = (...,) + (None,) * (p.ndim - 2)
    cr, sr, cp, sp = np.cos(roll)[ex], np.sin(roll)[ex], np.cos(pitch)[ex], np.sin(pitch)[ex]
    x = cp * p[0] - sp * p[1]
    y = sp * p[0] + cp * p[1]
    return y, -sr * x + cr * p[2]


def _upper_branch(c: _Contacts, pitch: np.ndarray, dh: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One fixed-point step of the closed form: with the three contact points p_k of each pair at
    `pitch` (M,), the platform's up axis u (in O_0R) with u . (p_k - p_0) = dh_k (k = 1, 2) and
    |u| = 1 on the branch u . n > 0 (n the triangle's normal on the platform's up side).
    Returns roll = asin(u_z), pitch = atan2(-u_y, u_x) (M,) and whether a solution exists."""
    p, _ = c.at(pitch)                                            # (3, M, 3)
    e1, e2 = p[:, :, 1] - p[:, :, 0], p[:, :, 2] - p[:, :, 0]
    d1, d2 = dh[:, 0], dh[:, 1]
    g11, g12, g22 = vec3.dot(e1, e1), vec3.dot(e1, e2), vec3.dot(e2, e2)
    det = g11 * g22 - g12 * g12
    safe = np.where(det > 0, det, 1.0)
    a = (g22 * d1 - g12 * d2) / safe
    b = (g11 * d2 - g12 * d1) / safe
    u0 = a * e1 + b * e2
    nrm = vec3.cross(e1, e2)
    nrm = nrm * np.where(nrm[0] < 0, -1.0, 1.0)                  # the platform's up side (+x of O_0R)
    n_len = np.sqrt(vec3.dot(nrm, nrm))
    rest = 1.0 - vec3.dot(u0, u0)
    ok = (det > DETERMINANT_TOL) & (rest > 0) & (n_len > NORMAL_TOL)
    u = u0 + np.sqrt(np.where(ok, rest, 0.0)) * nrm / np.where(ok, n_len, 1.0)
    return np.arcsin(np.clip(u[2], -1.0, 1.0)), np.arctan2(-u[1], u[0]), ok & (u[0] > 0)


def rest_pose_soa(params: RoverParams, q: np.ndarray, h: np.ndarray, bz: np.ndarray, *,
                  hint: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Rest pose of N samples: joints q (4 legs, 4 joints, N), ground heights h and slopes bz
    (4, N), contact hints (4, N) uint8 (HINT_*; None: all unknown), thesis leg order. Returns roll
    phi (N,), pitch theta (N,), platform height z (N,) and the clearance of each wheel above its
    ground at that pose (4, N) (m; zero, to RESIDUAL_TOL, for the supporting wheels). The hints
    only break the choice between equilibria (module docstring). Raises AttitudeError for a sample
    with no qualifying pose."""
    return _rest_pose(_LegGeometry(params, q, bz), h, hint)


def _rest_pose(geo: _LegGeometry, h: np.ndarray, hint: np.ndarray | None
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """`rest_pose_soa` of the legs' geometry."""
    n = h.shape[-1]
    k = len(TRIPLES)
    # (candidate, sample) pairs m = kk * n + s
    cand = np.repeat(np.arange(k), n)
    samp = np.tile(np.arange(n), k)
    wheels = TRIPLES[cand]                                        # (M, 3)
    tri = geo.take(TRIPLES)
    h_w = h[wheels, samp[:, None]]                                # (M, 3)
    dh = h_w[:, 1:] - h_w[:, :1]                                  # (M, 2)
    # closed form on the upper branch, the contact points' (weak) dependence on the pitch by
    # fixed-point steps; then Newton from there (quadratic, stays on that branch)
    pitch = np.zeros(k * n)
    for _ in range(FIXED_POINT_STEPS):
        roll, pitch, exists = _upper_branch(tri, pitch, dh)
    active = np.flatnonzero(exists)
    for _ in range(MAX_ITERATIONS):
        if active.size == 0:
            break
        c = tri.subset(active)
        r_a, p_a = roll[active], pitch[active]
        p, dp = c.at(p_a)
        H, Hr, Hp = _heights(p, dp, r_a, p_a)                     # (A, 3)
        res = (H[:, 1:] - H[:, :1]) - dh[active]                  # (A, 2)
        a11, a12 = Hr[:, 1] - Hr[:, 0], Hp[:, 1] - Hp[:, 0]
        a21, a22 = Hr[:, 2] - Hr[:, 0], Hp[:, 2] - Hp[:, 0]
        det = a11 * a22 - a12 * a21
        ok = np.abs(det) > DETERMINANT_TOL
        safe = np.where(ok, det, 1.0)
        d_roll = np.clip((a22 * res[:, 0] - a12 * res[:, 1]) / safe, -MAX_STEP, MAX_STEP)
        d_pitch = np.clip((a11 * res[:, 1] - a21 * res[:, 0]) / safe, -MAX_STEP, MAX_STEP)
        roll[active] = r_a - np.where(ok, d_roll, 0.0)
        pitch[active] = p_a - np.where(ok, d_pitch, 0.0)
        exists[active[~ok]] = False
        going = ok & ((np.abs(d_roll) > STEP_TOL) | (np.abs(d_pitch) > STEP_TOL))
        going &= (np.abs(roll[active]) < MAX_TILT) & (np.abs(pitch[active]) < MAX_TILT)
        active = active[going]
    # every wheel at every candidate pose
    everyone = geo.take(np.broadcast_to(np.arange(4), (k, 4)))
    p_all, dp_all = everyone.at(pitch)                            # (3, M, 4)
    H = _heights(p_all, dp_all, roll, pitch)[0]                   # (M, 4)
    z = h_w[:, 0] - H[np.arange(k * n), wheels[:, 0]]
    clearance = H + z[:, None] - h[:, samp].T                     # (M, 4)
    residual = np.abs(np.take_along_axis(clearance, wheels, axis=1)).max(axis=1)
    fourth = clearance[np.arange(k * n), cand]
    qualifies = (exists & (residual < RESIDUAL_TOL) & (np.abs(roll) < MAX_TILT) & (np.abs(pitch) < MAX_TILT)
                 & (fourth >= -CLEARANCE_TOL) & np.isfinite(fourth))
    if not qualifies.reshape(k, n).any(axis=0).all():
        i = int(np.argmin(qualifies.reshape(k, n).any(axis=0)))
        raise AttitudeError(
            f"sample {i}: the joints and terrain admit no rest pose: no three wheels can touch their "
            f"ground with the fourth at or above its ground (ground heights RF, RR, LF, LR "
            f"{_physical(h[:, i])} m)")
    # the centre of mass: its height, and whether its vertical projection lies in the support
    # triangle (static equilibrium on that triple)
    com = geo.com[:, samp]                                        # (3, M)
    com_h = np.cos(roll) * (np.cos(pitch) * com[0] - np.sin(pitch) * com[1]) + np.sin(roll) * com[2] + z
    ty, tz = _horizontal(np.take_along_axis(p_all, np.broadcast_to(wheels, (3,) + wheels.shape), axis=2),
                         roll, pitch)                              # (M, 3)
    cy, cz = _horizontal(com, roll, pitch)                        # (M,)
    holds = _in_triangle(cy, cz, ty, tz)
    # choice: static equilibria first, then the fewest hinted-off wheels rested on, then the
    # lowest centre of mass, then the first candidate
    score = np.where(qualifies, com_h, np.inf) + np.where(qualifies & holds, 0.0, _NOT_AT_REST)
    if hint is not None:
        off = (hint == HINT_NO_CONTACT)[:, samp].T                # (M, 4)
        score = score + _ON_HINTED_OFF * (off & (clearance <= CLEARANCE_TOL)).sum(axis=1)
    best = np.argmin(score.reshape(k, n), axis=0) * n + np.arange(n)
    return roll[best], pitch[best], z[best], clearance[best].T


#: Score penalty (m) of a qualifying pose whose support triangle does not hold the centre of mass.
_NOT_AT_REST = 1e3
#: Score penalty (m) per wheel hinted NO_CONTACT that a pose rests on: above any difference of two
#: poses' centre-of-mass heights, and four of it below _NOT_AT_REST (equilibrium decides first).
_ON_HINTED_OFF = 10.0


def _in_triangle(py: np.ndarray, pz: np.ndarray, ty: np.ndarray, tz: np.ndarray) -> np.ndarray:
    """(M,) whether points (py, pz) lie in the triangles (ty, tz) (M, 3), edges included to
    EQUILIBRIUM_TOL (m)."""
    s = []
    for a, b in ((0, 1), (1, 2), (2, 0)):
        ey, ez = ty[:, b] - ty[:, a], tz[:, b] - tz[:, a]
        length = np.hypot(ey, ez)
        s.append((ey * (pz - tz[:, a]) - ez * (py - ty[:, a])) / np.where(length > 0, length, 1.0))
    d = np.stack(s)                                               # signed distances (3, M)
    return np.asarray((d >= -EQUILIBRIUM_TOL).all(axis=0) | (d <= EQUILIBRIUM_TOL).all(axis=0))


def _physical(x: np.ndarray) -> str:
    """Four per-wheel values in thesis order, printed in physical order RF, RR, LF, LR."""
    return "[" + ", ".join(f"{v:.4f}" for v in np.asarray(x)[THESIS_TO_PHYSICAL]) + "]"


def kinematic_attitude_soa(params: RoverParams, q: np.ndarray, h: np.ndarray, bz: np.ndarray,
                           hint: np.ndarray) -> np.ndarray:
    """The kinematic attitude [psi, phi, theta] (3, N) of sample-last joints q (4 legs, 4
    joints, N), ground heights h, slopes bz and hints (4, N): the rest pose's roll and pitch
    (rest_pose_soa, the hints breaking the choice between equilibria) and the thesis's odometry
    yaw (eqs 2.59-2.60, the supporting legs K chosen by the hints as in section 2.9.1: the front
    wheel of a side unless it is known off while the rear one is not), composed as the module
    docstring says."""
    n = q.shape[-1]
    geo = _LegGeometry(params, q, bz)
    roll, pitch, _, _ = _rest_pose(geo, h, hint)
    yaw = odometry_yaw(params, geo, q, hint, pitch)
    if yaw is None or not np.any(yaw):
        return np.array([np.zeros(n), roll, pitch])
    tilt = attitude_rotation_soa(np.stack([np.zeros(n), roll, pitch], axis=-1))   # (3, 3, N)
    c, s = np.cos(yaw), np.sin(yaw)
    R = tilt.copy()
    R[1] = c * tilt[1] - s * tilt[2]
    R[2] = s * tilt[1] + c * tilt[2]
    out = np.empty((3, n))
    out[1] = np.arctan2(-R[2, 0], R[0, 0])                     # attitude.rotation_to_attitude
    out[2] = np.arctan2(R[1, 0], np.hypot(R[0, 0], R[2, 0]))
    out[0] = np.arctan2(-R[1, 2], R[1, 1])
    return out


def odometry_yaw(params: RoverParams, geo: _LegGeometry, q: np.ndarray, hint: np.ndarray, pitch: np.ndarray
                 ) -> np.ndarray | None:
    """The thesis's odometry yaw (eqs 2.59-2.60) (N,) of `kinematic_attitude_soa` (None when no
    wheel has turned): the supporting legs K chosen by the hints (4, N), the wheels' travel over
    the lateral distance of their contact points in O_0R at the rest pitch (N,). Complex joints
    or pitch give a complex yaw (advisor/sensitivity.py)."""
    n = q.shape[-1]
    off = hint == HINT_NO_CONTACT
    k_r = np.where(off[0] & ~off[1], 1, 0)
    k_l = np.where(off[2] & ~off[3], 3, 2)
    rows = np.arange(n)
    a4 = params.a[3]
    travel = -a4 * q[k_l, 3, rows] - a4 * q[k_r, 3, rows]
    if not np.any(travel):
        return None
    pk, _ = geo.take(np.arange(4)[None]).at(pitch)            # (3, N, 4) in O_0R
    return np.asarray(travel / (pk[2, rows, k_r] - pk[2, rows, k_l]))


def wheel_clearance_soa(params: RoverParams, q: np.ndarray, h: np.ndarray, bz: np.ndarray,
                        attitude: np.ndarray) -> np.ndarray:
    """Clearance (4, N) of each wheel's contact point above its ground (m, >= 0; 0 for the lowest)
    for a given thesis attitude [psi, phi, theta] (3, N) of the platform, the platform height
    fitted so that the rover rests on its lowest contact relative to its ground. The heading is
    removed first, as the model does (the contact points are those the model computes)."""
    from rover_stability.model.attitude import remove_heading_thesis
    att, A, _ = remove_heading_thesis(np.asarray(attitude, dtype=float))
    _, o, _, _ = frames_soa(params, q, bz, att[2], A, centres=False)
    height = o[0, :, 4] - h                                   # (4, N)
    return height - height.min(axis=0)


def wheel_clearance(params: RoverParams, joint_position: np.ndarray, ground_height: np.ndarray,
                    slope_longitudinal: np.ndarray, attitude: np.ndarray | None = None, *,
                    contact_hint: np.ndarray | None = None) -> np.ndarray:
    """Clearance of each wheel above its ground (N, 4), m, physical order RF, RR, LF, LR, from
    ModelInput-shaped arrays (joints (N, 12) in frames.JOINTS order, per-wheel (N, 4)):
    with `attitude` (N, 3) [roll, pitch, yaw] (REP 103, e.g. from the IMU) the platform height is
    fitted so that the rover rests on its lowest contact relative to its ground
    (`wheel_clearance_soa`); with None the rest pose's (`rest_pose_soa`: three or four wheels at 0;
    AttitudeError when there is none; contact_hint (N, 4) uint8 breaks the choice between
    equilibria as the model's kinematic attitude does)."""
    q = joints_to_thesis_legs(np.asarray(joint_position, dtype=float)).transpose(1, 2, 0)
    h = wheels_from_physical(np.asarray(ground_height, dtype=float)).T
    bz = wheels_from_physical(np.asarray(slope_longitudinal, dtype=float)).T
    if attitude is None:
        hint = None if contact_hint is None else wheels_from_physical(np.asarray(contact_hint)).T
        clearance = rest_pose_soa(params, q, h, bz, hint=hint)[3]
    else:
        clearance = wheel_clearance_soa(params, q, h, bz, attitude_from_rep(np.asarray(attitude, dtype=float)).T)
    return np.ascontiguousarray(wheels_to_physical(clearance.T))


def contact_clearance(contact_height: np.ndarray, ground_height: np.ndarray) -> np.ndarray:
    """Clearance (N, 4) of contact points at heights contact_height (N, 4) (m, up, relative to the
    platform centre, e.g. ModelOutput.contact_points[..., 2]) above their ground (N, 4), the
    platform height fitted so that the lowest contact relative to its ground touches it: the same
    as `wheel_clearance` for the attitude the contact points were computed at, in three numpy
    operations (no kinematics)."""
    d = np.asarray(contact_height, dtype=float) - np.asarray(ground_height, dtype=float)
    return d - d.min(axis=-1, keepdims=True)


def lifted_wheels(clearance: np.ndarray, tolerance: float) -> np.ndarray:
    """(..., 4) bool: the wheels whose clearance (..., 4) exceeds `tolerance` (m): off the ground."""
    return np.asarray(clearance) > tolerance
