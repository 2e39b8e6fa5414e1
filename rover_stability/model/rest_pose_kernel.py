"""The kinematic attitude compiled with numba: `rest_pose.kinematic_attitude_soa` sample by sample.

`kinematic_attitude_rows` computes, for each sample of a ModelInput without attitude, what
rest_pose.kinematic_attitude_soa computes for it: the legs' geometry at pitch 0
(kinematics.frames_soa with the identity as A_U_OR, rest_pose._LegGeometry), per candidate triple
the closed form on the upper branch and Newton's method (rest_pose._upper_branch, _heights,
_rest_pose), the qualifying poses and the choice between them (static equilibrium, the wheels
hinted NO_CONTACT rested on, the lowest centre of mass, the first triple), then the odometry yaw
(eqs 2.59-2.60) composed with the tilt. The numpy functions stay the reference; the two agree to
rounding (1e-12 rad, test_kernel.py), not bit for bit: the vectorised path's trigonometric
functions are numpy's, these are libm's.

It works on the ModelInput's own arrays (sample-first, frames.JOINTS, physical wheel order) and
returns the attitude as ModelInput.attitude holds it (REP 103 [roll, pitch, yaw], rad), which is
what the model's kernel (kernel.py) takes, so that `RoverModel.step` with the kinematic attitude
costs one more compiled call instead of the numpy path's ~0.8 ms (rover_model._kernel_input).
Where the numpy function would raise (AttitudeError: no qualifying pose), or an input is not
finite, the sample's status is not 0 and the caller runs the numpy path, which raises the error
of today.

Every tolerance and the rover's numbers are arguments (`SETTINGS`, built here from rest_pose.py's
constants, and RoverModel's KernelParams), never globals of another module: numba's cache checks
this file only. The code is cached beside this module like the kernel's
(kernel_cache.remove_cached_kernels removes both).
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np

from rover_stability.model import rest_pose as rp
from rover_stability.model.kernel import _JIT, _JIT_NO_NRT

#: rest_pose.py's settings in the order `_rest_pose_one` reads them (one array argument).
SETTINGS: np.ndarray = np.array([
    rp.RESIDUAL_TOL, rp.CLEARANCE_TOL, float(rp.MAX_ITERATIONS), rp.MAX_STEP, float(rp.FIXED_POINT_STEPS),
    rp.MAX_TILT, rp.STEP_TOL, rp.EQUILIBRIUM_TOL, rp._NOT_AT_REST, rp._ON_HINTED_OFF, rp.DETERMINANT_TOL,
    rp.NORMAL_TOL, float(rp.HINT_NO_CONTACT)])
_RESIDUAL, _CLEARANCE, _ITERATIONS, _STEP, _FIXED, _TILT, _STEP_TOL, _EQUILIBRIUM, _NOT_AT_REST, _ON_OFF, \
    _DET, _NORMAL, _NO_CONTACT = range(13)

#: Status of a sample (0: computed; otherwise the numpy path must run and raise).
STATUS_OK, STATUS_INPUT, STATUS_NO_POSE = 0, 1, 2


@nb.njit(**_JIT_NO_NRT)
def _geometry(q: np.ndarray, bz: np.ndarray, dh: np.ndarray, leg_sign: np.ndarray, rc: np.ndarray,
              masses: np.ndarray, total_mass: float, R: np.ndarray, o: np.ndarray, com: np.ndarray,
              local: np.ndarray, b: np.ndarray, v1: np.ndarray, v2: np.ndarray, c: np.ndarray) -> None:
    """rest_pose._LegGeometry of one sample: q (4 legs, 4 joints), bz (4,) -> b, v1, v2 (4 wheels,
    3) (the contact point at pitch t is b + cos(t) v1 + sin(t) v2, rest_pose._Contacts) and the
    centre of mass c (3,) in O_0R at pitch 0. R (4, 5, 3, 3), o, com (4, 5, 3), local (3, 3):
    scratch (kinematics.frames_soa with A_U_OR the identity)."""
    a4 = dh[1, 3]
    for l in range(4):
        for r in range(3):
            o[l, 0, r] = 0.0
            for k in range(3):
                R[l, 0, r, k] = 0.0
        R[l, 0, 0, 0], R[l, 0, 1, 1], R[l, 0, 2, 2] = 1.0, leg_sign[l], leg_sign[l]
        for j in range(4):
            theta = q[l, j] + dh[0, j] if j < 3 else (-q[l, 0] - q[l, 2]) + leg_sign[l] * bz[l]
            ct, st = math.cos(theta), math.sin(theta)
            ca, sa = dh[3, j], dh[4, j]
            local[0, 0], local[0, 1], local[0, 2] = ct, st * -ca, st * sa
            local[1, 0], local[1, 1], local[1, 2] = st, ct * ca, ct * -sa
            local[2, 0], local[2, 1], local[2, 2] = 0.0, sa, ca
            for r in range(3):
                for k in range(3):
                    R[l, j + 1, r, k] = (R[l, j, r, 0] * local[0, k] + R[l, j, r, 1] * local[1, k]) \
                        + R[l, j, r, 2] * local[2, k]
            for r in range(3):
                o[l, j + 1, r] = o[l, j, r] + (R[l, j + 1, r, 0] * dh[1, j] + R[l, j, r, 2] * dh[2, j])
        for j in range(5):
            for r in range(3):
                com[l, j, r] = o[l, j, r] + ((R[l, j, r, 0] * rc[j, 0] + R[l, j, r, 1] * rc[j, 1])
                                             + R[l, j, r, 2] * rc[j, 2])
        t4 = (-q[l, 0] - q[l, 2]) + leg_sign[l] * bz[l]
        c0, s0 = math.cos(t4), math.sin(t4)
        for r in range(3):
            x3, y3 = R[l, 3, r, 0], R[l, 3, r, 1]
            b[l, r] = o[l, 3, r] + dh[2, 3] * R[l, 3, r, 2]
            v1[l, r] = a4 * (c0 * x3 + s0 * y3)
            v2[l, r] = (a4 * leg_sign[l]) * (s0 * x3 - c0 * y3)
    # kinematics.centre_of_mass_soa: shared links once (from the front legs 0 and 2)
    for r in range(3):
        total = masses[0] * com[0, 0, r]
        for front in (0, 2):
            total = total + masses[1] * com[front, 1, r] + masses[2] * com[front, 2, r]
        w0 = masses[3] * com[0, 3, r] + masses[4] * com[0, 4, r]
        w1 = masses[3] * com[1, 3, r] + masses[4] * com[1, 4, r]
        w2 = masses[3] * com[2, 3, r] + masses[4] * com[2, 4, r]
        w3 = masses[3] * com[3, 3, r] + masses[4] * com[3, 4, r]
        c[r] = (total + (((w0 + w1) + w2) + w3)) / total_mass


@nb.njit(**_JIT_NO_NRT)
def _point(b: np.ndarray, v1: np.ndarray, v2: np.ndarray, w: int, cp: float, sp: float, p: np.ndarray,
           dp: np.ndarray) -> None:
    """rest_pose._Contacts.at for wheel w at a pitch with cosine cp and sine sp: p, dp / dpitch (3,)."""
    for r in range(3):
        p[r] = (b[w, r] + cp * v1[w, r]) + sp * v2[w, r]
        dp[r] = cp * v2[w, r] - sp * v1[w, r]


@nb.njit(**_JIT_NO_NRT)
def _rest_pose_one(h: np.ndarray, hint: np.ndarray, b: np.ndarray, v1: np.ndarray, v2: np.ndarray,
                   com: np.ndarray, tol: np.ndarray, p: np.ndarray, dp: np.ndarray, hh: np.ndarray,
                   out: np.ndarray) -> bool:
    """rest_pose._rest_pose of one sample from its geometry (`_geometry`), ground heights h (4,)
    and hints (4,) (thesis order): out[:] = roll, pitch of the chosen pose; False when no
    candidate qualifies. p, dp (4, 3) (contact points and their pitch derivatives), hh (3, 3)
    (heights, d / droll, d / dpitch of a triple): scratch."""
    best_score, best_roll, best_pitch = math.inf, 0.0, 0.0
    found = False
    for k in range(4):
        t0, t1, t2 = (1, 2, 3) if k == 0 else ((0, 2, 3) if k == 1 else ((0, 1, 3) if k == 2 else (0, 1, 2)))
        dh0, dh1 = h[t1] - h[t0], h[t2] - h[t0]
        # the closed form on the upper branch (rest_pose._upper_branch), FIXED_POINT_STEPS times
        pitch, roll, exists = 0.0, 0.0, False
        for _ in range(int(tol[_FIXED])):
            cp, sp = math.cos(pitch), math.sin(pitch)
            _point(b, v1, v2, t0, cp, sp, p[0], dp[0])
            _point(b, v1, v2, t1, cp, sp, p[1], dp[1])
            _point(b, v1, v2, t2, cp, sp, p[2], dp[2])
            e10, e11, e12 = p[1, 0] - p[0, 0], p[1, 1] - p[0, 1], p[1, 2] - p[0, 2]
            e20, e21, e22 = p[2, 0] - p[0, 0], p[2, 1] - p[0, 1], p[2, 2] - p[0, 2]
            g11 = (e10 * e10 + e11 * e11) + e12 * e12
            g12 = (e10 * e20 + e11 * e21) + e12 * e22
            g22 = (e20 * e20 + e21 * e21) + e22 * e22
            det = g11 * g22 - g12 * g12
            safe = det if det > 0 else 1.0
            ca = (g22 * dh0 - g12 * dh1) / safe
            cb = (g11 * dh1 - g12 * dh0) / safe
            u0, u1, u2 = ca * e10 + cb * e20, ca * e11 + cb * e21, ca * e12 + cb * e22
            n0, n1, n2 = e11 * e22 - e12 * e21, e12 * e20 - e10 * e22, e10 * e21 - e11 * e20
            if n0 < 0:
                n0, n1, n2 = -n0, -n1, -n2
            n_len = math.sqrt((n0 * n0 + n1 * n1) + n2 * n2)
            rest = 1.0 - ((u0 * u0 + u1 * u1) + u2 * u2)
            ok = det > tol[_DET] and rest > 0 and n_len > tol[_NORMAL]
            if ok:
                f = math.sqrt(rest)
                u0, u1, u2 = u0 + f * n0 / n_len, u1 + f * n1 / n_len, u2 + f * n2 / n_len
            roll = math.asin(min(max(u2, -1.0), 1.0))
            pitch = math.atan2(-u1, u0)
            exists = ok and u0 > 0
        # Newton's method with the analytic Jacobian (rest_pose._heights)
        going = exists
        for _ in range(int(tol[_ITERATIONS])):
            if not going:
                break
            cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
            _point(b, v1, v2, t0, cp, sp, p[0], dp[0])
            _point(b, v1, v2, t1, cp, sp, p[1], dp[1])
            _point(b, v1, v2, t2, cp, sp, p[2], dp[2])
            for j in range(3):                           # heights H and their derivatives
                u = cp * p[j, 0] - sp * p[j, 1]
                hh[0, j] = cr * u + sr * p[j, 2]
                hh[1, j] = -sr * u + cr * p[j, 2]
                hh[2, j] = cr * (((-sp * p[j, 0] - cp * p[j, 1]) + cp * dp[j, 0]) - sp * dp[j, 1]) + sr * dp[j, 2]
            res0 = (hh[0, 1] - hh[0, 0]) - dh0
            res1 = (hh[0, 2] - hh[0, 0]) - dh1
            a11, a12 = hh[1, 1] - hh[1, 0], hh[2, 1] - hh[2, 0]
            a21, a22 = hh[1, 2] - hh[1, 0], hh[2, 2] - hh[2, 0]
            det = a11 * a22 - a12 * a21
            if not abs(det) > tol[_DET]:
                exists = False
                break
            d_roll = min(max((a22 * res0 - a12 * res1) / det, -tol[_STEP]), tol[_STEP])
            d_pitch = min(max((a11 * res1 - a21 * res0) / det, -tol[_STEP]), tol[_STEP])
            roll, pitch = roll - d_roll, pitch - d_pitch
            going = (abs(d_roll) > tol[_STEP_TOL] or abs(d_pitch) > tol[_STEP_TOL]) \
                and abs(roll) < tol[_TILT] and abs(pitch) < tol[_TILT]
        # every wheel at the candidate's pose: clearance, qualification, the choice's score
        cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
        for w in range(4):
            _point(b, v1, v2, w, cp, sp, p[w], dp[w])
        z = h[t0] - (cr * (cp * p[t0, 0] - sp * p[t0, 1]) + sr * p[t0, 2])
        residual, fourth, on_off = 0.0, 0.0, 0
        for w in range(4):
            clearance = ((cr * (cp * p[w, 0] - sp * p[w, 1]) + sr * p[w, 2]) + z) - h[w]
            if w == k:
                fourth = clearance
            else:
                residual = max(residual, abs(clearance))
            if hint[w] == tol[_NO_CONTACT] and clearance <= tol[_CLEARANCE]:
                on_off += 1
        qualifies = (exists and residual < tol[_RESIDUAL] and abs(roll) < tol[_TILT] and abs(pitch) < tol[_TILT]
                     and fourth >= -tol[_CLEARANCE] and math.isfinite(fourth))
        if not qualifies:
            continue
        found = True
        com_h = (cr * (cp * com[0] - sp * com[1]) + sr * com[2]) + z
        # rest_pose._horizontal and _in_triangle: the centre of mass over the support triangle
        cy, cz = sp * com[0] + cp * com[1], -sr * (cp * com[0] - sp * com[1]) + cr * com[2]
        above, below = True, True
        for a, bb in ((t0, t1), (t1, t2), (t2, t0)):
            ya, za = sp * p[a, 0] + cp * p[a, 1], -sr * (cp * p[a, 0] - sp * p[a, 1]) + cr * p[a, 2]
            yb, zb = sp * p[bb, 0] + cp * p[bb, 1], -sr * (cp * p[bb, 0] - sp * p[bb, 1]) + cr * p[bb, 2]
            ey, ez = yb - ya, zb - za
            length = math.hypot(ey, ez)
            d = (ey * (cz - za) - ez * (cy - ya)) / (length if length > 0 else 1.0)
            above = above and d >= -tol[_EQUILIBRIUM]
            below = below and d <= tol[_EQUILIBRIUM]
        score = (com_h + (0.0 if (above or below) else tol[_NOT_AT_REST])) + tol[_ON_OFF] * on_off
        if score < best_score:
            best_score, best_roll, best_pitch = score, roll, pitch
    out[0], out[1] = best_roll, best_pitch
    return found


@nb.njit(**_JIT)
def _attitude_rows(joint_position: np.ndarray, ground_height: np.ndarray, slope_longitudinal: np.ndarray,
                   contact_hint: np.ndarray, leg_joints: np.ndarray, wheel_order: np.ndarray,
                   rep_order: np.ndarray, dh: np.ndarray, leg_sign: np.ndarray, rc: np.ndarray,
                   masses: np.ndarray, total_mass: float, tol: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`kinematic_attitude_rows`' compiled body (the arrays as there)."""
    n = joint_position.shape[0]
    att, status = np.empty((n, 3)), np.zeros(n, np.int8)
    q, h, bz, hint = np.empty((4, 4)), np.empty(4), np.empty(4), np.empty(4)
    R, o, com_l, local = np.empty((4, 5, 3, 3)), np.empty((4, 5, 3)), np.empty((4, 5, 3)), np.empty((3, 3))
    b, v1, v2, com, p, dp = np.empty((4, 3)), np.empty((4, 3)), np.empty((4, 3)), np.empty(3), \
        np.empty((4, 3)), np.empty((4, 3))
    pose, thesis, hh = np.empty(2), np.empty(3), np.empty((3, 3))
    a4 = dh[1, 3]
    for i in range(n):
        finite = True
        for l in range(4):
            for j in range(4):
                q[l, j] = joint_position[i, leg_joints[l, j]]
                finite = finite and math.isfinite(q[l, j])
            h[l] = ground_height[i, wheel_order[l]]
            bz[l] = slope_longitudinal[i, wheel_order[l]]
            hint[l] = contact_hint[i, wheel_order[l]]
            finite = finite and math.isfinite(h[l]) and math.isfinite(bz[l])
        if not finite:
            status[i] = STATUS_INPUT
            continue
        _geometry(q, bz, dh, leg_sign, rc, masses, total_mass, R, o, com_l, local, b, v1, v2, com)
        if not _rest_pose_one(h, hint, b, v1, v2, com, tol, p, dp, hh, pose):
            status[i] = STATUS_NO_POSE
            continue
        roll, pitch = pose[0], pose[1]
        # the odometry yaw (rest_pose.kinematic_attitude_soa): the supporting legs K by the hints
        no_contact = tol[_NO_CONTACT]
        k_r = 1 if (hint[0] == no_contact and hint[1] != no_contact) else 0
        k_l = 3 if (hint[2] == no_contact and hint[3] != no_contact) else 2
        travel = -a4 * q[k_l, 3] - a4 * q[k_r, 3]
        thesis[0], thesis[1], thesis[2] = 0.0, roll, pitch
        if travel != 0.0:
            cp, sp = math.cos(pitch), math.sin(pitch)
            zr = (b[k_r, 2] + cp * v1[k_r, 2]) + sp * v2[k_r, 2]
            zl = (b[k_l, 2] + cp * v1[k_l, 2]) + sp * v2[k_l, 2]
            yaw = travel / (zr - zl)
            if yaw != 0.0:
                # rotx(yaw) composed with the tilt roty(roll) rotz(pitch), back to the angles
                cy, sy, cf, sf = math.cos(yaw), math.sin(yaw), math.cos(roll), math.sin(roll)
                r00 = cf * cp
                r10 = cy * sp - sy * (sf * -cp)
                r20 = sy * sp + cy * (sf * -cp)
                r11 = cy * cp - sy * (sf * sp)
                r12 = -sy * cf
                thesis[1] = math.atan2(-r20, r00)
                thesis[2] = math.atan2(r10, math.hypot(r00, r20))
                thesis[0] = math.atan2(-r12, r11)
        for c in range(3):
            att[i, c] = thesis[rep_order[c]]
    return att, status


