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
from rover_stability.model.imu_mounting import remove_lever_arm, rotate_sample
from rover_stability.model.rover_parameters import RoverParams
from rover_stability.pipeline.config import PipelineConfig, TerrainSource
from rover_stability.pipeline.estimation import (
    AngularAccelerationEstimator,
    ImuFrameSample,
    JointAccelerationEstimator,
    StampedBuffer,
    imu_in_heading_frame,
)
from rover_stability.pipeline.grid_map_terrain import ElevationMap, GridMapError, elevation_map
from rover_stability.pipeline.stamps import format_stamp, seconds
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


class StampGuard:
    """Refuses a stamp that is not after the last accepted one of the same input (one per kind)."""

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self.last_accepted: Optional[int] = None

    def check(self, stamp_ns: int) -> str:
        """"" when `stamp_ns` may be accepted, else the reason ("<kind> stamp went backwards ...")."""
        last = self.last_accepted
        if last is not None and not stamp_ns > last:
            return (f"{self.kind} stamp went backwards ({format_stamp(stamp_ns)} s after the last accepted "
                    f"{format_stamp(last)} s)")
        return ""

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
    error: str = ""


@dataclass(frozen=True)
class ImuRecord:
    """One IMU sample in the model's frame and its angular acceleration (3,) rad/s^2, or the
    reason it cannot be used."""

    frame: Optional[ImuFrameSample] = None
    angular_acceleration: Optional[np.ndarray] = None
    error: str = ""


@dataclass(frozen=True)
class TerrainRecord:
    """Ground under each wheel (4,) in physical order RF, RR, LF, LR: heights m, slopes rad,
    contact hints (uint8), or the reason it cannot be used."""

    ground_height: Optional[np.ndarray] = None
    slope_longitudinal: Optional[np.ndarray] = None
    slope_lateral: Optional[np.ndarray] = None
    contact_hint: Optional[np.ndarray] = None
    error: str = ""


@dataclass(frozen=True)
class GridMapRecord:
    """An elevation map (grid_map_terrain.ElevationMap), or the reason it cannot be used."""

    elevation_map: Optional[ElevationMap] = None
    error: str = ""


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


def _vector(value: Any, n: int, what: str) -> tuple[Optional[np.ndarray], str]:
    """(array (n,), "") or (None, reason)."""
    try:
        a = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        return None, f"{what} is not numeric"
    if a.size != n:
        return None, f"{what} has {a.size} values, expected {n}"
    return a, ""


#: Distinct JointState name lists whose joint indices a stage keeps.
_JOINT_INDEX_CACHE_SIZE = 64


def _joint_index(names: list[str], wanted: list[str]) -> tuple[str, str, Optional[np.ndarray]]:
    """(duplicate-name reason, missing-joint reason, indices into `names` of `wanted` (the
    JointState names of frames.JOINTS, in that order)); a reason is "" when there is none, the
    indices None when a joint is missing."""
    duplicate = ""
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        duplicate = f"joint_states has the name '{dup}' twice"
    index = {n: i for i, n in enumerate(names)}
    for joint, name in zip(fr.JOINTS, wanted):
        if name not in index:
            shown = f"'{joint}'" if name == joint else f"'{joint}' (name '{name}')"
            return duplicate, f"joint_states lacks joint {shown}", None
    return duplicate, "", np.array([index[name] for name in wanted], dtype=np.intp)


R = TypeVar("R", ImuRecord, TerrainRecord, GridMapRecord, OdometryRecord)


class _Selector(Generic[R]):
    """A stamp-ordered buffer of one input kind and its timeout."""

    def __init__(self, kind: str, duration: float, timeout: float) -> None:
        self.kind = kind
        self.timeout = float(timeout)
        self.buffer: StampedBuffer[R] = StampedBuffer(duration)

    def select(self, t_ns: int) -> tuple[Optional[R], str]:
        found = self.buffer.latest_at(t_ns)
        if found is None:
            if self.buffer.newest_stamp is None:
                return None, f"no {self.kind} received"
            return None, f"no {self.kind} at or before the joint-state stamp"
        stamp, record = found
        age = seconds(t_ns - stamp)
        if age > self.timeout:
            return None, f"{self.kind} older than {self.timeout:g} s (age {age:.3f} s)"
        if record.error:
            return None, record.error
        return record, ""


