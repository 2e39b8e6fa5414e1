"""Causal input estimators of the stability pipeline (pure numpy, no ROS).

* :func:`joint_accelerations`: joint accelerations from a stamped joint-velocity stream
  (backward difference, optional first-order low-pass);
* :func:`imu_in_heading_frame` and :func:`angular_accelerations`: a REP 145 IMU sample
  expressed in the model's gravity-aligned, heading-following frame (the heading removal is the
  model's, model/attitude.py);

the estimators over k samples with their state passed in and returned (one call per message in
the node, one per recording in evaluate: the same function; plain per-sample reference
versions for the tests in reference/estimators.py);
* :class:`StampedBuffer`: the latest sample at or before a stamp.

Stamps are header stamps in integer nanoseconds (pipeline/stamps.py); durations (dt, gaps,
time constants) are seconds. The model's frame (model.py) is gravity-aligned at
the platform centre with REP 103 axes; its attitude convention is R = Rx(roll) Ry(pitch) Rz(yaw).
"""
from __future__ import annotations

import bisect
from dataclasses import dataclass
from typing import Generic, Optional, TypeVar

import numpy as np

from rover_stability.model import frames as fr
from rover_stability.model.attitude import (
    quaternion_to_rotation_rep,
    quaternion_to_rotation_rep_one,
    remove_heading,
    rotate_about_vertical,
    rotation_rep_to_rep_attitude_one,
    rotation_rep_to_thesis,
    rotation_to_attitude,
)
from rover_stability.model.imu_mounting import ImuMounting, remove_lever_arm, rotate_sample
from rover_stability.pipeline.stamps import ns_from_seconds


@dataclass(frozen=True)
class JointFilterState:
    """The joint-acceleration filter's state between calls: the last accepted stamp (ns) and
    velocity (12,) rad/s, and the last estimate (12,) rad/s^2 (None before the first sample,
    or the first after a reset)."""

    last_ns: Optional[int] = None
    velocity: Optional[np.ndarray] = None
    acceleration: Optional[np.ndarray] = None


def joint_accelerations(stamps_ns: np.ndarray, velocity: np.ndarray, state: JointFilterState, *,
                        time_constant: float, max_gap: float
                        ) -> tuple[np.ndarray, np.ndarray, JointFilterState]:
    """Joint accelerations (rad/s^2) estimated causally from accepted, stamped joint velocities,
    k samples at once with the filter's state passed in and returned (the zi pattern of
    scipy.signal.lfilter: a block gives the same bits as its samples one call each).

    For consecutive samples (t_{k-1}, v_{k-1}), (t_k, v_k), dt = t_k - t_{k-1} (s):

        raw_k = (v_k - v_{k-1}) / dt                      (backward difference)
        a_k   = raw_k                                     if time_constant == 0 or k is the first
        a_k   = a_{k-1} + dt / (tau + dt) * (raw_k - a_{k-1})   otherwise (tau = time_constant)

    The low-pass is the backward-Euler discretisation of tau * da/dt + a = raw, started at the
    first difference, so a constant acceleration (velocity ramp) comes out exactly from the
    first difference on (DC gain 1). Lag: the backward difference is the exact acceleration at the
    interval midpoint (dt/2 late on a smooth signal); the low-pass adds exactly tau on an
    acceleration ramp, so the estimate is a(t - dt/2 - tau); after a step in acceleration it has
    covered 1 - (tau / (tau + dt))^k of the step after k samples.

    The first sample (or the first after a reset) gives no acceleration; a gap dt > max_gap
    resets the filter (that sample starts it again). stamps_ns (k,) int64 increasing and after
    state.last_ns; velocity (k, 12). Returns (acceleration (k, 12), NaN rows where there is none;
    gap (k,) s: where there is none, NaN for a first sample or the gap that reset the filter;
    the state after the last sample). The plain reference: reference/estimators.py."""
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    v_all = np.asarray(velocity, dtype=float)
    k = stamps.shape[0]
    acc = np.full(v_all.shape, np.nan)
    gap = np.full(k, np.nan)
    tau = float(time_constant)
    last, v_prev, a = state.last_ns, state.velocity, state.acceleration
    for j, ns in enumerate(stamps.tolist()):
        v = v_all[j]
        if last is not None and v_prev is not None:
            dt = int(ns - last) * 1e-9                          # stamps.seconds
            if dt > max_gap:
                gap[j] = dt
                last, v_prev, a = ns, v, None
                continue
            raw = (v - v_prev) / dt
            a = raw if tau <= 0.0 or a is None else a + (dt / (tau + dt)) * (raw - a)
            acc[j] = a
        last, v_prev = ns, v
    return acc, gap, JointFilterState(last, None if v_prev is None else np.array(v_prev),
                                      None if a is None else np.array(a))


