"""The pipeline's input stage (no ROS): validate and keep the latest inputs.

Each input (a sensor_msgs/JointState, a REP 145 sensor_msgs/Imu, a TerrainContact) arrives as
plain values with its header stamp (int ns). The stage validates it (never raising on bad data:
a bad message is recorded with its reason), estimates the joint and angular accelerations
and keeps the IMU and terrain samples in stamp-ordered buffers. :meth:`InputStage.select` then
picks the inputs of the cycle at a joint-state stamp: the latest IMU and terrain samples
stamped at or before it, each within its timeout, or the reasons why not.

The checks on values, the estimators and the selection are the compiled steps of
input_kernel.py, called here with one message (n = 1) and by pipeline/batch.py with a whole
recording; what Python checks here is only what a compiled step cannot see (a field that is not
numeric or has the wrong size, a JointState's names). The reasons are worded from the steps'
status codes by the functions below (:func:`joint_reason`, :func:`imu_reason`,
:func:`terrain_reason`, :func:`selection_reason`), the node's and evaluate's alike.
"""
from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Generic, Optional, TypeVar

import numpy as np

from rover_stability.model import frames as fr
from rover_stability.model.attitude import QuaternionError
from rover_stability.model.rover_parameters import RoverParams
from rover_stability.pipeline import input_kernel as kern
from rover_stability.pipeline.config import PipelineConfig, TerrainSource
from rover_stability.pipeline.estimation import (
    AngularFilterState,
    ImuFrameSample,
    JointFilterState,
    StampedBuffer,
    imu_constants,
)
from rover_stability.pipeline.grid_map_terrain import ElevationMap, GridMapError, elevation_map
from rover_stability.pipeline.reasons import Reason, ReasonCode, reason_text
from rover_stability.pipeline.stamps import seconds
from rover_stability.pipeline.terrain_source import (
    USED_GRID_MAP,
    USED_TOPIC,
    OdometryRecord,
    choose,
    topic_required,
)


class MessageKind(enum.StrEnum):
    """The pipeline's input messages (StabilityPipeline.feed, the bag readers, the node)."""

    JOINT_STATES = "joint_states"
    IMU = "imu"
    TERRAIN = "terrain"
    GRID_MAP = "grid_map"
    ODOMETRY = "odometry"


MESSAGE_KINDS: tuple[str, ...] = tuple(MessageKind)
#: Order of the kinds within one time step (bags write them so; the joint state runs the cycle).
STEP_ORDER: tuple[str, ...] = (MessageKind.IMU, MessageKind.TERRAIN, MessageKind.JOINT_STATES)
#: The elevation-map inputs (terrain_source grid_map), read from a bag when it has them.
MAP_KINDS: tuple[str, ...] = (MessageKind.GRID_MAP, MessageKind.ODOMETRY)
#: Sort rank of the kinds at equal stamps: imu, terrain, grid map and odometry (equal, so a stable
#: sort keeps their order) before the joint state that runs the cycle.
KIND_ORDER: dict[str, int] = {MessageKind.IMU: 0, MessageKind.TERRAIN: 0, MessageKind.GRID_MAP: 0,
                              MessageKind.ODOMETRY: 0, MessageKind.JOINT_STATES: 1}


#: per input kind, the reason codes of: never received, none at or before the joint-state stamp,
#: older than its timeout, stamp went backwards, not numeric, wrong size, not finite
_CODES: dict[str, tuple[ReasonCode, ...]] = {
    "joint_states": (ReasonCode.NO_JOINT_STATES, ReasonCode.NO_JOINT_STATES, ReasonCode.JOINT_STATES_STALE,
                     ReasonCode.JOINT_STATES_BACKWARDS, ReasonCode.JOINT_STATES_NOT_NUMERIC,
                     ReasonCode.JOINT_STATES_WRONG_SIZE, ReasonCode.JOINT_NOT_FINITE),
    "imu": (ReasonCode.NO_IMU, ReasonCode.IMU_NOT_BEFORE, ReasonCode.IMU_STALE, ReasonCode.IMU_BACKWARDS,
            ReasonCode.IMU_NOT_NUMERIC, ReasonCode.IMU_WRONG_SIZE, ReasonCode.IMU_NOT_FINITE),
    "terrain": (ReasonCode.NO_TERRAIN, ReasonCode.TERRAIN_NOT_BEFORE, ReasonCode.TERRAIN_STALE,
                ReasonCode.TERRAIN_BACKWARDS, ReasonCode.TERRAIN_NOT_NUMERIC, ReasonCode.TERRAIN_WRONG_SIZE,
                ReasonCode.TERRAIN_NOT_FINITE),
    "grid_map": (ReasonCode.NO_GRID_MAP, ReasonCode.GRID_MAP_NOT_BEFORE, ReasonCode.GRID_MAP_STALE,
                 ReasonCode.GRID_MAP_BACKWARDS, ReasonCode.GRID_MAP_BAD, ReasonCode.GRID_MAP_BAD,
                 ReasonCode.GRID_MAP_BAD),
    "odometry": (ReasonCode.NO_ODOMETRY, ReasonCode.ODOMETRY_NOT_BEFORE, ReasonCode.ODOMETRY_STALE,
                 ReasonCode.ODOMETRY_BACKWARDS, ReasonCode.ODOMETRY_NOT_NUMERIC, ReasonCode.ODOMETRY_WRONG_SIZE,
                 ReasonCode.ODOMETRY_NOT_FINITE),
}
_MISSING, _NOT_BEFORE, _STALE, _BACKWARDS, _NOT_NUMERIC, _WRONG_SIZE, _NOT_FINITE = range(7)


