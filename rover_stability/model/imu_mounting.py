"""An IMU mounted anywhere on the platform: its sample brought to the platform centre and axes.

The mounting is the pose of the IMU frame I in the platform frame P (base_link: the platform
centre, REP 103), as a URDF joint origin: position r = ``imu_mounting_xyz`` (m, in P) and
R_PI = Rz(yaw) Ry(pitch) Rx(roll) from ``imu_mounting_rpy`` (rad), which maps I coordinates to
P coordinates.

A REP 145 sample (orientation q_WI of I in a gravity-aligned world W, angular velocity ω_I and
specific force f_I in I) becomes the platform's:

* orientation   R_WP = R_WI R_PI^T;
* angular rate  ω_P = R_PI ω_I (a rigid body has one angular velocity);
* specific force at the platform centre  f_P = R_PI f_I − ω̇_P × r − ω_P × (ω_P × r):
  the IMU at r feels a_I = a_P + ω̇ × r + ω × (ω × r) (tangential and centripetal terms of the
  lever arm), and the specific force is a − g, so the lever-arm terms are removed from it.

Rotation (:func:`rotate_sample`) and lever arm (:func:`remove_lever_arm`) are separate because
ω̇ is estimated from consecutive gyro samples (the pipeline's input_kernel.imu_rows) after
the rotation. Pure numpy: the definitions, which the pipeline's compiled IMU step
(pipeline/input_kernel.imu_rows) writes out in scalar code and is tested against.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) (URDF joint origin convention), (3, 3)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def quaternion_to_matrix(xyzw: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) -> rotation matrix (3, 3) (normalised first)."""
    x, y, z, w = np.asarray(xyzw, dtype=float) / np.linalg.norm(xyzw)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def quaternion_product(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a ⊗ b of (x, y, z, w) quaternions: the rotation of a, then of b (R_a R_b)."""
    ax, ay, az, aw = (float(v) for v in a)
    bx, by, bz, bw = (float(v) for v in b)
    return np.array([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz])


def matrix_to_quaternion(R: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) -> unit quaternion (x, y, z, w) with w >= 0 (Shepperd's method)."""
    m = np.asarray(R, dtype=float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = np.array([(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s])
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = np.array([0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s])
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = np.array([(m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s])
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = np.array([(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s])
    q = q / np.linalg.norm(q)
    out: np.ndarray = -q if q[3] < 0 else q
    return out


@dataclass(frozen=True)
class ImuMounting:
    """Pose of the IMU frame in the platform frame: xyz (3,) m, rpy (3,) rad (URDF origin)."""

    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotation: np.ndarray = field(init=False, repr=False, compare=False)
    quaternion: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("xyz", "rpy"):
            v = tuple(float(x) for x in getattr(self, name))
            if len(v) != 3 or not all(math.isfinite(x) for x in v):
                raise ValueError(f"imu_mounting_{name} must be 3 finite numbers, got {getattr(self, name)!r}")
            object.__setattr__(self, name, v)
        R = rpy_matrix(*self.rpy)
        object.__setattr__(self, "rotation", R)                  # R_PI: IMU -> platform
        object.__setattr__(self, "quaternion", matrix_to_quaternion(R))

    @property
    def is_identity(self) -> bool:
        """At the platform centre with the platform's axes (nothing to do)."""
        return self.xyz == (0.0, 0.0, 0.0) and self.rpy == (0.0, 0.0, 0.0)

    @property
    def lever_arm(self) -> np.ndarray:
        """r (3,): the IMU's position in the platform frame (m)."""
        return np.array(self.xyz)


def rotate_sample(mounting: ImuMounting, orientation_xyzw: np.ndarray, angular_velocity_imu: np.ndarray,
                  specific_force_imu: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(platform orientation q_WP (x, y, z, w), ω_P (3,), R_PI f_I (3,)): the sample in platform
    axes; the specific force is still the one at the IMU's position (see remove_lever_arm).
    q_WP = q_WI ⊗ q_PI⁻¹, i.e. R_WP = R_WI R_PI^T."""
    q_pi = mounting.quaternion
    q_ip = np.array([-q_pi[0], -q_pi[1], -q_pi[2], q_pi[3]])
    q_wp = quaternion_product(np.asarray(orientation_xyzw, dtype=float), q_ip)
    R = mounting.rotation
    return q_wp, R @ np.asarray(angular_velocity_imu, dtype=float), R @ np.asarray(specific_force_imu, dtype=float)


def remove_lever_arm(specific_force_at_imu: np.ndarray, angular_velocity: np.ndarray,
                     angular_acceleration: np.ndarray, lever_arm: np.ndarray) -> np.ndarray:
    """Specific force at the platform centre: f − ω̇ × r − ω × (ω × r), every vector in one frame
    (f at the IMU, ω, ω̇ the platform's, r the IMU's position from the centre)."""
    f = np.asarray(specific_force_at_imu, dtype=float)
    w = np.asarray(angular_velocity, dtype=float)
    r = np.asarray(lever_arm, dtype=float)
    return f - np.cross(np.asarray(angular_acceleration, dtype=float), r) - np.cross(w, np.cross(w, r))
