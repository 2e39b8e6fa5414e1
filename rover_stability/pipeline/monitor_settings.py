"""The ``stability_monitor`` node's parameters, ROS-free: specs, validation, params files.

:data:`SPECS` is the single list (name, default, description, range/choices, read-only) that the
node declares (ros/parameters.py adds the rcl_interfaces descriptors), that
:func:`settings_from_values` validates, that the offline tools read params files against
(:func:`node_settings`) and that docs/reference.md's parameter table is generated from
(tools/reference_docs.py). Validation errors name the parameter (:class:`ParameterValueError`).
"""
from __future__ import annotations

import copy
import enum
import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

from rover_stability.model.frames import JOINTS
from rover_stability.model.imu_mounting import ImuMounting
from rover_stability.model.margins import LevelConfig
from rover_stability.model.rover_model import BACKENDS, CONVENTIONS
from rover_stability.model.rover_parameters import ParameterError, RoverParams, default_config_path, load_params
from rover_stability.pipeline.config import (
    ACCELERATION_SOURCES,
    ATTITUDE_SOURCES,
    CRITERIA,
    TERRAIN_SOURCES,
    ConfigError,
    PipelineConfig,
    one_of,
)

#: The node's name and the section of its params file.
NODE_NAME = "stability_monitor"


class CycleMode(enum.StrEnum):
    """When the node runs a cycle (parameter cycle_mode)."""

    ON_JOINT_STATE = "on_joint_state"
    TIMER = "timer"


class SyncPolicy(enum.StrEnum):
    """How the node pairs a joint state with the other inputs (parameter sync_policy)."""

    LATEST = "latest"
    STAMP = "stamp"


class Reliability(enum.StrEnum):
    """Reliability of the input subscriptions (parameter input_reliability)."""

    BEST_EFFORT = "best_effort"
    RELIABLE = "reliable"


class ExecutorKind(enum.StrEnum):
    """The node's rclpy executor (parameter executor; ros/spinner.create_executor)."""

    EVENTS = "events"
    SINGLE_THREADED = "single_threaded"


CYCLE_MODES: tuple[str, ...] = tuple(CycleMode)
SYNC_POLICIES: tuple[str, ...] = tuple(SyncPolicy)
RELIABILITIES: tuple[str, ...] = tuple(Reliability)
EXECUTORS: tuple[str, ...] = tuple(ExecutorKind)


class ParameterValueError(ValueError):
    """A node parameter holds a bad value; `name` is the parameter."""

    def __init__(self, name: str, detail: str) -> None:
        super().__init__(f"parameter '{name}': {detail}")
        self.name = name
        self.detail = detail


@dataclass(frozen=True)
class ParamSpec:
    """One node parameter. `low`/`high`: inclusive range (numbers); `choices`: allowed strings."""

    name: str
    default: Any
    description: str
    read_only: bool = False
    low: Optional[float] = None
    high: Optional[float] = None
    choices: tuple[str, ...] = ()


def _default_rover_config() -> str:
    try:
        return str(default_config_path())
    except ParameterError:
        return ""


SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("autostart", True, "configure and activate the lifecycle node at start; false: wait for a "
              "lifecycle manager (change_state service)", read_only=True),
    ParamSpec("joint_states_topic", "/joint_states", "input sensor_msgs/JointState topic", read_only=True),
    ParamSpec("imu_topic", "/imu/data", "input sensor_msgs/Imu topic (REP 145)", read_only=True),
    ParamSpec("terrain_topic", "/terrain", "input rover_stability_msgs/TerrainContact topic", read_only=True),
    ParamSpec("grid_map_topic", "/elevation_map", "input grid_map_msgs/GridMap topic (the elevation map; "
              "terrain_source grid_map or auto)", read_only=True),
    ParamSpec("grid_map_layer", "elevation", "the GridMap layer holding the elevation (m); normal layers "
              "normal_x/y/z give the slopes when present", read_only=True),
    ParamSpec("odom_topic", "/odom", "input nav_msgs/Odometry topic: the pose of base_link (the platform "
              "centre) in the elevation map's frame", read_only=True),
    ParamSpec("input_reliability", "best_effort", "reliability of the input subscriptions (best_effort = "
              "sensor-data QoS; reliable for replay)", read_only=True, choices=RELIABILITIES),
    ParamSpec("input_depth", 5, "history depth of the input subscriptions (keep last)", read_only=True,
              low=1, high=100000),
    ParamSpec("output_depth", 10, "history depth of the RELIABLE numeric output topics (the margin topic "
              "is TRANSIENT_LOCAL with depth 1)", read_only=True, low=1, high=100000),
    ParamSpec("frame_id", "base_stabilized", "header.frame_id of the outputs: gravity-aligned frame at the "
              "platform centre, REP 103 axes, turned with the platform's heading", read_only=True),
    ParamSpec("cycle_mode", "on_joint_state", "when to run a cycle: on every joint state, or on a timer",
              read_only=True, choices=CYCLE_MODES),
    ParamSpec("cycle_rate_hz", 50.0, "cycle rate when cycle_mode = timer (Hz)", read_only=True,
              low=0.1, high=1000.0),
    ParamSpec("sync_policy", "latest", "latest: process a joint state at once; stamp: hold it until every "
              "needed input has a message stamped at or after it, or sync_timeout passed (replay)",
              read_only=True, choices=SYNC_POLICIES),
    ParamSpec("sync_timeout", 0.1, "longest wall time a joint state is held under sync_policy = stamp (s)",
              read_only=True, low=0.0, high=10.0),
    ParamSpec("diagnostics_period", 1.0, "period of /diagnostics (s)", read_only=True, low=0.05, high=60.0),
    ParamSpec("loss_warn_fraction", 0.01, "the inputs status of /diagnostics turns WARN while an input loses "
              "more than this fraction of its messages in a diagnostics period (publication sequence gaps)",
              read_only=True, low=0.0, high=1.0),
    ParamSpec("executor", "events", "rclpy executor of the node: events (rclpy.experimental.EventsExecutor, "
              "the fastest) or single_threaded (rclpy's SingleThreadedExecutor)", read_only=True,
              choices=EXECUTORS),
    ParamSpec("warning_throttle", 2.0, "a warning about one kind of bad input is logged at most once per "
              "this many seconds (s)", read_only=True, low=0.0, high=3600.0),
    ParamSpec("rover_config", _default_rover_config(), "rover parameter YAML (default: the installed "
              "config/rover.yaml)"),
    ParamSpec("gravity", 0.0, "gravity override (m/s^2); 0 = the rover_config value (3.63, Mars)",
              low=0.0, high=100.0),
    ParamSpec("joint_names", list(JOINTS), "the 12 sensor_msgs/JointState names, in the order "
              + ", ".join(JOINTS)),
    ParamSpec("attitude_source", "imu", "platform attitude from the IMU orientation, or kinematic: the "
              "rover's rest pose computed from joints and terrain (three or four wheels on their ground, none "
              "below; model/rest_pose.py, docs/departures.md row 15)", choices=ATTITUDE_SOURCES),
    ParamSpec("acceleration_source", "imu", "platform linear acceleration from the IMU or from the front "
              "wheels' acceleration (wheels)", choices=ACCELERATION_SOURCES),
    ParamSpec("convention", "physical", "dynamics convention of the model", choices=CONVENTIONS),
    ParamSpec("model_backend", "auto", "implementation of the model: numba (the compiled kernel), numpy (the "
              "vectorised reference, no numba loaded: ~100 MB less memory, ~10x slower step) or auto (numba unless "
              "ROVER_STABILITY_FASTPATH=0); same results", read_only=True, choices=BACKENDS),
    ParamSpec("imu_timeout", 0.2, "max age of the IMU sample behind the joint-state stamp (s)",
              low=0.0, high=3600.0),
    ParamSpec("terrain_timeout", 1.0, "max age of the terrain sample behind the joint-state stamp (s)",
              low=0.0, high=3600.0),
    ParamSpec("joint_timeout", 0.2, "max age of the joint state behind the cycle time in timer mode (s)",
              low=0.0, high=3600.0),
    ParamSpec("quaternion_tolerance", 1e-3, "accepted deviation of the IMU quaternion's norm from 1",
              low=0.0, high=0.5),
    ParamSpec("joint_accel_time_constant", 0.02, "time constant of the joint-acceleration low-pass (s); "
              "0 = raw backward difference (lag tau + dt/2)", low=0.0, high=10.0),
    ParamSpec("max_stamp_gap", 0.5, "a gap between consecutive joint states / IMU samples above this "
              "restarts the acceleration estimators (s)", low=0.0, high=3600.0),
    ParamSpec("time_jump_tolerance", 1.0, "a stamp of any input more than this behind the newest one is a "
              "jump back in time: buffers and estimators are cleared, the node resumes on the new timeline (s)",
              low=0.0, high=1e9),
    ParamSpec("level_warn", 0.05, "WARN at or below this minimum margin per weight (m)", low=0.0, high=100.0),
    ParamSpec("level_alarm", 0.02, "ALARM at or below this minimum margin per weight (m)", low=0.0, high=100.0),
    ParamSpec("level_hysteresis", 0.005, "a level is left only this far above its threshold (m)",
              low=0.0, high=100.0),
    ParamSpec("level_min_duration", 0.5, "a lower level is entered only after holding this long (s)",
              low=0.0, high=3600.0),
    ParamSpec("level_reached_tolerance", 1e-9, "minimum margin per weight (m) at or below which the universal "
              "moment has reached a critical moment (ALARM)", low=0.0, high=1.0),
    ParamSpec("criterion", "thesis", "what drives the level and time_to_tip: the thesis margin per weight, or "
              "the minimum of a peer criterion (dynamic_margin, static_margin, energy_margin in m; "
              "force_angle divided by the weight, rad) against the same level_* thresholds",
              choices=CRITERIA),
    ParamSpec("time_to_tip_window", 2.0, "sliding window of the time-to-tip least-squares fit (s)",
              low=0.01, high=3600.0),
    ParamSpec("time_to_tip_order", 1, "order of the time-to-tip fit: 1 linear, 2 quadratic", low=1, high=2),
    ParamSpec("acceleration_envelope", True, "publish /stability/acceleration_limits: the admissible ax, ay "
              "ranges keeping margin_min/W above level_alarm (closed form; physical convention only: "
              "the thesis convention publishes NaN limits); false: NaN limits"),
    ParamSpec("time_to_tip_warn", 0.0, "WARN early when the predicted time to tip is below this and the "
              "level would otherwise be OK (s); 0 = off", low=0.0, high=3600.0),
    ParamSpec("contact_height_tolerance", 0.02, "a wheel whose contact point is more than this above its "
              "ground at the cycle's attitude (IMU: the rover resting on its lowest contact; kinematic: the "
              "rest pose) is off the ground: it leaves the force solution and the support polygon (m); 0.02 m covers "
              "an IMU tilt error of 0.5-1 deg over the 0.57 m wheelbase plus about 1 cm of terrain noise, well "
              "below a lifted leg (6 cm and more)",
              low=0.0, high=1.0),
    ParamSpec("terrain_source", "auto", "where the ground comes from: topic (the terrain topic), support_plane "
              "(the plane through the wheel contacts from the joints and the IMU attitude), grid_map (the "
              "elevation map under the wheels at the odometry's pose) or auto (the topic while it is fresh, "
              "else a fresh map, else the support plane)", choices=TERRAIN_SOURCES),
    ParamSpec("imu_mounting_xyz", [0.0, 0.0, 0.0], "position of the IMU frame in base_link (m, REP 103), "
              "as the URDF joint origin of the IMU"),
    ParamSpec("imu_mounting_rpy", [0.0, 0.0, 0.0], "orientation of the IMU frame in base_link (rad, "
              "R = Rz(yaw) Ry(pitch) Rx(roll), as a URDF joint origin)"),
    ParamSpec("auth_key_file", "", "file holding the key (readable only by its owner: chmod 600) of the HMAC-SHA256 "
              "auth_code on /stability/margin and /stability/acceleration_limits; the supervisor acts only on "
              "margins signed with it (docs/reliability.md: Trust); empty = unsigned, any DDS participant may "
              "publish the margin",
              read_only=True),
    ParamSpec("liveliness_lease", 0.5, "AUTOMATIC liveliness lease of the margin and acceleration-limits "
              "publishers (s): a supervisor drops a killed monitor's publisher after it; 0 = none (infinite)",
              read_only=True, low=0.0, high=3600.0),
    ParamSpec("markers_rate_hz", 10.0, "rate of /stability/markers (visualization_msgs/MarkerArray of the "
              "newest cycle, on a timer off the fast cycle, made only while the topic has a subscriber) "
              "(Hz); 0 = not published", read_only=True,
              low=0.0, high=100.0),
    ParamSpec("sensitivity_rate_hz", 10.0, "rate of /stability/margin_sensitivity (MarginSensitivity: "
              "d margin_min_per_weight / d joint of the newest known cycle, docs/advisor.md; computed only "
              "while the topic has a subscriber) (Hz); 0 = not published", read_only=True, low=0.0, high=100.0),
)

