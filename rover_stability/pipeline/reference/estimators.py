"""Plain per-sample versions of the pipeline's estimators (pipeline/estimation.py), kept as test
oracles only (as model/reference/ keeps the plain recursion): the same filters, one sample per
call on objects holding their state."""
from __future__ import annotations

from typing import Optional

import numpy as np

from rover_stability.model.attitude import rotate_about_vertical
from rover_stability.pipeline.estimation import ImuFrameSample
from rover_stability.pipeline.stamps import seconds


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

    def update(self, stamp: int, sample: ImuFrameSample) -> np.ndarray:
        """The angular acceleration (3,) rad/s^2 at `stamp` (ns), in the sample's heading frame."""
        prev_t, prev_w = self.last_stamp, self._last_w
        self.last_stamp, self._last_w = stamp, sample.angular_velocity_world
        if prev_t is None or prev_w is None or seconds(stamp - prev_t) > self.max_gap:
            return np.zeros(3)
        return rotate_about_vertical((sample.angular_velocity_world - prev_w) / seconds(stamp - prev_t),
                                     sample.heading)