#: input_kernel.stamp_refused as written (numba's py_func): the one rule, run by Python for one
#: message (~0.15 us; a call into the compiled version costs ~0.9 us), compiled over a recording.
_stamp_refused = kern.stamp_refused.py_func


class StampGuard:
    """Refuses a stamp that is not after the last accepted one of the same input (one per kind;
    the rule: input_kernel.stamp_refused, which pipeline/batch applies to a recording)."""

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self.last_accepted: Optional[int] = None

    def check(self, stamp_ns: int) -> Optional[Reason]:
        """None when `stamp_ns` may be accepted, else the reason ("<kind> stamp went backwards ...")."""
        last = self.last_accepted
        if last is not None and _stamp_refused(stamp_ns, True, last):
            return Reason(_CODES[self.kind][_BACKWARDS], "", stamp_ns, last)
        return None

    def accept(self, stamp_ns: int) -> None:
        self.last_accepted = stamp_ns


@dataclass(slots=True)
class JointRecord:
    """The latest joint state: positions, velocities (12,) rad, rad/s and the estimated
    accelerations (12,) rad/s^2 in frames.JOINTS order, or the reason it cannot be used. (The
    records are slotted, not frozen, for their cost per message; nothing changes one once made.)"""

    stamp_ns: int
    position: Optional[np.ndarray] = None
    velocity: Optional[np.ndarray] = None
    acceleration: Optional[np.ndarray] = None
    error: Optional[Reason] = None


class ImuRecord:
    """One IMU sample in the model's frame (frame: a view of its input_kernel.imu_rows row) and
    its angular acceleration (3,) rad/s^2, or the reason it cannot be used."""

    __slots__ = ("row", "error")

    def __init__(self, row: Optional[np.ndarray] = None, error: Optional[Reason] = None) -> None:
        self.row = row
        self.error = error

    @property
    def frame(self) -> Optional[ImuFrameSample]:
        return None if self.row is None else ImuFrameSample(self.row)

    @property
    def angular_acceleration(self) -> Optional[np.ndarray]:
        return None if self.row is None else self.row[kern.I_ANGULAR_ACCELERATION:kern.I_ANGULAR_ACCELERATION + 3]


class TerrainRecord:
    """Ground under each wheel (4,) in physical order RF, RR, LF, LR: heights m, slopes rad
    (views of one input_kernel.terrain_rows row (4, 4): ground_height, slope_longitudinal,
    slope_lateral, contact_hint), contact hints (uint8), or the reason it cannot be used."""

    __slots__ = ("row", "contact_hint", "error")

    def __init__(self, row: Optional[np.ndarray] = None, contact_hint: Optional[np.ndarray] = None,
                 error: Optional[Reason] = None) -> None:
        self.row = row
        self.contact_hint = contact_hint
        self.error = error

    @property
    def ground_height(self) -> Optional[np.ndarray]:
        return None if self.row is None else self.row[0]

    @property
    def slope_longitudinal(self) -> Optional[np.ndarray]:
        return None if self.row is None else self.row[1]

    @property
    def slope_lateral(self) -> Optional[np.ndarray]:
        return None if self.row is None else self.row[2]


@dataclass(frozen=True)
class GridMapRecord:
    """An elevation map (grid_map_terrain.ElevationMap), or the reason it cannot be used."""

    elevation_map: Optional[ElevationMap] = None
    error: Optional[Reason] = None


@dataclass(slots=True)
class SelectedInputs:
    """The inputs of one cycle: the joint state, the IMU sample (None when not needed and not
    usable), the terrain sample (None when the support plane or the map stands in for it), the
    map and the odometry (when the cycle uses the map) and which ground the cycle uses
    (terrain_source.USED_TOPIC, USED_GRID_MAP or USED_SUPPORT_PLANE)."""

    joint: JointRecord
    imu: Optional[ImuRecord]
    terrain: Optional[TerrainRecord]
    terrain_source: str = USED_TOPIC
    grid_map: Optional[ElevationMap] = None
    odometry: Optional[OdometryRecord] = None


def _vector(value: Any, n: int, kind: str, name: str) -> tuple[Optional[np.ndarray], Optional[Reason]]:
    """(array (n,), None) or (None, the reason): field `name` of a `kind` message."""
    try:
        a = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        return None, Reason(_CODES[kind][_NOT_NUMERIC], name)
    if a.size != n:
        return None, Reason(_CODES[kind][_WRONG_SIZE], name, a.size, n)
    return a, None