#: PipelineConfig field (ConfigError.field prefix) -> node parameter.
_FIELD_TO_PARAM = {"levels.warn": "level_warn", "levels.alarm": "level_alarm",
                   "levels.hysteresis": "level_hysteresis", "levels.min_duration": "level_min_duration",
                   "levels.reached_tolerance": "level_reached_tolerance", "levels": "level_warn"}


@dataclass(frozen=True)
class NodeSettings:
    """Validated parameter values: the raw values, the pipeline config and the rover."""

    values: Mapping[str, Any]
    pipeline: PipelineConfig
    rover: RoverParams
    joint_names: tuple[str, ...]

    def __getitem__(self, name: str) -> Any:
        return self.values[name]


def _check_type(spec: ParamSpec, value: Any) -> None:
    d = spec.default
    if isinstance(d, bool):
        ok = isinstance(value, bool)
    elif isinstance(d, int):
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif isinstance(d, float):
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    elif isinstance(d, str):
        ok = isinstance(value, str)
    elif d and all(isinstance(x, float) for x in d):
        ok = (isinstance(value, (list, tuple)) and len(value) == len(d)
              and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in value))
        if not ok:
            raise ParameterValueError(spec.name, f"expected {len(d)} finite numbers, got {value!r}")
    else:
        ok = isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value)
    if not ok:
        raise ParameterValueError(spec.name, f"expected {type(d).__name__}, got {value!r}")
    if isinstance(d, (int, float)) and not isinstance(d, bool):
        if not math.isfinite(float(value)):
            raise ParameterValueError(spec.name, f"must be finite, got {value!r}")
        if spec.low is not None and spec.high is not None and not spec.low <= value <= spec.high:
            raise ParameterValueError(spec.name, f"must be in [{spec.low:g}, {spec.high:g}], got {value!r}")
    if spec.choices and value not in spec.choices:
        raise ParameterValueError(spec.name, f"must be one of {one_of(spec.choices)}; got {value!r}")


