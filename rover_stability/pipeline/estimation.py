"""Causal input estimators of the stability pipeline (no ROS): the public face of the input
stage's compiled steps (pipeline/input_kernel.py), each written once over k samples with its
state passed in and returned (the zi pattern of scipy.signal.lfilter: one call per message in
the node, one per recording in evaluate, the same bits):

* :func:`joint_accelerations`: joint accelerations from a stamped joint-velocity stream
  (backward difference, optional first-order low-pass; input_kernel.joint_rows);
* :func:`imu_frames`: REP 145 IMU samples in the model's gravity-aligned, heading-following
  frame, the IMU's mounting removed (model/imu_mounting.py), with the angular acceleration and
  the specific force at the platform centre (input_kernel.imu_rows; the heading removal is the
  model's, model/attitude.remove_heading, in scalar code);
* :class:`StampedBuffer`: the latest sample at or before a stamp (its stamps as an int64 array,
  for input_kernel.select_rows).

Plain reference versions for the tests: reference/estimators.py. Stamps are header stamps in
integer nanoseconds (pipeline/stamps.py); durations (dt, gaps, time constants) are seconds. The
model's frame is gravity-aligned at the platform centre with REP 103 axes; its attitude
convention is R = Rx(roll) Ry(pitch) Rz(yaw).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Generic, Optional, TypeVar

import numpy as np

from rover_stability.model.imu_mounting import ImuMounting
from rover_stability.pipeline import input_kernel as kern
from rover_stability.pipeline.stamps import ns_from_seconds


@dataclass(frozen=True)
class JointFilterState:
    """The joint-acceleration filter's state between calls (input_kernel.joint_rows' arrays):
    ints (3,) int64 [has a last sample, its stamp ns, has an estimate], floats (2, 12) [the last
    velocity rad/s, the last estimate rad/s^2]. Fresh: no sample yet. The arrays are the
    state: joint_accelerations never changes the ones it is given (the node's input stage
    passes its own and lets the kernel update them)."""

    ints: np.ndarray = field(default_factory=lambda: np.zeros(kern.JOINT_STATE_INTS, np.int64))
    floats: np.ndarray = field(default_factory=lambda: np.zeros(kern.JOINT_STATE_FLOATS))

    @property
    def last_ns(self) -> Optional[int]:
        """The last accepted stamp (ns), None before the first."""
        return int(self.ints[1]) if self.ints[0] else None

    @property
    def velocity(self) -> Optional[np.ndarray]:
        """The last accepted velocity (12,) rad/s, None before the first."""
        return self.floats[0].copy() if self.ints[0] else None

    @property
    def acceleration(self) -> Optional[np.ndarray]:
        """The last estimate (12,) rad/s^2, None before one (or after a reset)."""
        return self.floats[1].copy() if self.ints[2] else None

    def copy(self) -> JointFilterState:
        return JointFilterState(self.ints.copy(), self.floats.copy())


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
    the state after the last sample). The compiled step: input_kernel.joint_rows (which the
    input stage and the batch call with the stamp guard and the checks); the plain reference:
    reference/estimators.py."""
    stamps = np.ascontiguousarray(stamps_ns, dtype=np.int64)
    k = stamps.shape[0]
    rows = np.zeros((k, kern.JOINT_COLUMNS))
    v = np.asarray(velocity, dtype=float).reshape(k, 12)
    rows[:, kern.J_VELOCITY:kern.J_VELOCITY + 12] = v
    meta = np.zeros((k, 2), np.int64)
    out = state.copy()
    kern.joint_rows(stamps, rows, meta, out.ints, out.floats, float(time_constant), float(max_gap))
    if np.any((meta[:, 0] != kern.JOINT_OK) & (meta[:, 0] != kern.JOINT_PENDING)):
        raise ValueError("joint_accelerations: stamps must increase and follow state.last_ns")
    return rows[:, kern.J_ACCELERATION:kern.J_ACCELERATION + 12], rows[:, kern.J_GAP], out


@dataclass(frozen=True)
class AngularFilterState:
    """The angular-acceleration estimate's state between calls (input_kernel.imu_rows' arrays):
    ints (2,) int64 [has a last good sample, its stamp ns], floats (3,) its world angular
    velocity rad/s."""

    ints: np.ndarray = field(default_factory=lambda: np.zeros(2, np.int64))
    floats: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @property
    def last_ns(self) -> Optional[int]:
        return int(self.ints[1]) if self.ints[0] else None

    @property
    def angular_velocity_world(self) -> Optional[np.ndarray]:
        return self.floats.copy() if self.ints[0] else None

    def copy(self) -> AngularFilterState:
        return AngularFilterState(self.ints.copy(), self.floats.copy())


