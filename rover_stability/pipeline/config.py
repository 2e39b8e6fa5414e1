"""Configuration of the stability pipeline (pure Python, no ROS): :class:`PipelineConfig` and the
closed vocabularies of its choices (enums whose members equal their strings).
"""
from __future__ import annotations

import enum
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from rover_stability.criteria import peer_criteria as crit
from rover_stability.model import frames as fr
from rover_stability.model.dynamics import Convention
from rover_stability.model.imu_mounting import ImuMounting
from rover_stability.model.margins import LevelConfig
from rover_stability.model.rover_model import Backend


class AttitudeSource(enum.StrEnum):
    """Where the platform attitude comes from (PipelineConfig.attitude_source)."""

    IMU = "imu"
    KINEMATIC = "kinematic"


class AccelerationSource(enum.StrEnum):
    """Where the platform's linear acceleration comes from (PipelineConfig.acceleration_source)."""

    IMU = "imu"
    WHEELS = "wheels"


class TerrainSource(enum.StrEnum):
    """Where a cycle's ground comes from (PipelineConfig.terrain_source; pipeline/terrain_source.py)."""

    TOPIC = "topic"
    SUPPORT_PLANE = "support_plane"
    GRID_MAP = "grid_map"
    AUTO = "auto"


class Criterion(enum.StrEnum):
    """What drives the level and the time to tip (PipelineConfig.criterion)."""

    THESIS = "thesis"
    DYNAMIC_MARGIN = "dynamic_margin"
    STATIC_MARGIN = "static_margin"
    ENERGY_MARGIN = "energy_margin"
    FORCE_ANGLE = "force_angle"


ATTITUDE_SOURCES: tuple[str, ...] = tuple(AttitudeSource)
ACCELERATION_SOURCES: tuple[str, ...] = tuple(AccelerationSource)
TERRAIN_SOURCES: tuple[str, ...] = tuple(TerrainSource)
#: Criteria that may drive the level (PipelineConfig.criterion) -> the name published in
#: StabilityMargin.criterion.
CRITERION_NAMES: dict[str, str] = {Criterion.THESIS: "thesis_moment", Criterion.DYNAMIC_MARGIN: "dynamic_margin",
                                   Criterion.STATIC_MARGIN: "static_margin", Criterion.ENERGY_MARGIN: "energy_margin",
                                   Criterion.FORCE_ANGLE: "force_angle"}
CRITERIA: tuple[str, ...] = tuple(Criterion)
#: Unit of each driving value (the level thresholds are read in it; see PipelineConfig).
CRITERION_UNITS: dict[str, str] = {Criterion.THESIS: "m", Criterion.DYNAMIC_MARGIN: "m",
                                   Criterion.STATIC_MARGIN: "m", Criterion.ENERGY_MARGIN: "m",
                                   Criterion.FORCE_ANGLE: "rad"}
#: The enum of each PipelineConfig field with a closed vocabulary.
_ENUM_FIELDS: dict[str, type[enum.StrEnum]] = {
    "attitude_source": AttitudeSource, "acceleration_source": AccelerationSource, "convention": Convention,
    "criterion": Criterion, "model_backend": Backend, "terrain_source": TerrainSource}


def one_of(choices: Iterable[object]) -> str:
    """The allowed values of a closed vocabulary as a user types them: "topic, support_plane, auto"
    (enum members by their value, never their repr)."""
    return ", ".join(str(c) for c in choices)


class ConfigError(ValueError):
    """A PipelineConfig field holds a bad value; `field` names it (e.g. 'imu_timeout',
    'levels.warn', 'joint_names.wheel_rf')."""

    def __init__(self, field_name: str, detail: str) -> None:
        super().__init__(f"{field_name}: {detail}")
        self.field = field_name
        self.detail = detail


def _identity_joint_names() -> dict[str, str]:
    return {j: j for j in fr.JOINTS}