def check_values(specs: tuple[ParamSpec, ...], values: Mapping[str, Any]) -> None:
    """Every spec's value present, of the default's type, finite, in range and among the
    choices; ParameterValueError names the first bad one (any node's specs: the supervisor's too)."""
    for spec in specs:
        if spec.name not in values:
            raise ParameterValueError(spec.name, "missing")
        _check_type(spec, values[spec.name])


def settings_from_values(values: Mapping[str, Any]) -> NodeSettings:
    """Validate a complete set of parameter values; ParameterValueError names the bad one."""
    check_values(SPECS, values)
    v = dict(values)
    for name in ("imu_timeout", "terrain_timeout", "joint_timeout", "max_stamp_gap", "time_jump_tolerance",
                 "quaternion_tolerance", "cycle_rate_hz"):
        if v[name] <= 0:
            raise ParameterValueError(name, f"must be positive, got {v[name]!r}")
    names = tuple(v["joint_names"])
    if len(names) != len(JOINTS):
        raise ParameterValueError("joint_names", f"must list {len(JOINTS)} names (for {', '.join(JOINTS)}), "
                                  f"got {len(names)}")
    try:
        config = PipelineConfig(
            joint_names=dict(zip(JOINTS, names)),
            attitude_source=v["attitude_source"], acceleration_source=v["acceleration_source"],
            convention=v["convention"], model_backend=v["model_backend"], imu_timeout=float(v["imu_timeout"]),
            terrain_timeout=float(v["terrain_timeout"]), joint_timeout=float(v["joint_timeout"]),
            quaternion_tolerance=float(v["quaternion_tolerance"]),
            joint_accel_time_constant=float(v["joint_accel_time_constant"]),
            max_stamp_gap=float(v["max_stamp_gap"]), time_jump_tolerance=float(v["time_jump_tolerance"]),
            levels=LevelConfig(warn=float(v["level_warn"]), alarm=float(v["level_alarm"]),
                               hysteresis=float(v["level_hysteresis"]),
                               min_duration=float(v["level_min_duration"]),
                               reached_tolerance=float(v["level_reached_tolerance"])),
            criterion=v["criterion"], time_to_tip_window=float(v["time_to_tip_window"]),
            time_to_tip_order=int(v["time_to_tip_order"]), time_to_tip_warn=float(v["time_to_tip_warn"]),
            contact_height_tolerance=float(v["contact_height_tolerance"]),
            acceleration_envelope=bool(v["acceleration_envelope"]),
            buffer_duration=max(5.0, 2.0 * max(float(v["imu_timeout"]), float(v["terrain_timeout"]))
                                + 2.0 * float(v["sync_timeout"])),
            terrain_source=v["terrain_source"], grid_map_layer=str(v["grid_map_layer"]),
            imu_mounting=ImuMounting(xyz=tuple(float(x) for x in v["imu_mounting_xyz"]),    # type: ignore[arg-type]
                                     rpy=tuple(float(x) for x in v["imu_mounting_rpy"])),   # type: ignore[arg-type]
        )
    except ConfigError as exc:
        field = exc.field
        name = "joint_names" if field.startswith("joint_names") else _FIELD_TO_PARAM.get(field, field)
        raise ParameterValueError(name, exc.detail if name == field else f"{field}: {exc.detail}") from None
    path = v["rover_config"] or None
    gravity = float(v["gravity"]) if v["gravity"] > 0 else None
    try:
        rover = load_params(path, gravity=gravity)
    except (ParameterError, OSError) as exc:
        raise ParameterValueError("rover_config", str(exc)) from None
    return NodeSettings(values=v, pipeline=config, rover=rover, joint_names=names)