def imu_constants(mounting: ImuMounting, gravity: float, unit_tolerance: float, max_gap: float) -> np.ndarray:
    """input_kernel.imu_rows' constants (IMU_CONSTANTS,) of a configuration: gravity (m/s^2), the
    quaternion's unit tolerance, max_gap (s) and the mounting (model/imu_mounting.py)."""
    par = np.zeros(kern.IMU_CONSTANTS)
    par[0], par[1], par[2] = float(gravity), float(unit_tolerance), float(max_gap)
    par[3] = 0.0 if mounting.is_identity else 1.0
    par[4] = 1.0 if any(mounting.xyz) else 0.0
    par[5:14] = np.asarray(mounting.rotation, dtype=float).reshape(9)
    q = mounting.quaternion
    par[14:18] = (-q[0], -q[1], -q[2], q[3])                  # q_PI^-1 (rotate_sample's q_ip)
    par[18:21] = mounting.lever_arm
    return par


def imu_raw(orientation_xyzw: np.ndarray, orientation_covariance0: np.ndarray, angular_velocity_body: np.ndarray,
            specific_force_body: np.ndarray) -> np.ndarray:
    """input_kernel.imu_rows' raw rows (m, IMU_RAW_COLUMNS) of m samples: orientations (m, 4)
    x, y, z, w, orientation_covariance[0] (m,), angular velocities and specific forces (m, 3)."""
    q = np.asarray(orientation_xyzw, dtype=float).reshape(-1, 4)
    raw = np.empty((q.shape[0], kern.IMU_RAW_COLUMNS))
    raw[:, 0:4] = q
    raw[:, 4:7] = np.asarray(angular_velocity_body, dtype=float).reshape(-1, 3)
    raw[:, 7:10] = np.asarray(specific_force_body, dtype=float).reshape(-1, 3)
    raw[:, 10] = np.asarray(orientation_covariance0, dtype=float).reshape(-1)
    return raw


def imu_frames(stamps_ns: np.ndarray, raw: np.ndarray, constants: np.ndarray, state: AngularFilterState
               ) -> tuple[np.ndarray, np.ndarray, AngularFilterState]:
    """m IMU samples in the model's heading frame with their angular accelerations
    (input_kernel.imu_rows, whose docstring states the formulas), the state passed in and
    returned (a block gives its samples' bits). stamps_ns (m,) int64 in order; raw (m,
    IMU_RAW_COLUMNS) (:func:`imu_raw`); constants: :func:`imu_constants`. Returns (rows (m,
    IMU_COLUMNS): :class:`ImuFrameSample` reads one; status (m,) int64: input_kernel.IMU_OK or
    why the sample is refused; the state after the last sample)."""
    stamps = np.ascontiguousarray(stamps_ns, dtype=np.int64)
    m = stamps.shape[0]
    out = np.full((m, kern.IMU_COLUMNS), np.nan)
    status = np.empty(m, np.int64)
    new = state.copy()
    kern.imu_rows(stamps, np.ascontiguousarray(raw, dtype=float), constants, new.ints, new.floats, out, status)
    return out, status, new


class ImuFrameSample:
    """One IMU sample in the model's frame: a view of one row of :func:`imu_frames` (its
    IMU_COLUMNS layout, input_kernel.py).

    rotation: (3, 3) body to heading frame (REP 103); attitude: (3,) [roll, pitch, yaw = 0] (rad)
    in the model's convention; angular_velocity_world: (3,) rad/s in the IMU's world frame (for
    differencing); heading: rad, the world frame's turn into the heading frame
    (model.attitude.heading); angular_velocity: (3,) rad/s and linear_acceleration: (3,) m/s^2
    without gravity at the platform centre, both in the heading frame; angular_acceleration:
    (3,) rad/s^2 in the heading frame.
    """

    __slots__ = ("row",)

    def __init__(self, row: np.ndarray) -> None:
        self.row = row

    @property
    def attitude(self) -> np.ndarray:
        return self.row[kern.I_ATTITUDE:kern.I_ATTITUDE + 3]

    @property
    def angular_velocity(self) -> np.ndarray:
        return self.row[kern.I_ANGULAR_VELOCITY:kern.I_ANGULAR_VELOCITY + 3]

    @property
    def linear_acceleration(self) -> np.ndarray:
        return self.row[kern.I_LINEAR_ACCELERATION:kern.I_LINEAR_ACCELERATION + 3]

    @property
    def angular_acceleration(self) -> np.ndarray:
        return self.row[kern.I_ANGULAR_ACCELERATION:kern.I_ANGULAR_ACCELERATION + 3]

    @property
    def heading(self) -> float:
        return float(self.row[kern.I_HEADING])

    @property
    def angular_velocity_world(self) -> np.ndarray:
        return self.row[kern.I_ANGULAR_VELOCITY_WORLD:kern.I_ANGULAR_VELOCITY_WORLD + 3]

    @property
    def rotation(self) -> np.ndarray:
        return self.row[kern.I_ROTATION:kern.I_ROTATION + 9].reshape(3, 3)