def _fill(row: np.ndarray, at: int, value: Any, n: int, kind: str, name: str) -> Optional[Reason]:
    """Field `name` of a `kind` message (n values) into row[at:at + n], or the reason it cannot
    be (_vector's). A list, tuple or 1-d array of n is assigned directly (the node's case: no
    array made); anything else, or what the assignment refuses, goes through _vector."""
    if (type(value) is np.ndarray and value.shape == (n,)) or (type(value) in (list, tuple) and len(value) == n):
        try:
            row[at:at + n] = value
            return None
        except (TypeError, ValueError):
            pass
    a, err = _vector(value, n, kind, name)
    if err is None:
        row[at:at + n] = a
    return err


#: Distinct JointState name lists whose joint indices a stage keeps.
_JOINT_INDEX_CACHE_SIZE = 64


#: (duplicate-name reason, missing-joint reason, indices) of a JointState name list
_JointIndex = tuple[Optional[Reason], Optional[Reason], Optional[np.ndarray]]


def _joint_index(names: Sequence[str], wanted: list[str]) -> _JointIndex:
    """(duplicate-name reason, missing-joint reason, indices into `names` of `wanted` (the
    JointState names of frames.JOINTS, in that order)); a reason is None when there is none, the
    indices None when a joint is missing."""
    duplicate = None
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        duplicate = Reason(ReasonCode.JOINT_NAME_TWICE, dup)
    index = {n: i for i, n in enumerate(names)}
    for joint, name in zip(fr.JOINTS, wanted):
        if name not in index:
            return duplicate, Reason(ReasonCode.JOINT_MISSING, joint, detail="" if name == joint else name), None
    return duplicate, None, np.array([index[name] for name in wanted], dtype=np.intp)


def joint_layout(names: Sequence[str], n_position: int, n_velocity: int, index: _JointIndex) -> Optional[Reason]:
    """A JointState's layout rule (what the compiled input_kernel.joint_rows cannot see): no name
    twice, as many positions and velocities as names, every joint named (index: _joint_index of
    its names); None or the reason it is refused. The node's per message (map_joints), evaluate's
    once per distinct layout of a recording (pipeline/batch._joint_arrays)."""
    duplicate, missing, _ = index
    if duplicate is not None:
        return duplicate
    if n_position != len(names):
        return Reason(ReasonCode.JOINT_STATES_WRONG_SIZE, "positions", n_position, len(names))
    if n_velocity == 0:
        return Reason(ReasonCode.JOINT_STATES_NO_VELOCITY)
    if n_velocity != len(names):
        return Reason(ReasonCode.JOINT_STATES_WRONG_SIZE, "velocities", n_velocity, len(names))
    return missing


def map_joints(names: Sequence[str], position: Any, velocity: Any, index: _JointIndex, row: np.ndarray
               ) -> Optional[Reason]:
    """A JointState's numeric fields and :func:`joint_layout`: None and the positions and
    velocities in frames.JOINTS order written into row[J_POSITION:J_POSITION + 12] and
    row[J_VELOCITY:J_VELOCITY + 12] (a joint_rows row), or the reason it is refused (the node's
    check per message)."""
    try:
        p = np.asarray(position, dtype=float).reshape(-1)
        v = np.asarray(velocity if velocity is not None else [], dtype=float).reshape(-1)
    except (TypeError, ValueError):
        return Reason(ReasonCode.JOINT_STATES_NOT_NUMERIC, "position/velocity")
    err = joint_layout(names, p.size, v.size, index)
    if err is not None:
        return err
    idx = index[2]
    assert idx is not None
    row[kern.J_POSITION:kern.J_POSITION + 12] = p[idx]       # (np.take with out= costs 6x more)
    row[kern.J_VELOCITY:kern.J_VELOCITY + 12] = v[idx]
    return None


def joint_reason(status: int, value: int, gap: float, stamp_ns: int, pre: Optional[Reason]) -> Optional[Reason]:
    """The reason of a joint state from input_kernel.joint_rows' status and value (meta row), the
    gap (s) of a PENDING one, its stamp (ns) and the Python check's reason (PRE_REFUSED); None
    when it is OK."""
    if status == kern.JOINT_OK:
        return None
    if status == kern.JOINT_PENDING:
        return Reason(ReasonCode.JOINT_ACCELERATION_PENDING, "", float(gap))
    if status == kern.JOINT_BACKWARDS:
        return Reason(ReasonCode.JOINT_STATES_BACKWARDS, "", stamp_ns, int(value))
    if status == kern.JOINT_POSITION_NOT_FINITE:
        return Reason(ReasonCode.JOINT_NOT_FINITE, fr.JOINTS[int(value)], detail="position")
    if status == kern.JOINT_VELOCITY_NOT_FINITE:
        return Reason(ReasonCode.JOINT_NOT_FINITE, fr.JOINTS[int(value)], detail="velocity")
    assert pre is not None
    return pre