class InputStage:
    """Validated inputs of the pipeline (see the module docstring). Stamps are int ns."""

    def __init__(self, params: RoverParams, config: PipelineConfig) -> None:
        self.params = params
        self.config = c = config
        self._joint_est = JointAccelerationEstimator(c.joint_accel_time_constant, c.max_stamp_gap)
        self._ang_est = AngularAccelerationEstimator(c.max_stamp_gap)
        self._guards = {kind: StampGuard(str(kind)) for kind in MessageKind}
        self.joint: Optional[JointRecord] = None
        self._imu: _Selector[ImuRecord] = _Selector("imu", c.buffer_duration, c.imu_timeout)
        self._terrain: _Selector[TerrainRecord] = _Selector("terrain", c.buffer_duration, c.terrain_timeout)
        # the map and the odometry: the terrain input of terrain_source grid_map, within terrain_timeout
        self._grid_map: _Selector[GridMapRecord] = _Selector("grid_map", c.buffer_duration, c.terrain_timeout)
        self._odometry: _Selector[OdometryRecord] = _Selector("odometry", c.buffer_duration, c.terrain_timeout)
        self._names = [c.joint_names[j] for j in fr.JOINTS]      # product joint -> JointState name
        self._joint_index_cache: dict[tuple[str, ...], tuple[str, str, Optional[np.ndarray]]] = {}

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
        if not error:
            pos, vel, error = self._map_joints(list(names), position, velocity)
        if error:
            self.joint = JointRecord(stamp_ns=stamp_ns, error=error)
            return error
        assert pos is not None and vel is not None
        guard.accept(stamp_ns)
        acc, note = self._joint_est.update(stamp_ns, vel)
        if acc is None:
            error = f"estimating joint accelerations ({note})"
        self.joint = JointRecord(stamp_ns=stamp_ns, position=pos, velocity=vel, acceleration=acc, error=error)
        return error

    def _map_joints(self, names: list[str], position: Any, velocity: Any
                    ) -> tuple[Optional[np.ndarray], Optional[np.ndarray], str]:
        try:
            p = np.asarray(position, dtype=float).reshape(-1)
            v = np.asarray(velocity if velocity is not None else [], dtype=float).reshape(-1)
        except (TypeError, ValueError):
            return None, None, "joint_states position/velocity is not numeric"
        duplicate, missing, idx = self._joint_index(names)
        if duplicate:
            return None, None, duplicate
        if p.size != len(names):
            return None, None, f"joint_states has {len(names)} names but {p.size} positions"
        if v.size == 0:
            return None, None, "joint_states has no velocity"
        if v.size != len(names):
            return None, None, f"joint_states has {len(names)} names but {v.size} velocities"
        if missing:
            return None, None, missing
        assert idx is not None
        pos, vel = p[idx], v[idx]
        for what, arr in (("position", pos), ("velocity", vel)):
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                return None, None, f"joint_states {what} of joint '{fr.JOINTS[bad[0]]}' is not finite"
        return pos, vel, ""

    def _joint_index(self, names: list[str]) -> tuple[str, str, Optional[np.ndarray]]:
        """`_joint_index` cached per name list (a driver sends the same one every time)."""
        key = tuple(names)
        found = self._joint_index_cache.get(key)
        if found is None:
            found = _joint_index(names, self._names)
            if len(self._joint_index_cache) >= _JOINT_INDEX_CACHE_SIZE:
                self._joint_index_cache.clear()
            self._joint_index_cache[key] = found
        return found

    def _refuse_backwards(self, selector: _Selector[Any], make: Any, stamp_ns: int) -> str:
        """The stamp guard of a buffered input: a stamp not after the last accepted one is recorded
        as a fault at the last accepted stamp (the buffer stays ordered). Returns the reason."""
        guard = self._guards[MessageKind(selector.kind)]
        err = guard.check(stamp_ns)
        if err:
            assert guard.last_accepted is not None
            selector.buffer.append(guard.last_accepted, make(error=err))
        return err

    def on_imu(self, stamp_ns: int, orientation_xyzw: Any, orientation_covariance0: float,
               angular_velocity_body: Any, linear_acceleration_body: Any) -> str:
        """A sensor_msgs/Imu (REP 145). Returns "" or what is wrong with it."""
        stamp_ns = int(stamp_ns)
        err = self._refuse_backwards(self._imu, ImuRecord, stamp_ns)
        if err:
            return err
        q, e1 = _vector(orientation_xyzw, 4, "imu orientation")
        w, e2 = _vector(angular_velocity_body, 3, "imu angular_velocity")
        f, e3 = _vector(linear_acceleration_body, 3, "imu linear_acceleration")
        err = e1 or e2 or e3
        try:
            no_orientation = float(orientation_covariance0) == -1.0
        except (TypeError, ValueError):
            no_orientation = False
            err = err or "imu orientation_covariance[0] is not numeric"
        if not err and no_orientation:
            err = "imu has no orientation (orientation_covariance[0] = -1)"
        if not err and w is not None and not np.all(np.isfinite(w)):
            err = "imu angular_velocity is not finite"
        if not err and f is not None and not np.all(np.isfinite(f)):
            err = "imu linear_acceleration is not finite"
        frame = None
        mounting = self.config.imu_mounting
        if not err:
            assert q is not None and w is not None and f is not None
            if not mounting.is_identity:        # the sample in the platform's axes (model/imu_mounting.py)
                q, w, f = rotate_sample(mounting, q, w, f)
            try:
                frame = imu_in_heading_frame(q, w, f, self.params.gravity, self.config.quaternion_tolerance)
            except QuaternionError as exc:
                err = f"imu {exc}"
        self._guards[MessageKind.IMU].accept(stamp_ns)     # a bad sample also holds its place in time
        if err or frame is None:
            self._imu.buffer.append(stamp_ns, ImuRecord(error=err))
            return err
        alpha = self._ang_est.update(stamp_ns, frame)
        if any(mounting.xyz):
            # specific force at the platform centre: the lever arm's terms removed (heading frame)
            r = frame.rotation @ mounting.lever_arm
            frame = replace(frame, linear_acceleration=remove_lever_arm(
                frame.linear_acceleration, frame.angular_velocity, alpha, r))
        self._imu.buffer.append(stamp_ns, ImuRecord(frame=frame, angular_acceleration=alpha))
        return ""

    def on_terrain(self, stamp_ns: int, ground_height: Any, slope_longitudinal: Any,
                   slope_lateral: Any, contact_hint: Any) -> str:
        """A rover_stability_msgs/TerrainContact (physical wheel order RF, RR, LF, LR; heights m,
        slopes rad, hints 0 unknown / 1 contact / 2 no contact). Returns "" or what is wrong."""
        stamp_ns = int(stamp_ns)
        err = self._refuse_backwards(self._terrain, TerrainRecord, stamp_ns)
        if err:
            return err
        vals: dict[str, np.ndarray] = {}
        for name, value in (("ground_height", ground_height), ("slope_longitudinal", slope_longitudinal),
                            ("slope_lateral", slope_lateral), ("contact_hint", contact_hint)):
            a, e = _vector(value, 4, f"terrain {name}")
            if e:
                err = e
                break
            assert a is not None
            bad = np.flatnonzero(~np.isfinite(a))
            if bad.size:
                err = f"terrain {name} is not finite at wheel {fr.WHEELS[bad[0]]}"
                break
            if name == "contact_hint":
                bad = np.flatnonzero(~np.isin(a, (0.0, 1.0, 2.0)))
                if bad.size:
                    err = f"terrain contact_hint must be 0, 1 or 2, got {a[bad[0]]:g} at wheel {fr.WHEELS[bad[0]]}"
                    break
                a = a.astype(np.uint8)
            vals[name] = a
        self._guards[MessageKind.TERRAIN].accept(stamp_ns)
        if err:
            self._terrain.buffer.append(stamp_ns, TerrainRecord(error=err))
            return err
        self._terrain.buffer.append(stamp_ns, TerrainRecord(
            ground_height=vals["ground_height"], slope_longitudinal=vals["slope_longitudinal"],
            slope_lateral=vals["slope_lateral"], contact_hint=vals["contact_hint"]))
        return ""

    def on_grid_map(self, stamp_ns: int, **fields: Any) -> str:
        """A grid_map_msgs/GridMap: the keyword arguments of grid_map_terrain.elevation_map but the
        stamp and the layer (PipelineConfig.grid_map_layer). Returns "" or what is wrong with it."""
        stamp_ns = int(stamp_ns)
        err = self._refuse_backwards(self._grid_map, GridMapRecord, stamp_ns)
        if err:
            return err
        self._guards[MessageKind.GRID_MAP].accept(stamp_ns)
        try:
            emap = elevation_map(stamp_ns=stamp_ns, layer=self.config.grid_map_layer, **fields)
        except (GridMapError, QuaternionError, KeyError, IndexError, TypeError, ValueError) as exc:
            err = str(exc) if isinstance(exc, GridMapError) else f"grid map is malformed ({exc})"
            self._grid_map.buffer.append(stamp_ns, GridMapRecord(error=err))
            return err
        self._grid_map.buffer.append(stamp_ns, GridMapRecord(elevation_map=emap))
        return ""

    def on_odometry(self, stamp_ns: int, frame_id: str, position: Any, orientation_xyzw: Any) -> str:
        """A nav_msgs/Odometry's pose: base_link (the platform centre) in frame_id, position m,
        orientation x, y, z, w. Returns "" or what is wrong with it."""
        stamp_ns = int(stamp_ns)
        err = self._refuse_backwards(self._odometry, OdometryRecord, stamp_ns)
        if err:
            return err
        p, e1 = _vector(position, 3, "odometry position")
        q, e2 = _vector(orientation_xyzw, 4, "odometry orientation")
        err = e1 or e2
        if not err and p is not None and q is not None:
            if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
                err = "odometry pose is not finite"
            elif abs(float(np.linalg.norm(q)) - 1.0) > self.config.quaternion_tolerance:
                err = f"odometry orientation is not a unit quaternion (|q| = {float(np.linalg.norm(q)):.6f})"
        self._guards[MessageKind.ODOMETRY].accept(stamp_ns)
        record = (OdometryRecord(error=err) if err else
                  OdometryRecord(frame_id=str(frame_id), position=p, orientation_xyzw=q))
        self._odometry.buffer.append(stamp_ns, record)
        return err

    def _select_map(self, t_ns: int) -> tuple[Optional[ElevationMap], Optional[OdometryRecord], str, bool]:
        """(map, odometry, reason, refuse): the map and the odometry of the cycle at t within
        terrain_timeout, or why not; refuse: the reason is the frames' mismatch (a configuration
        error that makes the cycle UNKNOWN whatever terrain_source says)."""
        rec, err = self._grid_map.select(t_ns)
        if err:
            return None, None, err, False
        odom, err = self._odometry.select(t_ns)
        if err:
            return None, None, err, False
        assert rec is not None and rec.elevation_map is not None and odom is not None
        emap = rec.elevation_map
        if emap.frame_id != odom.frame_id:
            return None, None, (f"grid map frame '{emap.frame_id}' is not the odometry's frame '{odom.frame_id}' "
                                "(no tf2 here: the map's header.frame_id must equal the odometry's)"), True
        return emap, odom, "", False

    # --- one cycle's inputs ------------------------------------------------------------------------
    def select(self, now_ns: int) -> tuple[int, Optional[SelectedInputs], list[str]]:
        """The inputs of the cycle at time `now_ns` (ns): (t, inputs, reasons). t is the latest
        joint state's stamp (`now_ns` without one); inputs is None when a reason makes the cycle
        UNKNOWN: no or a bad joint state, one older than joint_timeout behind `now_ns`, no fresh
        good terrain, or no fresh good IMU sample when one is required (config.imu_required)."""
        c = self.config
        reasons: list[str] = []
        joint = self.joint
        t = int(now_ns)
        if joint is None:
            reasons.append("no joint_states received")
        else:
            t = joint.stamp_ns
            age = seconds(int(now_ns) - t)
            if joint.error:
                reasons.append(joint.error)
            elif age > c.joint_timeout:
                reasons.append(f"joint_states older than {c.joint_timeout:g} s (age {age:.3f} s)")
        imu, imu_err = self._imu.select(t)
        if imu_err and c.imu_required:
            reasons.append(imu_err)
        terrain, terrain_err = self._terrain.select(t)
        emap, odom, map_err, refuse = None, None, "", False
        if c.terrain_source in (TerrainSource.GRID_MAP, TerrainSource.AUTO) and (
                c.terrain_source == TerrainSource.GRID_MAP or terrain_err):
            emap, odom, map_err, refuse = self._select_map(t)
            if c.terrain_source == TerrainSource.AUTO and self._grid_map.buffer.newest_stamp is None:
                map_err = ""                   # a stack without a map: the topic's reason
        used = choose(c.terrain_source, not terrain_err, c.support_plane_possible, emap is not None)
        if refuse:
            reasons.append(map_err)
        elif not used:
            reasons.append(map_err if c.terrain_source == TerrainSource.GRID_MAP else
                           "; ".join(r for r in (terrain_err, map_err) if r))
        if used != USED_TOPIC:
            terrain = None
        if used != USED_GRID_MAP:
            emap, odom = None, None
        if reasons or joint is None or (terrain is None and used == USED_TOPIC):
            return t, None, reasons
        return t, SelectedInputs(joint=joint, imu=imu, terrain=terrain, terrain_source=used,
                                 grid_map=emap, odometry=odom), reasons
