"""The input stage's compiled array code (numba): each step written once over n rows, with its
state carried explicitly between calls (the ``zi`` pattern of scipy.signal.lfilter: the node
calls it with one message, evaluate, pipeline/batch.py, with a whole recording, and both give
the same bits: test_input_kernel checks n at once against one at a time, tolerance 0).

* :func:`stamp_refused`: the stamp guard's rule (every input's); :func:`guard_rows` the guard of
  a buffered input over a recording;
* :func:`joint_rows`: a joint state's stamp guard, its finiteness check and the joint-
  acceleration filter (estimation.joint_accelerations states the filter);
* :func:`imu_rows`: a REP 145 IMU sample's checks, its mounting (model/imu_mounting.py), the
  heading frame (model/attitude.remove_heading, rotate_about_vertical, in scalar code), the
  angular acceleration (backward difference of omega_world) and the lever arm;
* :func:`terrain_rows`: a TerrainContact's finiteness and contact-hint checks;
* :func:`select_rows`: the selection at a cycle's stamp: the latest sample stamped at or before
  it, within its timeout, or the reason why not (:func:`select_received`: the same, each cycle
  among the samples it had received: a recording in arrival order).

Each writes a status code per row (the ``*_OK`` ... constants below); input_stage.py words the
reasons from them (the one wording, pipeline/reasons.py). The plain numpy oracles are in
pipeline/reference/estimators.py (imu_in_heading_frame_numpy, the per-sample estimators) and
model/imu_mounting.py (rotate_sample, remove_lever_arm). No ROS, no allocation in the loops.
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np

from rover_stability.model.kernel import _JIT

# --- joint states ----------------------------------------------------------------------------
#: joint_rows' row layout (floats): mapped position 0:12, velocity 12:24 (rad, rad/s, frames.JOINTS
#: order), out: acceleration 24:36 (rad/s^2, NaN when none) and the gap 36 (s, NaN: a first sample)
JOINT_COLUMNS = 37
J_POSITION, J_VELOCITY, J_ACCELERATION, J_GAP = 0, 12, 24, 36
#: joint_rows' status (meta[:, 0]): in: OK or PRE_REFUSED (a reason found in Python: names,
#: sizes, not numeric); out: one of these, meta[:, 1] its value (the last accepted stamp, ns; the
#: joint index of a non-finite value)
JOINT_OK, JOINT_PRE_REFUSED, JOINT_BACKWARDS, JOINT_POSITION_NOT_FINITE, JOINT_VELOCITY_NOT_FINITE, \
    JOINT_PENDING = range(6)
#: joint_rows' state: ints (3,) [has a last sample, its stamp ns, has an acceleration],
#: floats (2, 12) [last velocity, last acceleration]
JOINT_STATE_INTS, JOINT_STATE_FLOATS = 3, (2, 12)


@nb.njit(**_JIT)
def stamp_refused(stamp_ns: int, has_last: bool, last_ns: int) -> bool:
    """The stamp guard's rule, the one for every input (the node's input_stage.StampGuard per
    message, joint_rows, guard_rows): a stamp not after the last accepted one (last_ns, when
    has_last) of the same input is refused."""
    return has_last and not stamp_ns > last_ns


@nb.njit(**_JIT)
def guard_rows(stamps: np.ndarray, state: np.ndarray, buffered: np.ndarray, refused: np.ndarray) -> None:
    """The stamp guard of a buffered input (IMU, terrain) over m samples in arrival order: stamps
    (m,) int64 ns; state (2,) int64 [has a last accepted stamp, that stamp], advanced in place;
    out: refused (m,) bool (stamp_refused) and buffered (m,) int64, the stamp each sample holds
    in the input's buffer: its own, or for a refused one the last accepted stamp (where the node
    records the refusal, input_stage.InputStage._refuse_backwards). Every sample the guard passes
    is accepted, a bad one too (it holds its place in time)."""
    for i in range(stamps.shape[0]):
        ns = stamps[i]
        if stamp_refused(ns, state[0] == 1, state[1]):
            refused[i] = True
            buffered[i] = state[1]
        else:
            refused[i] = False
            buffered[i] = ns
            state[0] = 1
            state[1] = ns


@nb.njit(**_JIT)
def _first_not_finite(rows: np.ndarray, i: int, start: int, count: int) -> int:
    """The first k < count with rows[i, start + k] not finite, or -1."""
    for k in range(count):
        if not math.isfinite(rows[i, start + k]):
            return k
    return -1


@nb.njit(**_JIT)
def joint_rows(stamps: np.ndarray, rows: np.ndarray, meta: np.ndarray, state_i: np.ndarray, state_f: np.ndarray,
               time_constant: float, max_gap: float) -> None:
    """m joint states in arrival order: stamps (m,) int64 ns; rows (m, JOINT_COLUMNS) float64;
    meta (m, 2) int64 (status in and out, its value); state_i, state_f updated in place.

    Per row, in the node's order: a stamp not after the last accepted one is BACKWARDS (the stamp
    guard); a PRE_REFUSED row stays refused; a non-finite position, then velocity, is refused
    (the first joint); an accepted row runs the filter (estimation.joint_accelerations) and is OK,
    or PENDING without an acceleration (the first sample, or the first after a gap > max_gap,
    which resets the filter; the gap in rows[:, J_GAP])."""
    tau = time_constant
    for i in range(stamps.shape[0]):
        ns = stamps[i]
        rows[i, J_GAP] = np.nan
        for k in range(12):
            rows[i, J_ACCELERATION + k] = np.nan
        if stamp_refused(ns, state_i[0] == 1, state_i[1]):
            meta[i, 0] = JOINT_BACKWARDS
            meta[i, 1] = state_i[1]
            continue
        if meta[i, 0] != JOINT_OK:
            meta[i, 0] = JOINT_PRE_REFUSED
            continue
        bad = _first_not_finite(rows, i, J_POSITION, 12)
        if bad >= 0:
            meta[i, 0] = JOINT_POSITION_NOT_FINITE
            meta[i, 1] = bad
            continue
        bad = _first_not_finite(rows, i, J_VELOCITY, 12)
        if bad >= 0:
            meta[i, 0] = JOINT_VELOCITY_NOT_FINITE
            meta[i, 1] = bad
            continue
        meta[i, 0] = JOINT_PENDING
        if state_i[0] == 1:
            dt = float(ns - state_i[1]) * 1e-9                  # stamps.seconds
            if dt > max_gap:
                rows[i, J_GAP] = dt
                state_i[2] = 0
            else:
                gain = dt / (tau + dt)
                filtered = tau > 0.0 and state_i[2] == 1
                for k in range(12):
                    raw = (rows[i, J_VELOCITY + k] - state_f[0, k]) / dt
                    a = state_f[1, k] + gain * (raw - state_f[1, k]) if filtered else raw
                    state_f[1, k] = a
                    rows[i, J_ACCELERATION + k] = a
                state_i[2] = 1
                meta[i, 0] = JOINT_OK
        state_i[0] = 1
        state_i[1] = ns
        for k in range(12):
            state_f[0, k] = rows[i, J_VELOCITY + k]


# --- imu -------------------------------------------------------------------------------------
#: imu_rows' raw row (floats): orientation x, y, z, w 0:4, angular velocity 4:7 (rad/s), specific
#: force 7:10 (m/s^2), both in the IMU frame, orientation_covariance[0] 10
IMU_RAW_COLUMNS = 11
#: imu_rows' constants (imu_constants): gravity (m/s^2), the quaternion's unit tolerance, max_gap
#: (s), mounted (1.0: not the identity), lever arm (1.0: not at the centre), R_PI row-major 5:14,
#: q_PI^-1 (x, y, z, w) 14:18, the lever arm r 18:21 (m, platform frame)
IMU_CONSTANTS = 21
#: imu_rows' output row: attitude [roll, pitch, yaw = 0] 0:3 (rad), angular velocity 3:6 (rad/s)
#: and linear acceleration without gravity at the platform centre 6:9 (m/s^2), both in the
#: heading frame, angular acceleration 9:12 (rad/s^2, heading frame), heading 12 (rad), the world
#: angular velocity 13:16 (rad/s), |q| 16 (after the mounting), rotation body -> heading frame
#: row-major 17:26
IMU_COLUMNS = 26
I_ATTITUDE, I_ANGULAR_VELOCITY, I_LINEAR_ACCELERATION, I_ANGULAR_ACCELERATION = 0, 3, 6, 9
I_HEADING, I_ANGULAR_VELOCITY_WORLD, I_NORM, I_ROTATION = 12, 13, 16, 17
#: imu_rows' status, in the order of the checks
IMU_OK, IMU_NO_ORIENTATION, IMU_ANGULAR_VELOCITY_NOT_FINITE, IMU_LINEAR_ACCELERATION_NOT_FINITE, \
    IMU_QUATERNION_NOT_FINITE, IMU_QUATERNION_ZERO, IMU_QUATERNION_NOT_UNIT = range(7)
#: imu_rows' state: ints (2,) [has a last good sample, its stamp ns], floats (3,) its omega_world


@nb.njit(**_JIT)
def imu_rows(stamps: np.ndarray, raw: np.ndarray, par: np.ndarray, state_i: np.ndarray, state_f: np.ndarray,
             out: np.ndarray, status: np.ndarray) -> None:
    """m IMU samples in order (stamps (m,) int64 ns after the stamp guard; raw (m, IMU_RAW_COLUMNS);
    par (IMU_CONSTANTS,)) into out (m, IMU_COLUMNS) and status (m,) int64; state_i, state_f
    (the angular-acceleration estimate's) updated in place by the good samples only.

    Checks: orientation_covariance[0] == -1 (no orientation), angular velocity, then specific
    force not finite; the mounting (orientation q_WI (x) q_PI^-1, vectors R_PI v); the quaternion
    not finite, zero (|q| < 1e-12) or not unit (| |q| - 1 | > tolerance; |q| in out[:, I_NORM]).
    Then R = R(q / |q|) (attitude.quaternion_to_rotation_rep), omega_world = R omega,
    a_world = R f + (0, 0, -g), the heading psi = atan2(R01, R11) and Rh = Rz(psi) R
    (attitude.remove_heading), the attitude from Rh (attitude.rotation_rep_to_rep_attitude_one),
    the vectors turned by psi (rotate_about_vertical); the angular acceleration: the backward
    difference of omega_world over consecutive good samples turned by this sample's psi, zero
    for the first and after a gap > max_gap; with a lever arm r: the specific force at the
    centre, a - alpha x r_h - omega x (omega x r_h), r_h = Rh r (imu_mounting.remove_lever_arm)."""
    g, tol, max_gap, mounted, lever = par[0], par[1], par[2], par[3] != 0.0, par[4] != 0.0
    for i in range(stamps.shape[0]):
        x, y, z, w = raw[i, 0], raw[i, 1], raw[i, 2], raw[i, 3]
        wx, wy, wz = raw[i, 4], raw[i, 5], raw[i, 6]
        fx, fy, fz = raw[i, 7], raw[i, 8], raw[i, 9]
        out[i, I_NORM] = np.nan
        if raw[i, 10] == -1.0:
            status[i] = IMU_NO_ORIENTATION
            continue
        if not (math.isfinite(wx) and math.isfinite(wy) and math.isfinite(wz)):
            status[i] = IMU_ANGULAR_VELOCITY_NOT_FINITE
            continue
        if not (math.isfinite(fx) and math.isfinite(fy) and math.isfinite(fz)):
            status[i] = IMU_LINEAR_ACCELERATION_NOT_FINITE
            continue
        if mounted:                     # imu_mounting.rotate_sample: q_WP = q_WI (x) q_PI^-1, R_PI v
            bx, by, bz, bw = par[14], par[15], par[16], par[17]
            x, y, z, w = (w * bx + x * bw + y * bz - z * by, w * by - x * bz + y * bw + z * bx,
                          w * bz + x * by - y * bx + z * bw, w * bw - x * bx - y * by - z * bz)
            wx, wy, wz = (par[5] * wx + par[6] * wy + par[7] * wz, par[8] * wx + par[9] * wy + par[10] * wz,
                          par[11] * wx + par[12] * wy + par[13] * wz)
            fx, fy, fz = (par[5] * fx + par[6] * fy + par[7] * fz, par[8] * fx + par[9] * fy + par[10] * fz,
                          par[11] * fx + par[12] * fy + par[13] * fz)
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z) and math.isfinite(w)):
            status[i] = IMU_QUATERNION_NOT_FINITE
            continue
        norm = math.sqrt(x * x + y * y + z * z + w * w)
        out[i, I_NORM] = norm
        if norm < 1e-12:
            status[i] = IMU_QUATERNION_ZERO
            continue
        if abs(norm - 1.0) > tol:
            status[i] = IMU_QUATERNION_NOT_UNIT
            continue
        x, y, z, w = x / norm, y / norm, z / norm, w / norm
        r00, r01, r02 = 1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)
        r10, r11, r12 = 2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)
        r20, r21, r22 = 2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)
        ox, oy, oz = r00 * wx + r01 * wy + r02 * wz, r10 * wx + r11 * wy + r12 * wz, r20 * wx + r21 * wy + r22 * wz
        ax, ay, az = r00 * fx + r01 * fy + r02 * fz, r10 * fx + r11 * fy + r12 * fz, r20 * fx + r21 * fy + r22 * fz
        az = az + (-g)
        psi = math.atan2(r01, r11)                               # attitude.heading
        c, s = math.cos(psi), math.sin(psi)
        h00, h01, h02 = c * r00 - s * r10, c * r01 - s * r11, c * r02 - s * r12
        h10, h11, h12 = s * r00 + c * r10, s * r01 + c * r11, s * r02 + c * r12
        h20, h21, h22 = r20, r21, r22
        out[i, I_ATTITUDE] = math.atan2(-h12, h22)               # roll
        out[i, I_ATTITUDE + 1] = math.atan2(h02, math.hypot(h22, h12))
        out[i, I_ATTITUDE + 2] = math.atan2(-h01, h00)
        vx, vy, vz = c * ox - s * oy, s * ox + c * oy, oz
        lx, ly, lz = c * ax - s * ay, s * ax + c * ay, az
        alx, aly, alz = 0.0, 0.0, 0.0
        ns = stamps[i]
        if state_i[0] == 1:
            dt = float(ns - state_i[1]) * 1e-9
            if not dt > max_gap:
                dx, dy, dz = (ox - state_f[0]) / dt, (oy - state_f[1]) / dt, (oz - state_f[2]) / dt
                alx, aly, alz = c * dx - s * dy, s * dx + c * dy, dz
        state_i[0] = 1
        state_i[1] = ns
        state_f[0], state_f[1], state_f[2] = ox, oy, oz
        if lever:                       # imu_mounting.remove_lever_arm with r_h = Rh r
            rx = h00 * par[18] + h01 * par[19] + h02 * par[20]
            ry = h10 * par[18] + h11 * par[19] + h12 * par[20]
            rz = h20 * par[18] + h21 * par[19] + h22 * par[20]
            c1x, c1y, c1z = aly * rz - alz * ry, alz * rx - alx * rz, alx * ry - aly * rx
            ux, uy, uz = vy * rz - vz * ry, vz * rx - vx * rz, vx * ry - vy * rx
            c2x, c2y, c2z = vy * uz - vz * uy, vz * ux - vx * uz, vx * uy - vy * ux
            lx, ly, lz = (lx - c1x) - c2x, (ly - c1y) - c2y, (lz - c1z) - c2z
        out[i, I_ANGULAR_VELOCITY], out[i, I_ANGULAR_VELOCITY + 1], out[i, I_ANGULAR_VELOCITY + 2] = vx, vy, vz
        out[i, I_LINEAR_ACCELERATION], out[i, I_LINEAR_ACCELERATION + 1], out[i, I_LINEAR_ACCELERATION + 2] = \
            lx, ly, lz
        out[i, I_ANGULAR_ACCELERATION], out[i, I_ANGULAR_ACCELERATION + 1], out[i, I_ANGULAR_ACCELERATION + 2] = \
            alx, aly, alz
        out[i, I_HEADING] = psi
        out[i, I_ANGULAR_VELOCITY_WORLD], out[i, I_ANGULAR_VELOCITY_WORLD + 1], \
            out[i, I_ANGULAR_VELOCITY_WORLD + 2] = ox, oy, oz
        out[i, I_ROTATION], out[i, I_ROTATION + 1], out[i, I_ROTATION + 2] = h00, h01, h02
        out[i, I_ROTATION + 3], out[i, I_ROTATION + 4], out[i, I_ROTATION + 5] = h10, h11, h12
        out[i, I_ROTATION + 6], out[i, I_ROTATION + 7], out[i, I_ROTATION + 8] = h20, h21, h22
        status[i] = IMU_OK


# --- terrain ---------------------------------------------------------------------------------
#: terrain_rows' status (status[:, 0]; status[:, 1] the field: 0 ground_height, 1
#: slope_longitudinal, 2 slope_lateral, 3 contact_hint; status[:, 2] the wheel, physical order)
TERRAIN_OK, TERRAIN_NOT_FINITE, TERRAIN_BAD_HINT = range(3)


@nb.njit(**_JIT)
def terrain_rows(rows: np.ndarray, status: np.ndarray) -> None:
    """m TerrainContact samples: rows (m, 4 fields, 4 wheels) float64 (ground_height,
    slope_longitudinal, slope_lateral, contact_hint; wheels RF, RR, LF, LR) -> status (m, 3)
    int64: the first non-finite value, field by field, wheel by wheel (a hint's finiteness
    checked before its value), else the first hint not 0, 1 or 2, else OK."""
    for i in range(rows.shape[0]):
        status[i, 0], status[i, 1], status[i, 2] = TERRAIN_OK, 0, 0
        for f in range(4):
            bad = -1
            for wl in range(4):
                if not math.isfinite(rows[i, f, wl]):
                    status[i, 0], status[i, 1], status[i, 2] = TERRAIN_NOT_FINITE, f, wl
                    bad = wl
                    break
            if bad >= 0:
                break
            if f == 3:
                for wl in range(4):
                    h = rows[i, 3, wl]
                    if not (h == 0.0 or h == 1.0 or h == 2.0):
                        status[i, 0], status[i, 1], status[i, 2] = TERRAIN_BAD_HINT, 3, wl
                        break


# --- selection -------------------------------------------------------------------------------
#: select_rows' status (out[:, 1]); out[:, 0] the selected row (-1: none)
SELECT_OK, SELECT_MISSING, SELECT_NOT_BEFORE, SELECT_STALE, SELECT_REFUSED = range(5)


@nb.njit(**_JIT)
def _select_one(sample_ns: np.ndarray, usable: np.ndarray, lo: int, hi: int, t: int, timeout: float,
                stamp_order: bool, out: np.ndarray, age: np.ndarray, i: int) -> None:
    """select_rows' selection of cycle i at stamp t among the samples lo <= j < hi."""
    a, b = lo, hi                       # bisect_right
    while a < b:
        mid = (a + b) // 2
        if t < sample_ns[mid]:
            b = mid
        else:
            a = mid + 1
    j = a - 1
    age[i] = np.nan
    if j < lo:
        out[i, 0] = -1
        out[i, 1] = SELECT_MISSING if (hi == lo or stamp_order) else SELECT_NOT_BEFORE
        return
    out[i, 0] = j
    seconds = float(t - sample_ns[j]) * 1e-9
    age[i] = seconds
    if seconds > timeout:
        out[i, 1] = SELECT_STALE
    elif not usable[j]:
        out[i, 1] = SELECT_REFUSED
    else:
        out[i, 1] = SELECT_OK


@nb.njit(**_JIT)
def select_rows(sample_ns: np.ndarray, usable: np.ndarray, lo: int, hi: int, t_ns: np.ndarray, timeout: float,
                stamp_order: bool, out: np.ndarray, age: np.ndarray) -> None:
    """The selection of n cycles at stamps t_ns (n,) int64 among the samples lo <= j < hi of
    sample_ns (int64, non-decreasing there) and usable (bool: not refused): the latest sample
    stamped <= t (out[:, 0], -1 none) and the status (out[:, 1]): MISSING (no sample received: none at all, or, with
    stamp_order, none at or before t: samples then arrive in stamp order, so a cycle has received
    exactly those stamped at or before it), NOT_BEFORE (none at or before t), STALE (its age
    (t - stamp) * 1e-9 s in age (n,) above timeout s), REFUSED (the sample was refused), OK."""
    for i in range(t_ns.shape[0]):
        _select_one(sample_ns, usable, lo, hi, t_ns[i], timeout, stamp_order, out, age, i)


@nb.njit(**_JIT)
def select_received(sample_ns: np.ndarray, usable: np.ndarray, lo: np.ndarray, hi: np.ndarray, t_ns: np.ndarray,
                    timeout: float, out: np.ndarray, age: np.ndarray) -> None:
    """select_rows of each cycle i among the samples it has received, lo[i] <= j < hi[i] ((n,)
    int64 each: a buffer's window when the cycle ran; sample_ns non-decreasing): a recording's
    cycles in arrival order (pipeline/batch), each as the node's buffer holds the samples then."""
    for i in range(t_ns.shape[0]):
        _select_one(sample_ns, usable, lo[i], hi[i], t_ns[i], timeout, False, out, age, i)


def warm() -> None:
    """Compile (or load from the cache) every function of this module for its argument types
    (model/kernel_cache.warm calls it, so `make setup` fills the cache)."""
    stamp_refused(0, False, 0)
    guard_rows(np.zeros(2, np.int64), np.zeros(2, np.int64), np.empty(2, np.int64), np.empty(2, np.bool_))
    joint_rows(np.zeros(2, np.int64), np.zeros((2, JOINT_COLUMNS)), np.zeros((2, 2), np.int64),
               np.zeros(JOINT_STATE_INTS, np.int64), np.zeros(JOINT_STATE_FLOATS), 0.0, 0.5)
    raw = np.zeros((2, IMU_RAW_COLUMNS))
    raw[:, 3] = 1.0
    imu_rows(np.arange(2, dtype=np.int64), raw, np.zeros(IMU_CONSTANTS), np.zeros(2, np.int64), np.zeros(3),
             np.empty((2, IMU_COLUMNS)), np.empty(2, np.int64))
    terrain_rows(np.zeros((2, 4, 4)), np.empty((2, 3), np.int64))
    select_rows(np.zeros(2, np.int64), np.ones(2, np.bool_), 0, 2, np.zeros(1, np.int64), 0.1, False,
                np.empty((1, 2), np.int64), np.empty(1))
    select_received(np.zeros(2, np.int64), np.ones(2, np.bool_), np.zeros(1, np.int64), np.full(1, 2, np.int64),
                    np.zeros(1, np.int64), 0.1, np.empty((1, 2), np.int64), np.empty(1))