def imu_row(orientation_xyzw: Any, orientation_covariance0: Any, angular_velocity_body: Any,
            linear_acceleration_body: Any, row: np.ndarray) -> Optional[Reason]:
    """An IMU sample's fields into `row` (an input_kernel.imu_rows raw row), or the reason it is
    refused before its values are checked: a field not numeric or of the wrong size."""
    err = (_fill(row, 0, orientation_xyzw, 4, "imu", "orientation")
           or _fill(row, 4, angular_velocity_body, 3, "imu", "angular_velocity")
           or _fill(row, 7, linear_acceleration_body, 3, "imu", "linear_acceleration"))
    try:
        row[10] = float(orientation_covariance0)
    except (TypeError, ValueError):
        err = err or Reason(ReasonCode.IMU_NOT_NUMERIC, "orientation_covariance[0]")
    return err


def imu_reason(status: int, norm: float) -> Optional[Reason]:
    """The reason of an IMU sample from input_kernel.imu_rows' status (norm: |q| after the
    mounting); None when it is OK."""
    if status == kern.IMU_OK:
        return None
    if status == kern.IMU_NO_ORIENTATION:
        return Reason(ReasonCode.IMU_NO_ORIENTATION)
    if status == kern.IMU_ANGULAR_VELOCITY_NOT_FINITE:
        return Reason(ReasonCode.IMU_NOT_FINITE, "angular_velocity")
    if status == kern.IMU_LINEAR_ACCELERATION_NOT_FINITE:
        return Reason(ReasonCode.IMU_NOT_FINITE, "linear_acceleration")
    if status == kern.IMU_QUATERNION_NOT_FINITE:
        text = "orientation quaternion is not finite"
    elif status == kern.IMU_QUATERNION_ZERO:
        text = "orientation quaternion is zero"
    else:
        text = f"orientation quaternion is not unit (|q| = {abs(float(norm) - 1.0) + 1.0:.6f})"
    return Reason(ReasonCode.IMU_BAD_QUATERNION, "orientation", detail=text)


_FOUR = (4,)
_FLOAT = np.dtype(np.float64)
#: TerrainContact's fields, in the order of input_kernel.terrain_rows' rows
_TERRAIN_FIELDS = ("ground_height", "slope_longitudinal", "slope_lateral", "contact_hint")


def terrain_row(ground_height: Any, slope_longitudinal: Any, slope_lateral: Any, contact_hint: Any,
                row: np.ndarray) -> Optional[Reason]:
    """A TerrainContact's fields into `row` (4, 4) (an input_kernel.terrain_rows row), or the
    reason it is refused before its values are checked: a field not numeric or of the wrong size.
    The fields are checked in order, each one's values before the next one's shape (a non-finite
    value of an earlier field is the reason)."""
    if (type(ground_height) is np.ndarray and ground_height.shape == _FOUR and type(slope_longitudinal) is np.ndarray
            and slope_longitudinal.shape == _FOUR and type(slope_lateral) is np.ndarray
            and slope_lateral.shape == _FOUR and type(contact_hint) is np.ndarray and contact_hint.shape == _FOUR
            and contact_hint.dtype.kind in "uif" and ground_height.dtype == slope_longitudinal.dtype
            == slope_lateral.dtype == _FLOAT):                 # the node's payload: no array made
        row[0], row[1], row[2], row[3] = ground_height, slope_longitudinal, slope_lateral, contact_hint
        return None
    flat = row.reshape(16)
    for f, value in enumerate((ground_height, slope_longitudinal, slope_lateral, contact_hint)):
        e = _fill(flat, 4 * f, value, 4, "terrain", _TERRAIN_FIELDS[f])
        if e is not None:
            for g in range(f):
                bad = np.flatnonzero(~np.isfinite(row[g]))
                if bad.size:
                    return Reason(ReasonCode.TERRAIN_NOT_FINITE, fr.WHEELS[bad[0]], detail=_TERRAIN_FIELDS[g])
            return e
    return None


def terrain_reason(status: np.ndarray, rows: np.ndarray) -> Optional[Reason]:
    """The reason of a terrain sample from input_kernel.terrain_rows' status (3,) and its row
    (4, 4); None when it is OK."""
    code, f, wheel = int(status[0]), int(status[1]), int(status[2])
    if code == kern.TERRAIN_OK:
        return None
    if code == kern.TERRAIN_NOT_FINITE:
        return Reason(ReasonCode.TERRAIN_NOT_FINITE, fr.WHEELS[wheel], detail=_TERRAIN_FIELDS[f])
    return Reason(ReasonCode.TERRAIN_BAD_HINT, fr.WHEELS[wheel], float(rows[3, wheel]))


def selection_reason(kind: str, status: int, age: float, timeout: float) -> Optional[Reason]:
    """The reason of input_kernel.select_rows' status for `kind` (age, timeout: s); None for
    OK and for REFUSED (the selected sample's own reason applies)."""
    codes = _CODES[kind]
    if status == kern.SELECT_MISSING:
        return Reason(codes[_MISSING])
    if status == kern.SELECT_NOT_BEFORE:
        return Reason(codes[_NOT_BEFORE])
    if status == kern.SELECT_STALE:
        return Reason(codes[_STALE], "", float(age), timeout)
    return None