def default_params_file() -> Path:
    """config/stability_monitor.yaml: of the source tree this package is imported from, else
    the installed share directory (as rover_parameters.default_config_path does for rover.yaml)."""
    from rover_stability import repo_root, share_dir

    root = repo_root()
    if root is not None and (root / "config" / "stability_monitor.yaml").is_file():
        return root / "config" / "stability_monitor.yaml"
    return share_dir() / "config" / "stability_monitor.yaml"


def params_file_values(path: Path) -> dict[str, Any]:
    """The ``ros__parameters`` of the stability_monitor section (or ``/**``) of a ROS 2
    params file (a fresh dict: the caller may change it).

    Parsed with libyaml (yaml.CSafeLoader, when PyYAML has it: the same documents as SafeLoader)
    and remembered by the file's content, so a fleet that evaluates many bags with one
    configuration parses it once (the file is still read every time: an edited file counts)."""
    text = Path(path).read_text(encoding="utf-8")
    values = _parsed_section(str(path), text)
    return copy.deepcopy(values)


@functools.lru_cache(maxsize=16)
def _parsed_section(path: str, text: str) -> dict[str, Any]:
    """params_file_values of `text` (path: for the error message); not to be changed (cached)."""
    import yaml

    doc = yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader)) or {}
    for section in (NODE_NAME, f"/{NODE_NAME}", "/**"):
        if isinstance(doc.get(section), dict) and "ros__parameters" in doc[section]:
            return dict(doc[section]["ros__parameters"] or {})
    raise ValueError(f"{path}: no '{NODE_NAME}: ros__parameters:' section")


def node_settings(params_file: Path | None = None, overrides: Mapping[str, Any] | None = None) -> NodeSettings:
    """The node's validated settings: its parameter defaults, then the params file (default
    :func:`default_params_file`), then `overrides` (parameter name -> value)."""
    values = {s.name: s.default for s in SPECS}
    values.update(params_file_values(default_params_file() if params_file is None else params_file))
    values.update(overrides or {})
    return settings_from_values(values)


def input_topics(settings: NodeSettings) -> dict[str, str]:
    """kind -> input topic, as the node subscribes them."""
    return {"joint_states": settings["joint_states_topic"], "imu": settings["imu_topic"],
            "terrain": settings["terrain_topic"], "grid_map": settings["grid_map_topic"],
            "odometry": settings["odom_topic"]}