def kinematic_attitude_rows(joint_position: np.ndarray, ground_height: np.ndarray, slope_longitudinal: np.ndarray,
                            contact_hint: np.ndarray, leg_joints: np.ndarray, wheel_order: np.ndarray,
                            rep_order: np.ndarray, dh: np.ndarray, leg_sign: np.ndarray, rc: np.ndarray,
                            masses: np.ndarray, total_mass: float) -> tuple[np.ndarray, np.ndarray]:
    """The kinematic attitude of N samples: ModelInput arrays joint_position (N, 12) (frames.JOINTS),
    ground_height, slope_longitudinal (N, 4) float64 and contact_hint (N, 4) uint8 (physical order),
    all C-contiguous; the layouts leg_joints (4, 4), wheel_order (4,) (KernelParams) and rep_order
    (3,) (the thesis angle of each REP [roll, pitch, yaw] entry); the rover's dh (5, 4), leg_sign
    (4,), rc (5, 3), masses (5,) and total_mass (KernelParams). Returns the attitude (N, 3) REP 103
    [roll, pitch, yaw] rad and the status (N,) int8 (STATUS_*; where not 0 the attitude is
    undefined and the numpy path must run)."""
    return _attitude_rows(joint_position, ground_height, slope_longitudinal, contact_hint, leg_joints,
                          wheel_order, rep_order, dh, leg_sign, rc, masses, total_mass, SETTINGS)