def terrain_reasons(source: str, used: str, refuse: bool, terrain_err: Optional[Reason],
                    map_err: Optional[Reason]) -> list[Reason]:
    """Why a cycle has no ground (empty when it has one: `used`, terrain_source.choose): the
    map's frame mismatch (`refuse`) whatever the source; under grid_map the map's reason; else
    the topic's, then the map's (InputStage.select and pipeline/batch, cycle by cycle)."""
    if refuse:
        assert map_err is not None
        return [map_err]
    if used:
        return []
    if source == TerrainSource.GRID_MAP:
        assert map_err is not None
        return [map_err]
    return [r for r in (terrain_err, map_err) if r is not None]


R = TypeVar("R", ImuRecord, TerrainRecord, GridMapRecord, OdometryRecord)


class _Selector(Generic[R]):
    """A stamp-ordered buffer of one input kind and its timeout; :meth:`select` is
    input_kernel.select_rows at one cycle."""

    def __init__(self, kind: str, duration: float, timeout: float) -> None:
        self.kind = kind
        self.timeout = float(timeout)
        self.guard = StampGuard(kind)
        self.buffer: StampedBuffer[R] = StampedBuffer(duration)
        self._t = np.zeros(1, np.int64)
        self._out = np.zeros((1, 2), np.int64)
        self._age = np.zeros(1)

    def append(self, stamp_ns: int, record: R) -> None:
        self.buffer.append(stamp_ns, record, record.error is None)

    def select(self, t_ns: int) -> tuple[Optional[R], Optional[Reason]]:
        buf = self.buffer
        self._t[0] = t_ns
        kern.select_rows(*buf.window(), self._t, self.timeout, False, self._out, self._age)
        j, status = self._out.tolist()[0]
        if status == kern.SELECT_OK:
            return buf.at(j), None
        if status == kern.SELECT_REFUSED:
            return None, buf.at(j).error
        return None, selection_reason(self.kind, status, float(self._age[0]), self.timeout)