T = TypeVar("T")


#: StampedBuffer's default bound on the samples kept (the input stage's buffers).
BUFFER_MAX_LEN = 20000


class StampedBuffer(Generic[T]):
    """Samples ordered by stamp (ns, appended in non-decreasing stamp order), pruned to
    `duration` s behind the newest (one older sample is kept so that a lookup just behind still
    succeeds) and to max_len samples. The stamps and whether each sample is usable (not refused)
    are int64 / bool arrays (:attr:`stamps`, :attr:`usable`: input_kernel.select_rows reads them);
    the items a list beside them."""

    def __init__(self, duration: float, max_len: int = BUFFER_MAX_LEN) -> None:
        self.duration = float(duration)
        self._duration_ns = ns_from_seconds(duration)
        self.max_len = int(max_len)
        self._capacity = 64
        self._ns = np.empty(self._capacity, np.int64)
        self._ok = np.empty(self._capacity, np.bool_)
        self._items: list[T] = []
        self._stamps: list[int] = []
        self._start = 0                  # the first kept sample (the arrays and the list alike)
        self._newest: Optional[int] = None

    def __len__(self) -> int:
        return len(self._items) - self._start

    @property
    def newest_stamp(self) -> Optional[int]:
        return self._newest

    @property
    def stamps(self) -> np.ndarray:
        """(len,) int64: the kept samples' stamps (a view, valid until the next append)."""
        return self._ns[self._start:len(self._items)]

    @property
    def usable(self) -> np.ndarray:
        """(len,) bool: whether each kept sample is usable (a view, valid until the next append)."""
        return self._ok[self._start:len(self._items)]

    def item(self, i: int) -> T:
        """The i-th kept sample (the index :attr:`stamps` gives)."""
        return self._items[self._start + i]

    def window(self) -> tuple[np.ndarray, np.ndarray, int, int]:
        """(stamps, usable, lo, hi): the whole arrays and the kept samples' range lo <= j < hi
        (input_kernel.select_rows' arguments; :meth:`at` gives sample j)."""
        return self._ns, self._ok, self._start, len(self._items)

    def at(self, j: int) -> T:
        """Sample j of :meth:`window`'s range."""
        return self._items[j]

    def append(self, stamp: int, item: T, usable: bool = True) -> None:
        newest = self._newest
        if newest is not None and stamp < newest:
            raise ValueError("StampedBuffer.append: stamps must not decrease")
        end = len(self._items)
        if end == self._capacity:
            self._compact()
            end = len(self._items)
        self._ns[end] = stamp
        self._ok[end] = usable
        self._items.append(item)
        stamps = self._stamps                    # the same stamps as Python ints, for the pruning
        stamps.append(stamp)
        self._newest = stamp
        horizon = stamp - self._duration_ns
        start = self._start
        while start < end and stamps[start + 1] < horizon:     # keep one sample before the horizon
            start += 1
        low = end + 1 - self.max_len
        self._start = start if start >= low else low

    def _compact(self) -> None:
        """Drop the pruned samples from the front, and grow the arrays when more than half is kept."""
        start, end = self._start, len(self._items)
        keep = end - start
        size = self._capacity * (2 if keep > self._capacity // 2 else 1)
        ns, ok = np.empty(size, np.int64), np.empty(size, np.bool_)
        ns[:keep], ok[:keep] = self._ns[start:end], self._ok[start:end]
        self._ns, self._ok, self._capacity = ns, ok, size
        del self._items[:start]
        del self._stamps[:start]
        self._start = 0

    def latest_at(self, stamp: int) -> Optional[tuple[int, T]]:
        """(stamp, item) of the last sample with sample stamp <= `stamp`, or None."""
        i = int(np.searchsorted(self.stamps, stamp, side="right"))
        if i == 0:
            return None
        return int(self._ns[self._start + i - 1]), self._items[self._start + i - 1]
