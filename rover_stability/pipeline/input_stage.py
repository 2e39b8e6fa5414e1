"""The pipeline's input stage (pure numpy, no ROS): validate and keep the latest inputs.

Each input (a sensor_msgs/JointState, a REP 145 sensor_msgs/Imu, a TerrainContact) arrives as
plain values with its header stamp (int ns). The stage validates it (never raising on bad data:
a bad message is recorded with its reason), estimates the joint and angular accelerations
(estimation.py) and keeps the IMU and terrain samples in stamp-ordered buffers.
:meth:`InputStage.select` then picks the inputs of the cycle at a joint-state stamp: the latest
IMU and terrain samples stamped at or before it, each within its timeout, or the reasons why not.
"""
from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any, Generic, Optional, TypeVar

import numpy as np

from rover_stability.model import frames as fr
from rover_stability.model.attitude import QuaternionError
from rover_stability.model.rover_parameters import RoverParams
from rover_stability.pipeline.config import PipelineConfig, TerrainSource
from rover_stability.pipeline.estimation import (
    AngularFilterState,
    ImuFrameSample,
    JointFilterState,
    StampedBuffer,
    angular_accelerations,
    at_platform_centre,
    imu_in_heading_frame,
    joint_accelerations,
    mounted_in_platform_axes,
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


class StampGuard:
    """Refuses a stamp that is not after the last accepted one of the same input (one per kind)."""

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self.last_accepted: Optional[int] = None

    def check(self, stamp_ns: int) -> Optional[Reason]:
        """None when `stamp_ns` may be accepted, else the reason ("<kind> stamp went backwards ...")."""
        last = self.last_accepted
        if last is not None and not stamp_ns > last:
            return Reason(_CODES[self.kind][_BACKWARDS], "", stamp_ns, last)
        return None

    def accept(self, stamp_ns: int) -> None:
        self.last_accepted = stamp_ns


@dataclass(frozen=True)
class JointRecord:
    """The latest joint state: positions, velocities (12,) rad, rad/s and the estimated
    accelerations (12,) rad/s^2 in frames.JOINTS order, or the reason it cannot be used."""

    stamp_ns: int
    position: Optional[np.ndarray] = None
    velocity: Optional[np.ndarray] = None
    acceleration: Optional[np.ndarray] = None
    error: Optional[Reason] = None


@dataclass(frozen=True)
class ImuRecord:
    """One IMU sample in the model's frame and its angular acceleration (3,) rad/s^2, or the
    reason it cannot be used."""

    frame: Optional[ImuFrameSample] = None
    angular_acceleration: Optional[np.ndarray] = None
    error: Optional[Reason] = None


@dataclass(frozen=True)
class TerrainRecord:
    """Ground under each wheel (4,) in physical order RF, RR, LF, LR: heights m, slopes rad,
    contact hints (uint8), or the reason it cannot be used."""

    ground_height: Optional[np.ndarray] = None
    slope_longitudinal: Optional[np.ndarray] = None
    slope_lateral: Optional[np.ndarray] = None
    contact_hint: Optional[np.ndarray] = None
    error: Optional[Reason] = None


@dataclass(frozen=True)
class GridMapRecord:
    """An elevation map (grid_map_terrain.ElevationMap), or the reason it cannot be used."""

    elevation_map: Optional[ElevationMap] = None
    error: Optional[Reason] = None


@dataclass(frozen=True)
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


#: Distinct JointState name lists whose joint indices a stage keeps.
_JOINT_INDEX_CACHE_SIZE = 64


#: (duplicate-name reason, missing-joint reason, indices) of a JointState name list
_JointIndex = tuple[Optional[Reason], Optional[Reason], Optional[np.ndarray]]


def _joint_index(names: list[str], wanted: list[str]) -> _JointIndex:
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


def map_joints(names: list[str], position: Any, velocity: Any, index: _JointIndex
               ) -> tuple[Optional[np.ndarray], Optional[np.ndarray], Optional[Reason]]:
    """A JointState's positions and velocities (12,) in frames.JOINTS order, or the reason it is
    refused (index: _joint_index of its names): the one validation of a joint state, the node's
    per message and evaluate's for the messages its vectorised check does not pass."""
    try:
        p = np.asarray(position, dtype=float).reshape(-1)
        v = np.asarray(velocity if velocity is not None else [], dtype=float).reshape(-1)
    except (TypeError, ValueError):
        return None, None, Reason(ReasonCode.JOINT_STATES_NOT_NUMERIC, "position/velocity")
    duplicate, missing, idx = index
    if duplicate is not None:
        return None, None, duplicate
    if p.size != len(names):
        return None, None, Reason(ReasonCode.JOINT_STATES_WRONG_SIZE, "positions", p.size, len(names))
    if v.size == 0:
        return None, None, Reason(ReasonCode.JOINT_STATES_NO_VELOCITY)
    if v.size != len(names):
        return None, None, Reason(ReasonCode.JOINT_STATES_WRONG_SIZE, "velocities", v.size, len(names))
    if missing is not None:
        return None, None, missing
    assert idx is not None
    pos, vel = p[idx], v[idx]
    for what, arr in (("position", pos), ("velocity", vel)):
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            return None, None, Reason(ReasonCode.JOINT_NOT_FINITE, fr.JOINTS[bad[0]], detail=what)
    return pos, vel, None


def imu_sample(params: RoverParams, config: PipelineConfig, orientation_xyzw: Any, orientation_covariance0: float,
               angular_velocity_body: Any, linear_acceleration_body: Any
               ) -> tuple[Optional[ImuFrameSample], Optional[Reason]]:
    """A sensor_msgs/Imu (REP 145) in the model's heading frame (mounting removed, the lever arm
    not yet: it needs the angular acceleration), or the reason it is refused: the one validation
    of an IMU sample, the node's per message and evaluate's for the samples its vectorised check
    does not pass."""
    q, e1 = _vector(orientation_xyzw, 4, "imu", "orientation")
    w, e2 = _vector(angular_velocity_body, 3, "imu", "angular_velocity")
    f, e3 = _vector(linear_acceleration_body, 3, "imu", "linear_acceleration")
    err = e1 or e2 or e3
    try:
        no_orientation = float(orientation_covariance0) == -1.0
    except (TypeError, ValueError):
        no_orientation = False
        err = err or Reason(ReasonCode.IMU_NOT_NUMERIC, "orientation_covariance[0]")
    if err is None and no_orientation:
        err = Reason(ReasonCode.IMU_NO_ORIENTATION)
    if err is None and w is not None and not np.all(np.isfinite(w)):
        err = Reason(ReasonCode.IMU_NOT_FINITE, "angular_velocity")
    if err is None and f is not None and not np.all(np.isfinite(f)):
        err = Reason(ReasonCode.IMU_NOT_FINITE, "linear_acceleration")
    if err is not None:
        return None, err
    assert q is not None and w is not None and f is not None
    mounting = config.imu_mounting
    if not mounting.is_identity:        # the sample in the platform's axes (model/imu_mounting.py)
        qs, ws, fs = mounted_in_platform_axes(mounting, q[None, :], w[None, :], f[None, :])
        q, w, f = qs[0], ws[0], fs[0]
    try:
        return imu_in_heading_frame(q, w, f, params.gravity, config.quaternion_tolerance), None
    except QuaternionError as exc:
        return None, Reason(ReasonCode.IMU_BAD_QUATERNION, "orientation", detail=str(exc))


def terrain_sample(ground_height: Any, slope_longitudinal: Any, slope_lateral: Any, contact_hint: Any
                   ) -> tuple[dict[str, np.ndarray], Optional[Reason]]:
    """A TerrainContact's fields (4,) each (contact_hint uint8), or the reason it is refused: the
    one validation of a terrain sample (the node's per message, evaluate's for the samples its
    vectorised check does not pass)."""
    vals: dict[str, np.ndarray] = {}
    for name, value in (("ground_height", ground_height), ("slope_longitudinal", slope_longitudinal),
                        ("slope_lateral", slope_lateral), ("contact_hint", contact_hint)):
        a, e = _vector(value, 4, "terrain", name)
        if e is not None:
            return vals, e
        assert a is not None
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            return vals, Reason(ReasonCode.TERRAIN_NOT_FINITE, fr.WHEELS[bad[0]], detail=name)
        if name == "contact_hint":
            bad = np.flatnonzero(~np.isin(a, (0.0, 1.0, 2.0)))
            if bad.size:
                return vals, Reason(ReasonCode.TERRAIN_BAD_HINT, fr.WHEELS[bad[0]], float(a[bad[0]]))
            a = a.astype(np.uint8)
        vals[name] = a
    return vals, None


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
    """A stamp-ordered buffer of one input kind and its timeout."""

    def __init__(self, kind: str, duration: float, timeout: float) -> None:
        self.kind = kind
        self.timeout = float(timeout)
        self.buffer: StampedBuffer[R] = StampedBuffer(duration)

    def select(self, t_ns: int) -> tuple[Optional[R], Optional[Reason]]:
        found = self.buffer.latest_at(t_ns)
        codes = _CODES[self.kind]
        if found is None:
            if self.buffer.newest_stamp is None:
                return None, Reason(codes[_MISSING])
            return None, Reason(codes[_NOT_BEFORE])
        stamp, record = found
        age = seconds(t_ns - stamp)
        if age > self.timeout:
            return None, Reason(codes[_STALE], "", age, self.timeout)
        if record.error is not None:
            return None, record.error
        return record, None


class InputStage:
    """Validated inputs of the pipeline (see the module docstring). Stamps are int ns."""

    def __init__(self, params: RoverParams, config: PipelineConfig) -> None:
        self.params = params
        self.config = c = config
        self._joint_filter = JointFilterState()
        self._angular_filter = AngularFilterState()
        self._guards = {kind: StampGuard(str(kind)) for kind in MessageKind}
        self.joint: Optional[JointRecord] = None
        self._imu: _Selector[ImuRecord] = _Selector("imu", c.buffer_duration, c.imu_timeout)
        self._terrain: _Selector[TerrainRecord] = _Selector("terrain", c.buffer_duration, c.terrain_timeout)
        # the map and the odometry: the terrain input of terrain_source grid_map, within terrain_timeout
        self._grid_map: _Selector[GridMapRecord] = _Selector("grid_map", c.buffer_duration, c.terrain_timeout)
        self._odometry: _Selector[OdometryRecord] = _Selector("odometry", c.buffer_duration, c.terrain_timeout)
        self._names = [c.joint_names[j] for j in fr.JOINTS]      # product joint -> JointState name
        self._joint_index_cache: dict[tuple[str, ...], _JointIndex] = {}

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
        guard = self._guards[MessageKind.JOINT_STATES]
        error = guard.check(stamp_ns)
        pos = vel = None
        if error is None:
            pos, vel, error = self._map_joints(list(names), position, velocity)
        if error is not None:
            self.joint = JointRecord(stamp_ns=stamp_ns, error=error)
            return reason_text((error,))
        assert pos is not None and vel is not None
        guard.accept(stamp_ns)
        c = self.config
        accs, gap, self._joint_filter = joint_accelerations(
            np.array([stamp_ns], dtype=np.int64), vel[None, :], self._joint_filter,
            time_constant=c.joint_accel_time_constant, max_gap=c.max_stamp_gap)
        acc: Optional[np.ndarray] = accs[0]
        if np.isnan(accs[0, 0]):  # none yet: the first joint state (gap NaN) or the first after a gap (s)
            acc = None
            error = Reason(ReasonCode.JOINT_ACCELERATION_PENDING, "", float(gap[0]))
        self.joint = JointRecord(stamp_ns=stamp_ns, position=pos, velocity=vel, acceleration=acc, error=error)
        return "" if error is None else reason_text((error,))

    def _map_joints(self, names: list[str], position: Any, velocity: Any
                    ) -> tuple[Optional[np.ndarray], Optional[np.ndarray], Optional[Reason]]:
        return map_joints(names, position, velocity, self._joint_index(names))

    def _joint_index(self, names: list[str]) -> _JointIndex:
        """`_joint_index` cached per name list (a driver sends the same one every time)."""
        key = tuple(names)
        found = self._joint_index_cache.get(key)
        if found is None:
            found = _joint_index(names, self._names)
            if len(self._joint_index_cache) >= _JOINT_INDEX_CACHE_SIZE:
                self._joint_index_cache.clear()
            self._joint_index_cache[key] = found
        return found

    def _refuse_backwards(self, selector: _Selector[Any], make: Any, stamp_ns: int) -> Optional[Reason]:
        """The stamp guard of a buffered input: a stamp not after the last accepted one is recorded
        as a fault at the last accepted stamp (the buffer stays ordered). Returns the reason."""
        guard = self._guards[MessageKind(selector.kind)]
        err = guard.check(stamp_ns)
        if err is not None:
            assert guard.last_accepted is not None
            selector.buffer.append(guard.last_accepted, make(error=err))
        return err

    def on_imu(self, stamp_ns: int, orientation_xyzw: Any, orientation_covariance0: float,
               angular_velocity_body: Any, linear_acceleration_body: Any) -> str:
        """A sensor_msgs/Imu (REP 145). Returns "" or what is wrong with it."""
        stamp_ns = int(stamp_ns)
        err = self._refuse_backwards(self._imu, ImuRecord, stamp_ns)
        if err is not None:
            return reason_text((err,))
        frame, err = imu_sample(self.params, self.config, orientation_xyzw, orientation_covariance0,
                                angular_velocity_body, linear_acceleration_body)
        mounting = self.config.imu_mounting
        self._guards[MessageKind.IMU].accept(stamp_ns)     # a bad sample also holds its place in time
        if err is not None or frame is None:
            self._imu.buffer.append(stamp_ns, ImuRecord(error=err))
            return reason_text(() if err is None else (err,))
        alphas, self._angular_filter = angular_accelerations(
            np.array([stamp_ns], dtype=np.int64), frame.angular_velocity_world[None, :], np.array([frame.heading]),
            self._angular_filter, max_gap=self.config.max_stamp_gap)
        alpha = alphas[0]
        if any(mounting.xyz):
            # specific force at the platform centre: the lever arm's terms removed (heading frame)
            frame = replace(frame, linear_acceleration=at_platform_centre(
                mounting, frame.rotation[None], frame.linear_acceleration[None], frame.angular_velocity[None],
                alpha[None])[0])
        self._imu.buffer.append(stamp_ns, ImuRecord(frame=frame, angular_acceleration=alpha))
        return ""

    def on_terrain(self, stamp_ns: int, ground_height: Any, slope_longitudinal: Any,
                   slope_lateral: Any, contact_hint: Any) -> str:
        """A rover_stability_msgs/TerrainContact (physical wheel order RF, RR, LF, LR; heights m,
        slopes rad, hints 0 unknown / 1 contact / 2 no contact). Returns "" or what is wrong."""
        stamp_ns = int(stamp_ns)
        err = self._refuse_backwards(self._terrain, TerrainRecord, stamp_ns)
        if err is not None:
            return reason_text((err,))
        vals, err = terrain_sample(ground_height, slope_longitudinal, slope_lateral, contact_hint)
        self._guards[MessageKind.TERRAIN].accept(stamp_ns)
        if err is not None:
            self._terrain.buffer.append(stamp_ns, TerrainRecord(error=err))
            return reason_text((err,))
        self._terrain.buffer.append(stamp_ns, TerrainRecord(
            ground_height=vals["ground_height"], slope_longitudinal=vals["slope_longitudinal"],
            slope_lateral=vals["slope_lateral"], contact_hint=vals["contact_hint"]))
        return ""

    def on_grid_map(self, stamp_ns: int, **fields: Any) -> str:
        """A grid_map_msgs/GridMap: the keyword arguments of grid_map_terrain.elevation_map but the
        stamp and the layer (PipelineConfig.grid_map_layer). Returns "" or what is wrong with it."""
        stamp_ns = int(stamp_ns)
        err = self._refuse_backwards(self._grid_map, GridMapRecord, stamp_ns)
        if err is not None:
            return reason_text((err,))
        self._guards[MessageKind.GRID_MAP].accept(stamp_ns)
        try:
            emap = elevation_map(stamp_ns=stamp_ns, layer=self.config.grid_map_layer, **fields)
        except (GridMapError, QuaternionError, KeyError, IndexError, TypeError, ValueError) as exc:
            err = Reason(ReasonCode.GRID_MAP_BAD, detail=str(exc) if isinstance(exc, GridMapError)
                         else f"grid map is malformed ({exc})")
            self._grid_map.buffer.append(stamp_ns, GridMapRecord(error=err))
            return reason_text((err,))
        self._grid_map.buffer.append(stamp_ns, GridMapRecord(elevation_map=emap))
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
        self._guards[MessageKind.ODOMETRY].accept(stamp_ns)
        record = (OdometryRecord(error=err) if err is not None else
                  OdometryRecord(frame_id=str(frame_id), position=p, orientation_xyzw=q))
        self._odometry.buffer.append(stamp_ns, record)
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
        if imu_err is not None and c.imu_required:
            reasons.append(imu_err)
        terrain, terrain_err = self._terrain.select(t)
        emap, odom, map_err, refuse = self.map_inputs(t, terrain_err)
        used = choose(c.terrain_source, terrain_err is None, c.support_plane_possible, emap is not None)
        reasons.extend(terrain_reasons(c.terrain_source, used, refuse, terrain_err, map_err))
        if used != USED_TOPIC:
            terrain = None
        if used != USED_GRID_MAP:
            emap, odom = None, None
        if reasons or joint is None or (terrain is None and used == USED_TOPIC):
            return t, None, reasons
        return t, SelectedInputs(joint=joint, imu=imu, terrain=terrain, terrain_source=used,
                                 grid_map=emap, odometry=odom), reasons