def mounted_in_platform_axes(mounting: ImuMounting, orientation_xyzw: np.ndarray, angular_velocity_imu: np.ndarray,
                             specific_force_imu: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """m IMU samples (orientations (m, 4), vectors (m, 3)) of a mounted IMU in the platform's
    axes (model/imu_mounting.rotate_sample, one sample per call: the node's bits)."""
    q, w, f = (np.array(a, dtype=float) for a in (orientation_xyzw, angular_velocity_imu, specific_force_imu))
    for j in range(q.shape[0]):
        q[j], w[j], f[j] = rotate_sample(mounting, q[j], w[j], f[j])
    return q, w, f


def at_platform_centre(mounting: ImuMounting, rotation: np.ndarray, linear_acceleration: np.ndarray,
                       angular_velocity: np.ndarray, angular_acceleration: np.ndarray) -> np.ndarray:
    """The heading frame's linear accelerations (m, 3) of m samples of an IMU mounted off the
    platform centre at the centre: the lever arm's terms removed (imu_mounting.remove_lever_arm
    with r = rotation (m, 3, 3) @ the lever arm, one sample per call: the node's bits)."""
    out = np.array(linear_acceleration, dtype=float)
    for j in range(out.shape[0]):
        out[j] = remove_lever_arm(out[j], angular_velocity[j], angular_acceleration[j],
                                  rotation[j] @ mounting.lever_arm)
    return out


@dataclass(frozen=True)
class AngularFilterState:
    """The angular-acceleration estimate's state between calls: the last IMU stamp (ns) and its
    world angular velocity (3,) rad/s (None before the first)."""

    last_ns: Optional[int] = None
    angular_velocity_world: Optional[np.ndarray] = None


def angular_accelerations(stamps_ns: np.ndarray, angular_velocity_world: np.ndarray, heading: np.ndarray,
                          state: AngularFilterState, *, max_gap: float) -> tuple[np.ndarray, AngularFilterState]:
    """Platform angular accelerations (rad/s^2) of m good IMU samples in order: the backward
    difference of omega_world over consecutive IMU stamps, expressed in each sample's heading
    frame (rotate_about_vertical by heading (m,) rad); zero for the first sample and after a gap
    > max_gap (no low-pass: the IMU rate is usually high and its gyro clean). State passed in
    and returned as joint_accelerations' (a block gives its samples' bits). Returns ((m, 3),
    the state after the last sample)."""
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    w = np.asarray(angular_velocity_world, dtype=float).reshape(-1, 3)
    m = stamps.shape[0]
    alpha = np.zeros((m, 3))
    if m == 0:
        return alpha, state
    if state.last_ns is not None and state.angular_velocity_world is not None:
        prev_ns = np.concatenate([[state.last_ns], stamps[:-1]])
        prev_w = np.concatenate([state.angular_velocity_world[None, :], w[:-1]])
        rows = np.arange(m)
    else:
        prev_ns, prev_w, rows = stamps[:-1], w[:-1], np.arange(1, m)
    dt = (stamps[rows] - prev_ns).astype(np.float64) * 1e-9
    d = rotate_about_vertical((w[rows] - prev_w) / dt[:, None], np.asarray(heading, dtype=float).reshape(-1)[rows])
    ok = ~(dt > max_gap)
    alpha[rows[ok]] = d[ok]
    return alpha, AngularFilterState(int(stamps[-1]), np.array(w[-1]))


@dataclass(frozen=True)
class ImuFrameSample:
    """One IMU sample in the model's frame (or m samples: every field with a leading (m,) axis,
    from :func:`imu_in_heading_frame_numpy`).

    rotation: (3, 3) body to heading frame (REP 103); attitude: (3,) [roll, pitch, yaw = 0] (rad)
    in the model's convention; angular_velocity_world: (3,) rad/s in the IMU's world frame (for
    differencing); heading: () rad, the world frame's turn into the heading frame
    (model.attitude.heading); angular_velocity: (3,) rad/s and linear_acceleration: (3,) m/s^2
    without gravity, both in the heading frame.
    """

    rotation: np.ndarray
    attitude: np.ndarray
    angular_velocity_world: np.ndarray
    heading: np.ndarray
    angular_velocity: np.ndarray
    linear_acceleration: np.ndarray


def imu_in_heading_frame(orientation_xyzw: np.ndarray, angular_velocity_body: np.ndarray,
                         specific_force_body: np.ndarray, gravity: float,
                         unit_tolerance: float) -> ImuFrameSample:
    """Convert one REP 145 IMU sample (orientation of the body in a gravity-aligned world frame,
    angular velocity and specific force in the body frame) to the model's frame.

    omega_world = R omega_body; a_world = R f + (0, 0, -g); the orientation and both vectors are
    then turned about z into the heading frame by the model's heading removal
    (model.attitude.remove_heading, rotate_about_vertical: the one definition, which RoverModel
    applies to a given attitude too). Raises attitude.QuaternionError for a non-finite, zero or
    non-unit quaternion.

    One sample: the quaternion -> rotation and the attitude angles in scalar code, the rest as
    :func:`imu_in_heading_frame_numpy` (the stacked formulation, pipeline/batch.py) computes it,
    so both give identical bits (test_pipeline checks it) at a fraction of the per-call overhead.
    """
    x, y, z, w = (float(v) for v in orientation_xyzw)
    R = np.array(quaternion_to_rotation_rep_one(x, y, z, w, unit_tolerance)).reshape(3, 3)
    w_world = (R @ np.asarray(angular_velocity_body, dtype=float)[:, None])[:, 0]
    a_world = (R @ np.asarray(specific_force_body, dtype=float)[:, None])[:, 0] + np.array((0.0, 0.0, -gravity))
    psi, Rh = remove_heading(R)
    att: np.ndarray = np.array(rotation_rep_to_rep_attitude_one(Rh.ravel().tolist()))
    return ImuFrameSample(rotation=Rh, attitude=att, angular_velocity_world=w_world, heading=psi,
                          angular_velocity=rotate_about_vertical(w_world, psi),
                          linear_acceleration=rotate_about_vertical(a_world, psi))


def imu_in_heading_frame_numpy(orientation_xyzw: np.ndarray, angular_velocity_body: np.ndarray,
                               specific_force_body: np.ndarray, gravity: float,
                               unit_tolerance: float) -> ImuFrameSample:
    """imu_in_heading_frame with numpy arrays, for one sample or m stacked ones: orientations
    (..., 4), angular velocities and specific forces (..., 3) -> an ImuFrameSample whose fields
    have the same leading axes (pipeline/batch.py brings a whole recording at once)."""
    R = quaternion_to_rotation_rep(np.asarray(orientation_xyzw, dtype=float), unit_tolerance)
    w_world = (R @ np.asarray(angular_velocity_body, dtype=float)[..., None])[..., 0]
    a_world = (R @ np.asarray(specific_force_body, dtype=float)[..., None])[..., 0] + np.array([0.0, 0.0, -gravity])
    psi, Rh = remove_heading(R)
    att = fr.attitude_to_rep(rotation_to_attitude(rotation_rep_to_thesis(Rh)))
    return ImuFrameSample(rotation=Rh, attitude=np.asarray(att, float), angular_velocity_world=w_world,
                          heading=psi, angular_velocity=rotate_about_vertical(w_world, psi),
                          linear_acceleration=rotate_about_vertical(a_world, psi))


T = TypeVar("T")


class StampedBuffer(Generic[T]):
    """Samples ordered by stamp (ns, appended in increasing stamp order), pruned to `duration` s
    behind the newest (one older sample is kept so that a lookup just behind still succeeds)."""

    def __init__(self, duration: float, max_len: int = 20000) -> None:
        self.duration = float(duration)
        self._duration_ns = ns_from_seconds(duration)
        self.max_len = int(max_len)
        self._stamps: list[int] = []
        self._items: list[T] = []

    def __len__(self) -> int:
        return len(self._items)

    @property
    def newest_stamp(self) -> Optional[int]:
        return self._stamps[-1] if self._stamps else None

    def append(self, stamp: int, item: T) -> None:
        if self._stamps and stamp < self._stamps[-1]:
            raise ValueError("StampedBuffer.append: stamps must not decrease")
        self._stamps.append(stamp)
        self._items.append(item)
        horizon = stamp - self._duration_ns
        cut = bisect.bisect_left(self._stamps, horizon) - 1   # keep one sample before the horizon
        cut = max(cut, len(self._stamps) - self.max_len)
        if cut > 0:
            del self._stamps[:cut]
            del self._items[:cut]

    def latest_at(self, stamp: int) -> Optional[tuple[int, T]]:
        """(stamp, item) of the last sample with sample stamp <= `stamp`, or None."""
        i = bisect.bisect_right(self._stamps, stamp)
        if i == 0:
            return None
        return self._stamps[i - 1], self._items[i - 1]
