"""Plain versions of the pipeline's estimators (pipeline/estimation.py, compiled in
pipeline/input_kernel.py), kept as test oracles only (as model/reference/ keeps the plain
recursion): the same filters, one sample per call on objects holding their state, and the IMU's
heading frame in stacked numpy (the formulation the compiled imu_rows replaced)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Optional

import numpy as np

from rover_stability.model import frames as fr
from rover_stability.model.attitude import (
    quaternion_to_rotation_rep,
    remove_heading,
    rotate_about_vertical,
    rotation_rep_to_thesis,
    rotation_to_attitude,
)
from rover_stability.pipeline.stamps import seconds


@dataclass(frozen=True)
class HeadingFrameSample:
    """m IMU samples in the model's frame (every field with a leading (m,) axis, or none): the
    fields of estimation.ImuFrameSample but the angular acceleration (see there)."""

    rotation: np.ndarray
    attitude: np.ndarray
    angular_velocity_world: np.ndarray
    heading: np.ndarray
    angular_velocity: np.ndarray
    linear_acceleration: np.ndarray


def imu_in_heading_frame_numpy(orientation_xyzw: np.ndarray, angular_velocity_body: np.ndarray,
                               specific_force_body: np.ndarray, gravity: float,
                               unit_tolerance: float) -> HeadingFrameSample:
    """REP 145 IMU samples (orientations (..., 4), angular velocities and specific forces (...,
    3), body frame) in the model's heading frame with numpy arrays: omega_world = R omega_body,
    a_world = R f + (0, 0, -g), both turned about z by the heading (model.attitude.remove_heading,
    rotate_about_vertical). Raises attitude.QuaternionError as quaternion_to_rotation_rep."""
    R = quaternion_to_rotation_rep(np.asarray(orientation_xyzw, dtype=float), unit_tolerance)
    w_world = (R @ np.asarray(angular_velocity_body, dtype=float)[..., None])[..., 0]
    a_world = (R @ np.asarray(specific_force_body, dtype=float)[..., None])[..., 0] + np.array([0.0, 0.0, -gravity])
    psi, Rh = remove_heading(R)
    att = fr.attitude_to_rep(rotation_to_attitude(rotation_rep_to_thesis(Rh)))
    return HeadingFrameSample(rotation=Rh, attitude=np.asarray(att, float), angular_velocity_world=w_world,
                              heading=psi, angular_velocity=rotate_about_vertical(w_world, psi),
                              linear_acceleration=rotate_about_vertical(a_world, psi))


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


class AngularAccelerationEstimator:
    """Platform angular acceleration (rad/s^2) by backward difference of omega_world over
    consecutive IMU stamps, expressed in the current heading frame; zero for the first sample
    and after a gap > max_gap (no low-pass: the IMU rate is usually high and its gyro clean)."""

    def __init__(self, max_gap: float) -> None:
        self.max_gap = float(max_gap)
        self.last_stamp: Optional[int] = None
        self._last_w: Optional[np.ndarray] = None

    def update(self, stamp: int, sample: Any) -> np.ndarray:
        """The angular acceleration (3,) rad/s^2 at `stamp` (ns), in the sample's heading frame
        (sample: its angular_velocity_world (3,) and heading, a HeadingFrameSample's row)."""
        prev_t, prev_w = self.last_stamp, self._last_w
        self.last_stamp, self._last_w = stamp, sample.angular_velocity_world
        if prev_t is None or prev_w is None or seconds(stamp - prev_t) > self.max_gap:
            return np.zeros(3)
        return rotate_about_vertical((sample.angular_velocity_world - prev_w) / seconds(stamp - prev_t),
                                     sample.heading)
