"""Causal input estimators of the stability pipeline (pure numpy, no ROS).

* :class:`JointAccelerationEstimator`: joint accelerations from a stamped joint-velocity stream
  (backward difference, optional first-order low-pass);
* :func:`imu_in_heading_frame` and :class:`AngularAccelerationEstimator`: a REP 145 IMU sample
  expressed in the model's gravity-aligned, heading-following frame (the heading removal is the
  model's, model/attitude.py);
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
from rover_stability.pipeline.stamps import ns_from_seconds, seconds


class JointAccelerationEstimator:
    """Joint accelerations (rad/s^2) estimated causally from stamped joint velocities (rad/s).

    Filter: for consecutive accepted samples (t_{k-1}, v_{k-1}), (t_k, v_k), dt = t_k - t_{k-1}:

        raw_k = (v_k - v_{k-1}) / dt                      (backward difference)
        a_k   = raw_k                                     if time_constant == 0 or k is the first
        a_k   = a_{k-1} + dt / (tau + dt) * (raw_k - a_{k-1})   otherwise (tau = time_constant)

    The low-pass is the backward-Euler discretisation of tau * da/dt + a = raw, started at the
    first difference, so a constant acceleration (velocity ramp) comes out exactly from the
    first difference on (DC gain 1). Lag: the backward difference is the exact acceleration at the
    interval midpoint, i.e. it lags by dt/2 on a smooth signal; the low-pass adds exactly tau on an
    acceleration ramp (steady state at constant dt), so the estimate is a(t - dt/2 - tau); after a
    step in acceleration it has covered 1 - (tau / (tau + dt))^k of the step after k samples
    (63 % after about tau).

    State rules: the first sample (or the first after a reset) gives no acceleration (None); a
    sample whose stamp is not after the last accepted one is rejected and the state is kept; a
    gap dt > max_gap resets the estimator (that sample starts it again).
    """

    def __init__(self, time_constant: float, max_gap: float) -> None:
        self.time_constant = float(time_constant)
        self.max_gap = float(max_gap)
        self.reset()

    def reset(self) -> None:
        """Forget the history: the next sample gives no acceleration."""
        self.last_stamp: Optional[int] = None
        self._last_velocity: Optional[np.ndarray] = None
        self._accel: Optional[np.ndarray] = None

    def rejects(self, stamp: int) -> bool:
        """True if a sample at `stamp` would be rejected (stamp not after the last accepted)."""
        return self.last_stamp is not None and not stamp > self.last_stamp

    def update(self, stamp: int, velocity: np.ndarray) -> tuple[Optional[np.ndarray], str]:
        """Accept a sample at `stamp` (ns); returns (acceleration (12,) or None, note). The note is empty, or says
        why there is no acceleration ("first sample", "reset after a gap of X s")."""
        if self.rejects(stamp):
            raise ValueError("stamp not after the last accepted sample (call rejects() first)")
        v = np.array(velocity, dtype=float)
        note = ""
        if self.last_stamp is not None and seconds(stamp - self.last_stamp) > self.max_gap:
            note = f"estimator reset after a gap of {seconds(stamp - self.last_stamp):.3f} s"
            self.reset()
        if self.last_stamp is None or self._last_velocity is None:
            self.last_stamp, self._last_velocity = stamp, v
            return None, note or "first joint state"
        dt = seconds(stamp - self.last_stamp)
        raw = (v - self._last_velocity) / dt
        if self.time_constant <= 0.0 or self._accel is None:
            accel = raw
        else:
            accel = self._accel + (dt / (self.time_constant + dt)) * (raw - self._accel)
        self.last_stamp, self._last_velocity, self._accel = stamp, v, accel
        return accel.copy(), ""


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


class AngularAccelerationEstimator:
    """Platform angular acceleration (rad/s^2) by backward difference of omega_world over
    consecutive IMU stamps, expressed in the current heading frame; zero for the first sample
    and after a gap > max_gap (no low-pass: the IMU rate is usually high and its gyro clean)."""

    def __init__(self, max_gap: float) -> None:
        self.max_gap = float(max_gap)
        self.last_stamp: Optional[int] = None
        self._last_w: Optional[np.ndarray] = None

    def update(self, stamp: int, sample: ImuFrameSample) -> np.ndarray:
        """The angular acceleration (3,) rad/s^2 at `stamp` (ns), in the sample's heading frame."""
        prev_t, prev_w = self.last_stamp, self._last_w
        self.last_stamp, self._last_w = stamp, sample.angular_velocity_world
        if prev_t is None or prev_w is None or seconds(stamp - prev_t) > self.max_gap:
            return np.zeros(3)
        return rotate_about_vertical((sample.angular_velocity_world - prev_w) / seconds(stamp - prev_t),
                                     sample.heading)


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