class InputStage:
    """Validated inputs of the pipeline (see the module docstring). Stamps are int ns."""

    def __init__(self, params: RoverParams, config: PipelineConfig) -> None:
        self.params = params
        self.config = c = config
        # the compiled steps' state (input_kernel.joint_rows, imu_rows), updated in place
        self._joint_filter = JointFilterState()
        self._angular_filter = AngularFilterState()
        self._imu_constants = imu_constants(c.imu_mounting, params.gravity, c.quaternion_tolerance, c.max_stamp_gap)
        self._stamp = np.zeros(1, np.int64)
        self._imu_status = np.zeros(1, np.int64)
        self._terrain_status = np.zeros((1, 3), np.int64)
        self.joint: Optional[JointRecord] = None
        self._imu: _Selector[ImuRecord] = _Selector("imu", c.buffer_duration, c.imu_timeout)
        self._terrain: _Selector[TerrainRecord] = _Selector("terrain", c.buffer_duration, c.terrain_timeout)
        # the map and the odometry: the terrain input of terrain_source grid_map, within terrain_timeout
        self._grid_map: _Selector[GridMapRecord] = _Selector("grid_map", c.buffer_duration, c.terrain_timeout)
        self._odometry: _Selector[OdometryRecord] = _Selector("odometry", c.buffer_duration, c.terrain_timeout)
        self._names = [c.joint_names[j] for j in fr.JOINTS]      # product joint -> JointState name
        self._joint_index_cache: dict[tuple[str, ...], _JointIndex] = {}
        self._last_names: Optional[tuple[str, ...]] = None    # the last name list seen and its index
        self._last_index: _JointIndex = (None, None, None)
        self._joint_meta = np.zeros((1, 2), np.int64)
        # the configuration's derived values select reads every cycle (the configuration is frozen)
        self._imu_required = c.imu_required
        self._support_plane_possible = c.support_plane_possible
        self._terrain_source = c.terrain_source

    # --- what has arrived ------------------------------------------------------------------------
    def latest_stamp(self, kind: str) -> Optional[int]:
        """Newest stamp (ns) received of 'joint_states', 'imu' or 'terrain' (None before the first)."""
        if kind == MessageKind.JOINT_STATES:
            return None if self.joint is None else self.joint.stamp_ns
        if kind == MessageKind.IMU:
            return self._imu.buffer.newest_stamp
        if kind == MessageKind.TERRAIN:
            return self._terrain.buffer.newest_stamp
        if kind == MessageKind.GRID_MAP:
            return self._grid_map.buffer.newest_stamp
        if kind == MessageKind.ODOMETRY:
            return self._odometry.buffer.newest_stamp
        raise ValueError(f"unknown message kind {kind!r}; use one of {list(MESSAGE_KINDS)}")

    def required_kinds(self) -> tuple[str, ...]:
        """The inputs a cycle waits for besides the joint state (the stamp sync's): the IMU when
        config.imu_required, the terrain when terrain_source.topic_required (with 'auto': once a
        terrain message has arrived, so a stack without one never waits for it), the grid map and
        the odometry with 'grid_map' (with 'auto' once a map has arrived)."""
        c = self.config
        terrain = topic_required(c.terrain_source, c.support_plane_possible,
                                 self._terrain.buffer.newest_stamp is not None)
        kinds: tuple[str, ...] = ((MessageKind.IMU,) if c.imu_required else ()) + (
            (MessageKind.TERRAIN,) if terrain else ())
        # the map and the odometry: always with grid_map, with auto once a map has arrived
        if c.terrain_source == TerrainSource.GRID_MAP or (
                c.terrain_source == TerrainSource.AUTO and self._grid_map.buffer.newest_stamp is not None):
            kinds += MAP_KINDS
        return kinds

    # --- inputs ----------------------------------------------------------------------------------
    def on_joint_state(self, stamp_ns: int, names: Sequence[str], position: Any, velocity: Any) -> str:
        """A sensor_msgs/JointState (names, positions in rad, velocities in rad/s, any order,
        extra joints ignored). Returns "" or the reason the next cycle will be UNKNOWN."""
        stamp_ns = int(stamp_ns)
        if type(names) is not tuple:
            names = tuple(names)
        rows = np.empty((1, kern.JOINT_COLUMNS))
        meta = self._joint_meta
        pre = map_joints(names, position, velocity, self._joint_index(names), rows[0])
        meta[0, 0] = kern.JOINT_OK if pre is None else kern.JOINT_PRE_REFUSED
        self._stamp[0] = stamp_ns
        c = self.config
        state = self._joint_filter
        # the stamp guard, the finiteness check and the filter (its state updated in place)
        kern.joint_rows(self._stamp, rows, meta, state.ints, state.floats, c.joint_accel_time_constant,
                        c.max_stamp_gap)
        status, value = meta[0].tolist()
        error = None if status == kern.JOINT_OK else joint_reason(status, value, float(rows[0, kern.J_GAP]),
                                                                  stamp_ns, pre)
        if status not in (kern.JOINT_OK, kern.JOINT_PENDING):
            self.joint = JointRecord(stamp_ns=stamp_ns, error=error)
            return reason_text((error,) if error is not None else ())
        row = rows[0]
        self.joint = JointRecord(stamp_ns=stamp_ns, position=row[kern.J_POSITION:kern.J_POSITION + 12],
                                 velocity=row[kern.J_VELOCITY:kern.J_VELOCITY + 12],
                                 acceleration=(row[kern.J_ACCELERATION:kern.J_ACCELERATION + 12]
                                               if status == kern.JOINT_OK else None), error=error)
        return "" if error is None else reason_text((error,))

    def _joint_index(self, names: tuple[str, ...]) -> _JointIndex:
        """`_joint_index` cached per name list (a driver sends the same one every time)."""
        if names is self._last_names or names == self._last_names:   # the last message's (the usual case)
            return self._last_index
        found = self._joint_index_cache.get(names)
        if found is None:
            found = _joint_index(names, self._names)
            if len(self._joint_index_cache) >= _JOINT_INDEX_CACHE_SIZE:
                self._joint_index_cache.clear()
            self._joint_index_cache[names] = found
        self._last_names, self._last_index = names, found
        return found

    def _refuse_backwards(self, selector: _Selector[Any], make: Any, stamp_ns: int) -> Optional[Reason]:
        """The stamp guard of a buffered input: a stamp not after the last accepted one is recorded
        as a fault at the last accepted stamp (the buffer stays ordered). Returns the reason."""
        guard = selector.guard
        err = guard.check(stamp_ns)
        if err is not None:
            assert guard.last_accepted is not None
            selector.append(guard.last_accepted, make(error=err))
        return err

    def on_imu(self, stamp_ns: int, orientation_xyzw: Any, orientation_covariance0: float,
               angular_velocity_body: Any, linear_acceleration_body: Any) -> str:
        """A sensor_msgs/Imu (REP 145). Returns "" or what is wrong with it."""
        stamp_ns = int(stamp_ns)
        err = self._refuse_backwards(self._imu, ImuRecord, stamp_ns)
        if err is not None:
            return reason_text((err,))
        raw = np.empty((1, kern.IMU_RAW_COLUMNS))
        err = imu_row(orientation_xyzw, orientation_covariance0, angular_velocity_body, linear_acceleration_body,
                      raw[0])
        return self._imu_step(stamp_ns, raw, err)

    def on_imu_raw(self, stamp_ns: int, raw: np.ndarray) -> str:
        """`on_imu` of a sample whose fields are numeric and of their sizes already: raw (1,
        input_kernel.IMU_RAW_COLUMNS) float64, C-contiguous and writeable, the row `imu_row`
        writes (bag_io.imu_raw_rows of a decoded message: the node's IMU, without a payload)."""
        stamp_ns = int(stamp_ns)
        err = self._refuse_backwards(self._imu, ImuRecord, stamp_ns)
        if err is not None:
            return reason_text((err,))
        return self._imu_step(stamp_ns, raw, None)

    def _imu_step(self, stamp_ns: int, raw: np.ndarray, err: Optional[Reason]) -> str:
        """`on_imu` after the stamp guard: the sample's raw row (1, IMU_RAW_COLUMNS) and the reason
        its fields were refused (None when they were not) into the compiled IMU step and the buffer."""
        self._imu.guard.accept(stamp_ns)     # a bad sample also holds its place in time
        if err is None:
            out = np.empty((1, kern.IMU_COLUMNS))
            self._stamp[0] = stamp_ns
            state = self._angular_filter
            kern.imu_rows(self._stamp, raw, self._imu_constants, state.ints, state.floats, out, self._imu_status)
            status = self._imu_status.item()
            if status == kern.IMU_OK:
                self._imu.append(stamp_ns, ImuRecord(out[0]))
                return ""
            err = imu_reason(status, float(out[0, kern.I_NORM]))
            assert err is not None                  # a status other than OK has a reason
        self._imu.append(stamp_ns, ImuRecord(error=err))
        return reason_text((err,))

    def on_terrain(self, stamp_ns: int, ground_height: Any, slope_longitudinal: Any,
                   slope_lateral: Any, contact_hint: Any) -> str:
        """A rover_stability_msgs/TerrainContact (physical wheel order RF, RR, LF, LR; heights m,
        slopes rad, hints 0 unknown / 1 contact / 2 no contact). Returns "" or what is wrong."""
        stamp_ns = int(stamp_ns)
        err = self._refuse_backwards(self._terrain, TerrainRecord, stamp_ns)
        if err is not None:
            return reason_text((err,))
        rows = np.empty((1, 4, 4))
        err = terrain_row(ground_height, slope_longitudinal, slope_lateral, contact_hint, rows[0])
        return self._terrain_step(stamp_ns, rows, err)

    def on_terrain_rows(self, stamp_ns: int, rows: np.ndarray) -> str:
        """`on_terrain` of a sample whose fields are numeric and of their sizes already: rows (1, 4,
        4) float64, C-contiguous and writeable, the row `terrain_row` writes (bag_io.terrain_rows_of
        a decoded message: the node's terrain, without a payload)."""
        stamp_ns = int(stamp_ns)
        err = self._refuse_backwards(self._terrain, TerrainRecord, stamp_ns)
        if err is not None:
            return reason_text((err,))
        return self._terrain_step(stamp_ns, rows, None)

    def _terrain_step(self, stamp_ns: int, rows: np.ndarray, err: Optional[Reason]) -> str:
        """`on_terrain` after the stamp guard: the sample's rows (1, 4, 4) and the reason its fields
        were refused (None when they were not) into the compiled terrain checks and the buffer."""
        self._terrain.guard.accept(stamp_ns)
        if err is None:
            kern.terrain_rows(rows, self._terrain_status)
            if self._terrain_status[0, 0] != kern.TERRAIN_OK:
                err = terrain_reason(self._terrain_status[0], rows[0])
        if err is not None:
            self._terrain.append(stamp_ns, TerrainRecord(error=err))
            return reason_text((err,))
        row = rows[0]
        self._terrain.append(stamp_ns, TerrainRecord(row, row[3].astype(np.uint8)))
        return ""

    def on_grid_map(self, stamp_ns: int, **fields: Any) -> str:
        """A grid_map_msgs/GridMap: the keyword arguments of grid_map_terrain.elevation_map but the
        stamp and the layer (PipelineConfig.grid_map_layer). Returns "" or what is wrong with it."""
        stamp_ns = int(stamp_ns)
        err = self._refuse_backwards(self._grid_map, GridMapRecord, stamp_ns)
        if err is not None:
            return reason_text((err,))
        self._grid_map.guard.accept(stamp_ns)
        try:
            emap = elevation_map(stamp_ns=stamp_ns, layer=self.config.grid_map_layer, **fields)
        except (GridMapError, QuaternionError, KeyError, IndexError, TypeError, ValueError) as exc:
            err = Reason(ReasonCode.GRID_MAP_BAD, detail=str(exc) if isinstance(exc, GridMapError)
                         else f"grid map is malformed ({exc})")
            self._grid_map.append(stamp_ns, GridMapRecord(error=err))
            return reason_text((err,))
        self._grid_map.append(stamp_ns, GridMapRecord(elevation_map=emap))
        return ""

    def on_odometry(self, stamp_ns: int, frame_id: str, position: Any, orientation_xyzw: Any) -> str:
        """A nav_msgs/Odometry's pose: base_link (the platform centre) in frame_id, position m,
        orientation x, y, z, w. Returns "" or what is wrong with it."""
        stamp_ns = int(stamp_ns)
        err = self._refuse_backwards(self._odometry, OdometryRecord, stamp_ns)
        if err is not None:
            return reason_text((err,))
        p, err = _vector(position, 3, "odometry", "position")
        q = None
        if err is None:
            q, err = _vector(orientation_xyzw, 4, "odometry", "orientation")
        if err is None and p is not None and q is not None:
            norm = float(np.linalg.norm(q))
            if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
                err = Reason(ReasonCode.ODOMETRY_NOT_FINITE)
            elif abs(norm - 1.0) > self.config.quaternion_tolerance:
                err = Reason(ReasonCode.ODOMETRY_BAD_QUATERNION, "", norm)
        self._odometry.guard.accept(stamp_ns)
        record = (OdometryRecord(error=err) if err is not None else
                  OdometryRecord(frame_id=str(frame_id), position=p, orientation_xyzw=q))
        self._odometry.append(stamp_ns, record)
        return "" if err is None else reason_text((err,))

    def _select_map(self, t_ns: int) -> tuple[Optional[ElevationMap], Optional[OdometryRecord], Optional[Reason], bool]:
        """(map, odometry, reason, refuse): the map and the odometry of the cycle at t within
        terrain_timeout, or why not; refuse: the reason is the frames' mismatch (a configuration
        error that makes the cycle UNKNOWN whatever terrain_source says)."""
        rec, err = self._grid_map.select(t_ns)
        if err is not None:
            return None, None, err, False
        odom, err = self._odometry.select(t_ns)
        if err is not None:
            return None, None, err, False
        assert rec is not None and rec.elevation_map is not None and odom is not None
        emap = rec.elevation_map
        if emap.frame_id != odom.frame_id:
            return None, None, Reason(ReasonCode.GRID_MAP_FRAME, detail=(
                f"grid map frame '{emap.frame_id}' is not the odometry's frame '{odom.frame_id}' "
                "(no tf2 here: the map's header.frame_id must equal the odometry's)")), True
        return emap, odom, None, False

    def map_inputs(self, t_ns: int, terrain_err: Optional[Reason]
                   ) -> tuple[Optional[ElevationMap], Optional[OdometryRecord], Optional[Reason], bool]:
        """The map part of the cycle at t (:meth:`select`; `pipeline/batch` asks it per cycle of a
        recording): (map, odometry, reason, refuse) as :meth:`_select_map`, consulted only for
        terrain_source grid_map, or auto when the topic is not usable (`terrain_err`); under auto
        a stack that never received a map has no map reason (the topic's stands)."""
        c = self.config
        if c.terrain_source not in (TerrainSource.GRID_MAP, TerrainSource.AUTO) or (
                c.terrain_source == TerrainSource.AUTO and terrain_err is None):
            return None, None, None, False
        emap, odom, map_err, refuse = self._select_map(t_ns)
        if c.terrain_source == TerrainSource.AUTO and self._grid_map.buffer.newest_stamp is None:
            map_err = None                 # a stack without a map: the topic's reason
        return emap, odom, map_err, refuse

    # --- one cycle's inputs ------------------------------------------------------------------------
    def select(self, now_ns: int) -> tuple[int, Optional[SelectedInputs], list[Reason]]:
        """The inputs of the cycle at time `now_ns` (ns): (t, inputs, reasons). t is the latest
        joint state's stamp (`now_ns` without one); inputs is None when a reason makes the cycle
        UNKNOWN: no or a bad joint state, one older than joint_timeout behind `now_ns`, no fresh
        good terrain, or no fresh good IMU sample when one is required (config.imu_required)."""
        c = self.config
        reasons: list[Reason] = []
        joint = self.joint
        t = int(now_ns)
        if joint is None:
            reasons.append(Reason(ReasonCode.NO_JOINT_STATES))
        else:
            t = joint.stamp_ns
            age = seconds(int(now_ns) - t)
            if joint.error is not None:
                reasons.append(joint.error)
            elif age > c.joint_timeout:
                reasons.append(Reason(ReasonCode.JOINT_STATES_STALE, "", age, c.joint_timeout))
        imu, imu_err = self._imu.select(t)
        if imu_err is not None and self._imu_required:
            reasons.append(imu_err)
        terrain, terrain_err = self._terrain.select(t)
        source = self._terrain_source
        if source == TerrainSource.TOPIC and terrain_err is None:    # the usual case: the topic's sample
            used = USED_TOPIC
            emap, odom = None, None
        else:
            emap, odom, map_err, refuse = self.map_inputs(t, terrain_err)
            used = choose(source, terrain_err is None, self._support_plane_possible, emap is not None)
            reasons.extend(terrain_reasons(source, used, refuse, terrain_err, map_err))
        if used != USED_TOPIC:
            terrain = None
        if used != USED_GRID_MAP:
            emap, odom = None, None
        if reasons or joint is None or (terrain is None and used == USED_TOPIC):
            return t, None, reasons
        return t, SelectedInputs(joint=joint, imu=imu, terrain=terrain, terrain_source=used,
                                 grid_map=emap, odometry=odom), reasons