@dataclass(frozen=True)
class PipelineConfig:
    """Configuration of :class:`StabilityPipeline` (validated on construction: ConfigError).

    joint_names: product joint (frames.JOINTS) -> its name in sensor_msgs/JointState.
    attitude_source: 'imu' (the IMU orientation) or 'kinematic' (the model computes it from the
      joints and terrain; ModelInput.attitude = None).
    acceleration_source: 'imu' (platform acceleration from the IMU's specific force) or 'wheels'
      (ModelInput.linear_acceleration = None: the model's a4 theta4'').
    convention: dynamics convention of the model, 'physical' or 'thesis'.
    model_backend: RoverModel's backend, 'auto', 'numba' or 'numpy' (model.BACKENDS; same results).
    imu_timeout, terrain_timeout: max age (s) of the selected IMU/terrain sample behind the
      joint-state stamp; joint_timeout: max age (s) of the latest joint state behind the cycle
      time (matters when cycles run on a timer).
    quaternion_tolerance: accepted | |q| - 1 | of the IMU quaternion.
    joint_accel_time_constant: tau (s) of the joint-acceleration low-pass; 0 = raw backward
      difference (see estimation.joint_accelerations for the filter and its lag).
    max_stamp_gap: a gap (s) between consecutive joint states (or IMU samples) above this resets
      the joint-acceleration (angular-acceleration) estimator.
    levels: thresholds of the alarm levels (stability.LevelConfig), applied to the driving value.
    criterion: what drives the level and the time to tip (:data:`CRITERIA`):
      'thesis' (default): the thesis margin, ModelOutput.margin_min_per_weight (m);
      'dynamic_margin', 'static_margin', 'energy_margin': the minimum over the edges of that
      peer criterion (criteria.criteria on the support polygon of the wheels not known to be off
      the ground, criteria.support_from_hint), m, with the same thresholds. Note that the energy
      margin is a height of rise, much smaller than a horizontal margin for the same situation
      (criteria.energy_margin_threshold converts a threshold: 0.05 m -> 0.0052 m for Conf_0);
      'force_angle': the Force-Angle minimum divided by the weight, beta / W (rad: at rest, the
      angle the net force can still turn before it points at the edge); the thresholds are then
      read in rad (atan(m / h) is comparable with a horizontal margin m of a rover at rest whose
      centre of mass is h above a level edge; criteria.force_angle_threshold(m, W, h) / W).
      Without a support polygon (fewer than two supporting wheels) a peer criterion is NaN: the
      level is ALARM (reason NO_SUPPORT_REASON) and the time to tip 0.
      The level is ALARM also when the driving value is at or below levels.reached_tolerance.
    time_to_tip_window, time_to_tip_order: the sliding window (s) and the order (1 linear, 2
      quadratic) of the least-squares fit of criteria.TimeToTip, fed with the driving value of
      every known cycle (reset on UNKNOWN, like the level monitor).
    time_to_tip_warn: WARN early (s): a cycle whose predicted time to tip is below this, and
      whose level would otherwise be OK, is WARN (criteria.warn_early); leaving that WARN then
      follows the level monitor's hysteresis and min_duration (the monitor is fed the warn
      threshold while the prediction is below time_to_tip_warn). 0 (default) = off. Needs a WARN
      band (levels.warn > levels.alarm); without one it has no effect.
    buffer_duration: how far (s) behind the newest sample the IMU/terrain buffers reach.
    contact_height_tolerance: wheel contact from geometry (m): at the cycle's attitude (the IMU's,
      the platform height fitted so that the rover rests on its lowest contact; or the kinematic
      rest pose) a wheel whose contact point is more than this above its ground is off the
      ground: its contact hint becomes NO_CONTACT and the model steps again without it, so it
      leaves the force solution and the support polygon (CycleResult.lifted_wheels, /diagnostics
      "lifted wheels"). Default 0.02 m: above what an IMU's tilt error (0.5-1 deg, a typical MEMS
      AHRS) makes of the contacts over the rover's 0.57 m wheelbase (5-10 mm) plus a terrain map's
      height noise (about 1 cm); well below a lifted leg (E2: 6.3 cm; a shoulder lifted 20 deg: 11 cm).
    terrain_source: 'topic' (the TerrainContact input), 'support_plane' (the plane through the
      wheel contacts from the joints and the IMU attitude, model/support_plane.py; needs
      attitude_source 'imu'), 'grid_map' (an elevation map, grid_map_msgs/GridMap, sampled under
      the wheels at the odometry's pose, pipeline/grid_map_terrain.py; the map and the odometry
      within terrain_timeout) or 'auto' (default: the topic while a fresh good sample is there,
      else a fresh map, else the support plane; with attitude_source 'kinematic' no support plane).
    grid_map_layer: the GridMap layer holding the elevation (m).
    imu_mounting: the pose of the IMU frame in the platform frame (model/imu_mounting.py); the
      default is the platform centre with the platform's axes.
    time_jump_tolerance: a stamp of any input more than this (s) behind the newest one received
      since the last jump is a jump back in time (a bag that loops, a simulator reset, a clock
      correction; pipeline/time_jump.py): every buffer and estimator state is cleared and the
      pipeline resumes on the new timeline. Smaller backward steps are refused as before.
    acceleration_envelope: compute CycleResult.envelope every known cycle (the admissible
      ax, ay ranges keeping margin_min_per_weight above levels.alarm,
      criteria.acceleration_envelope; on by default: closed form, a few percent of a cycle) in
      the physical convention (`computes_envelope`); the thesis convention, kept to reproduce the
      listing's numbers, publishes none (its case logic makes the envelope a walk on the model,
      milliseconds per cycle: criteria.acceleration_envelope.envelope computes it on request).
    """

    joint_names: Mapping[str, str] = field(default_factory=_identity_joint_names)
    attitude_source: AttitudeSource = AttitudeSource.IMU
    acceleration_source: AccelerationSource = AccelerationSource.IMU
    convention: Convention = Convention.PHYSICAL
    model_backend: Backend = Backend.AUTO
    imu_timeout: float = 0.2
    terrain_timeout: float = 1.0
    joint_timeout: float = 0.2
    quaternion_tolerance: float = 1e-3
    joint_accel_time_constant: float = 0.02
    max_stamp_gap: float = 0.5
    levels: LevelConfig = field(default_factory=LevelConfig)
    criterion: Criterion = Criterion.THESIS
    time_to_tip_window: float = crit.TimeToTipConfig.window
    time_to_tip_order: int = crit.TimeToTipConfig.order
    time_to_tip_warn: float = 0.0
    buffer_duration: float = 5.0
    contact_height_tolerance: float = 0.02
    terrain_source: TerrainSource = TerrainSource.AUTO
    grid_map_layer: str = "elevation"
    imu_mounting: ImuMounting = field(default_factory=ImuMounting)
    acceleration_envelope: bool = True

    @property
    def computes_envelope(self) -> bool:
        """Whether the pipeline computes the acceleration envelope (acceleration_envelope, in the
        physical convention)."""
        return self.acceleration_envelope and self.convention == Convention.PHYSICAL
    time_jump_tolerance: float = 1.0

    def __post_init__(self) -> None:
        # strings of a closed vocabulary become its enum member (ConfigError for others)
        for name, kind in _ENUM_FIELDS.items():
            value = getattr(self, name)
            if not isinstance(value, kind):
                try:
                    object.__setattr__(self, name, kind(value))
                except ValueError:
                    raise ConfigError(name, f"must be one of {one_of(kind)}; got {str(value)!r}") from None
        self.validate()

    @property
    def criterion_name(self) -> str:
        """The driving criterion's name as published (StabilityMargin.criterion)."""
        return CRITERION_NAMES[self.criterion]

    def time_to_tip_config(self) -> crit.TimeToTipConfig:
        """The criteria.TimeToTipConfig of this configuration (min_samples and horizon: the
        TimeToTipConfig defaults; warn_time: time_to_tip_warn, or the default when off)."""
        return crit.TimeToTipConfig(window=float(self.time_to_tip_window), order=int(self.time_to_tip_order),
                                    warn_time=float(self.time_to_tip_warn) if self.time_to_tip_warn > 0
                                    else crit.TimeToTipConfig.warn_time)

    @property
    def imu_required(self) -> bool:
        """True when a cycle cannot run without a fresh, good IMU sample."""
        return self.attitude_source == AttitudeSource.IMU or self.acceleration_source == AccelerationSource.IMU

    @property
    def support_plane_possible(self) -> bool:
        """The support plane can stand in for the terrain topic (it needs the IMU attitude)."""
        return self.attitude_source == AttitudeSource.IMU and self.terrain_source in (
            TerrainSource.SUPPORT_PLANE, TerrainSource.AUTO)

    def validate(self) -> None:
        """Raise ConfigError naming the first bad field."""
        names = self.joint_names
        if not isinstance(names, Mapping):
            raise ConfigError("joint_names", f"must map each of {list(fr.JOINTS)} to a name, got {names!r}")
        for key in names:
            if key not in fr.JOINTS:
                raise ConfigError(f"joint_names.{key}", f"unknown joint; the joints are {list(fr.JOINTS)}")
        seen: dict[str, str] = {}
        for key in fr.JOINTS:
            if key not in names:
                raise ConfigError(f"joint_names.{key}", "missing")
            value = names[key]
            if not isinstance(value, str) or not value:
                raise ConfigError(f"joint_names.{key}", f"must be a non-empty string, got {value!r}")
            if value in seen:
                raise ConfigError(f"joint_names.{key}", f"name {value!r} is also used for '{seen[value]}'")
            seen[value] = key
        for name, kind in _ENUM_FIELDS.items():
            if not isinstance(getattr(self, name), kind):
                raise ConfigError(name, f"must be one of {one_of(kind)}; got {str(getattr(self, name))!r}")
        for name in ("imu_timeout", "terrain_timeout", "joint_timeout", "quaternion_tolerance",
                     "max_stamp_gap", "buffer_duration", "time_jump_tolerance"):
            _check_number(name, getattr(self, name), positive=True)
        _check_number("joint_accel_time_constant", self.joint_accel_time_constant, positive=False)
        _check_number("contact_height_tolerance", self.contact_height_tolerance, positive=False)
        _check_number("time_to_tip_window", self.time_to_tip_window, positive=True)
        _check_number("time_to_tip_warn", self.time_to_tip_warn, positive=False)
        order = self.time_to_tip_order
        if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order not in (1, 2):
            raise ConfigError("time_to_tip_order", f"must be 1 or 2, got {order!r}")
        if self.quaternion_tolerance >= 1.0:
            raise ConfigError("quaternion_tolerance", f"must be below 1, got {self.quaternion_tolerance}")
        if self.buffer_duration < max(self.imu_timeout, self.terrain_timeout):
            raise ConfigError("buffer_duration", "must not be shorter than imu_timeout and terrain_timeout")
        if self.terrain_source == TerrainSource.SUPPORT_PLANE and self.attitude_source != AttitudeSource.IMU:
            raise ConfigError("terrain_source", "support_plane needs the IMU attitude (attitude_source imu): "
                                                "the kinematic attitude itself needs the terrain")
        if not isinstance(self.grid_map_layer, str) or not self.grid_map_layer:
            raise ConfigError("grid_map_layer", f"must be a non-empty string, got {self.grid_map_layer!r}")
        if not isinstance(self.imu_mounting, ImuMounting):
            raise ConfigError("imu_mounting", f"must be an imu_mounting.ImuMounting, got {self.imu_mounting!r}")
        if not isinstance(self.levels, LevelConfig):
            raise ConfigError("levels", f"must be a stability.LevelConfig, got {self.levels!r}")
        for f in fields(LevelConfig):
            v = getattr(self.levels, f.name)
            _check_number(f"levels.{f.name}", v, positive=False)
        try:
            self.levels.validate()
        except ValueError as exc:
            bad = "levels.alarm" if "'alarm'" in str(exc) else "levels"
            raise ConfigError(bad, str(exc)) from None


def _check_number(name: str, value: Any, positive: bool) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(name, f"must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise ConfigError(name, f"must be positive, got {value!r}")
    if not positive and value < 0:
        raise ConfigError(name, f"must not be negative, got {value!r}")
