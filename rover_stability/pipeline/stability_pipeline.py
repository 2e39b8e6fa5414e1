"""The input pipeline shared by the on-line node and the offline evaluation (pure numpy, no ROS).

Sensor samples go in with their header stamps (seconds, float); each cycle selects the inputs
for one joint-state stamp t, runs one :meth:`RoverModel.step` and the level monitor, and returns
a :class:`CycleResult`. The ``stability_monitor`` node and the offline ``evaluate`` tool both feed
this class (the node through :meth:`StabilityPipeline.feed`, the tool through
:meth:`StabilityPipeline.run_messages`), so the same messages give the same results.

Frames and orders: the model's frame is gravity-aligned at the platform centre, REP 103 axes,
turned about z with the platform's heading, so that the model's yaw is 0
(:func:`estimation.heading_rotation`: the IMU's world yaw drops out, because the model's geometry
checks and edge axes take its +x as the platform's forward axis); wheel order
RF, RR, LF, LR (physical); joints in :data:`frames.JOINTS` order.

Input selection for the cycle at joint-state stamp t: the latest IMU and terrain samples with
stamp <= t; one older than its timeout (t - stamp > timeout), or none, makes the cycle UNKNOWN.
IMU: REP 145, orientation of the platform in a gravity-aligned world frame (an
orientation_covariance[0] of -1 means no orientation: an error), angular velocity and specific
force (linear_acceleration) in the body frame: omega = R omega_body, a = R f + (0, 0, -g),
angular acceleration by backward difference of omega over consecutive IMU stamps (0 for the
first sample). The IMU is needed when attitude_source or acceleration_source is 'imu'; its
angular velocity and acceleration are used only then (otherwise they are zero, and the IMU, if
present and fresh, serves only the attitude-discrepancy diagnostic). acceleration_source
'wheels' leaves linear_acceleration to the model (a4 theta4'' of the front wheels).
"""
from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any, Optional

import numpy as np

from rover_stability.criteria import peer_criteria as crit
from rover_stability.model import frames as fr
from rover_stability.model.attitude import HINT_NO_CONTACT, QuaternionError, kinematic_attitude, tilt_discrepancy
from rover_stability.model.rest_pose import contact_clearance, lifted_wheels
from rover_stability.pipeline.estimation import (AngularAccelerationEstimator, ImuFrameSample, JointAccelerationEstimator,
                         StampedBuffer, imu_in_heading_frame)
from rover_stability.model.rover_model import BACKENDS, CONVENTIONS, ModelInput, ModelOutput, RoverModel
from rover_stability.model.rover_parameters import RoverParams
from rover_stability.model.margins import ALARM, LEVEL_NAMES, OK, UNKNOWN, WARN, LevelConfig, LevelMonitor

ATTITUDE_SOURCES = ("imu", "kinematic")
ACCELERATION_SOURCES = ("imu", "wheels")
#: Criteria that may drive the level (PipelineConfig.criterion) -> the name published in
#: StabilityMargin.criterion.
CRITERION_NAMES: dict[str, str] = {"thesis": "thesis_moment", "dynamic_margin": "dynamic_margin",
                                   "static_margin": "static_margin", "energy_margin": "energy_margin",
                                   "force_angle": "force_angle"}
CRITERIA = tuple(CRITERION_NAMES)
#: Unit of each driving value (the level thresholds are read in it; see PipelineConfig).
CRITERION_UNITS: dict[str, str] = {"thesis": "m", "dynamic_margin": "m", "static_margin": "m",
                                   "energy_margin": "m", "force_angle": "rad"}
NO_SUPPORT_REASON = "no support polygon (fewer than two wheels can support the rover)"
#: Message kinds of :meth:`StabilityPipeline.feed`; at equal stamps imu and terrain go first.
MESSAGE_KINDS = ("joint_states", "imu", "terrain")
_KIND_ORDER = {"imu": 0, "terrain": 0, "joint_states": 1}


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
      difference (see estimation.JointAccelerationEstimator for the filter and its lag).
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
      ground: its contact hint becomes NO_CONTACT before the model runs, so it leaves the force
      solution and the support polygon (CycleResult.lifted_wheels, /diagnostics "lifted wheels").
      Default 0.02 m: above what an IMU's tilt error (0.5-1 deg, a typical MEMS AHRS) makes of
      the contacts over the rover's 0.57 m wheelbase (5-10 mm) plus a terrain map's height noise
      (about 1 cm); well below a lifted leg (E2: 6.3 cm; a shoulder lifted 20 deg: 11 cm).
    """

    joint_names: Mapping[str, str] = field(default_factory=_identity_joint_names)
    attitude_source: str = "imu"
    acceleration_source: str = "imu"
    convention: str = "physical"
    model_backend: str = "auto"
    imu_timeout: float = 0.2
    terrain_timeout: float = 1.0
    joint_timeout: float = 0.2
    quaternion_tolerance: float = 1e-3
    joint_accel_time_constant: float = 0.02
    max_stamp_gap: float = 0.5
    levels: LevelConfig = field(default_factory=LevelConfig)
    criterion: str = "thesis"
    time_to_tip_window: float = crit.TimeToTipConfig.window
    time_to_tip_order: int = crit.TimeToTipConfig.order
    time_to_tip_warn: float = 0.0
    buffer_duration: float = 5.0
    contact_height_tolerance: float = 0.02

    def __post_init__(self) -> None:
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
        return self.attitude_source == "imu" or self.acceleration_source == "imu"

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
        for name, choices in (("attitude_source", ATTITUDE_SOURCES),
                              ("acceleration_source", ACCELERATION_SOURCES), ("convention", CONVENTIONS),
                              ("criterion", CRITERIA), ("model_backend", BACKENDS)):
            if getattr(self, name) not in choices:
                raise ConfigError(name, f"must be one of {list(choices)}, got {getattr(self, name)!r}")
        for name in ("imu_timeout", "terrain_timeout", "joint_timeout", "quaternion_tolerance",
                     "max_stamp_gap", "buffer_duration"):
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


class _Deferred:
    """A float dataclass field that may be given as a zero-argument callable: it is called on the
    first read and its value kept (the node reads the attitude discrepancy once per diagnostics
    period, not per cycle). Reads, repr, equality and pickling see the float."""

    def __init__(self, default: float) -> None:
        self.default = default
        self.slot = ""

    def __set_name__(self, owner: type, name: str) -> None:
        self.slot = "_deferred_" + name

    def __get__(self, obj: Any, objtype: Any = None) -> float:
        if obj is None:
            return self.default
        value = obj.__dict__.get(self.slot, self.default)
        if callable(value):
            value = float(value())
            obj.__dict__[self.slot] = value
        return value

    def __set__(self, obj: Any, value: Any) -> None:
        obj.__dict__[self.slot] = value


@dataclass
class CycleResult:
    """The outcome of one cycle.

    stamp: the joint-state stamp of the inputs (s), or the cycle time when there was none.
    level: stability.OK / WARN / ALARM / UNKNOWN; reason: why UNKNOWN (or WARN/ALARM: the edge),
      empty when OK.
    output: the model output (one sample), None when UNKNOWN.
    model_input: the ModelInput the model ran on (also when the model then refused it), None when
      the inputs were missing or bad before the model.
    compute_time: wall time of the cycle (s); attitude_discrepancy: angle (rad) between the IMU's
      and the kinematic up axes (attitude.tilt_discrepancy) when both are available, else NaN;
      the pipeline computes it on first read (it may be passed as a zero-argument callable).
    criteria: the peer criteria of the sample (criteria.CriteriaOutput, one row), None when
      UNKNOWN.
    time_to_tip: predicted time (s) until the driving value reaches zero (criteria.TimeToTip):
      +inf when no crossing is predicted, 0 once reached, NaN when UNKNOWN.
    lifted_wheels: the wheels (physical labels, "RF", "RR", "LF", "LR") the geometry puts more than
      PipelineConfig.contact_height_tolerance above their ground (their hint was made NO_CONTACT
      in model_input); empty when none or before the model ran.
    """

    stamp: float
    level: int
    reason: str
    output: Optional[ModelOutput]
    model_input: Optional[ModelInput]
    compute_time: float
    attitude_discrepancy: float = _Deferred(math.nan)  # type: ignore[assignment]
    criteria: Optional[crit.CriteriaOutput] = None
    time_to_tip: float = math.nan
    lifted_wheels: tuple[str, ...] = ()

    def __getstate__(self) -> dict[str, Any]:
        self.attitude_discrepancy  # noqa: B018 - a deferred value is computed before pickling
        return self.__dict__

    @property
    def level_name(self) -> str:
        return LEVEL_NAMES[self.level]

    @property
    def known(self) -> bool:
        return self.level != UNKNOWN


@dataclass(frozen=True)
class _JointRecord:
    stamp: float
    position: Optional[np.ndarray] = None
    velocity: Optional[np.ndarray] = None
    acceleration: Optional[np.ndarray] = None
    error: str = ""


@dataclass(frozen=True)
class _ImuRecord:
    frame: Optional[ImuFrameSample] = None
    angular_acceleration: Optional[np.ndarray] = None
    error: str = ""


@dataclass(frozen=True)
class _TerrainRecord:
    ground_height: Optional[np.ndarray] = None
    slope_longitudinal: Optional[np.ndarray] = None
    slope_lateral: Optional[np.ndarray] = None
    contact_hint: Optional[np.ndarray] = None
    error: str = ""


def _vector(value: Any, n: int, what: str) -> tuple[Optional[np.ndarray], str]:
    """(array (n,), "") or (None, reason)."""
    try:
        a = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        return None, f"{what} is not numeric"
    if a.size != n:
        return None, f"{what} has {a.size} values, expected {n}"
    return a, ""


#: Distinct JointState name lists whose joint indices a pipeline keeps.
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


class StabilityPipeline:
    """Stateful pipeline: sensor samples in, one CycleResult per :meth:`cycle`.

    Method arguments are plain Python/numpy values; stamps are header stamps in seconds (float).
    Bad input never raises: it is recorded and the affected cycle is UNKNOWN with the reason;
    good data afterwards recovers at once (the level monitor restarts).
    """

    def __init__(self, params: RoverParams, config: PipelineConfig | None = None) -> None:
        self.params = params
        self.config = config if config is not None else PipelineConfig()
        self.config.validate()
        self.model = RoverModel(params, self.config.convention, backend=self.config.model_backend)
        self.levels = LevelMonitor(self.config.levels)
        self.time_to_tip = crit.TimeToTip(self.config.time_to_tip_config())
        self._ttt_stamp: Optional[float] = None
        c = self.config
        self._joint_est = JointAccelerationEstimator(c.joint_accel_time_constant, c.max_stamp_gap)
        self._joint: Optional[_JointRecord] = None
        self._imu: StampedBuffer[_ImuRecord] = StampedBuffer(c.buffer_duration)
        self._imu_last_accepted: Optional[float] = None
        self._ang_est = AngularAccelerationEstimator(c.max_stamp_gap)
        self._terrain: StampedBuffer[_TerrainRecord] = StampedBuffer(c.buffer_duration)
        self._terrain_last_accepted: Optional[float] = None
        # product joint -> JointState name
        self._names = [c.joint_names[j] for j in fr.JOINTS]
        self._joint_index_cache: dict[tuple[str, ...], tuple[str, str, Optional[np.ndarray]]] = {}

    def restart_monitors(self) -> None:
        """Restart the level monitor and the time-to-tip history (as an UNKNOWN cycle does)."""
        self.levels.reset()
        self.time_to_tip.reset()
        self._ttt_stamp = None

    # --- inputs ---------------------------------------------------------------------------------
    @property
    def latest_joint_stamp(self) -> Optional[float]:
        """Stamp of the latest joint state given to on_joint_state (accepted or not)."""
        return None if self._joint is None else self._joint.stamp

    def latest_stamp(self, kind: str) -> Optional[float]:
        """Newest stamp received of 'joint_states', 'imu' or 'terrain' (None before the first)."""
        if kind == "joint_states":
            return self.latest_joint_stamp
        if kind == "imu":
            return self._imu.newest_stamp
        if kind == "terrain":
            return self._terrain.newest_stamp
        raise ValueError(f"unknown message kind {kind!r}; use one of {MESSAGE_KINDS}")

    def required_kinds(self) -> tuple[str, ...]:
        """The inputs a cycle needs besides the joint state: ('imu', 'terrain') or ('terrain',)."""
        return ("imu", "terrain") if self.config.imu_required else ("terrain",)

    def on_joint_state(self, stamp: float, names: Sequence[str], position: Any, velocity: Any) -> str:
        """A sensor_msgs/JointState (names, positions in rad, velocities in rad/s, any order,
        extra joints ignored). Returns "" or the reason the next cycle will be UNKNOWN."""
        stamp = float(stamp)
        error = ""
        pos = vel = None
        if self._joint_est.rejects(stamp):
            error = (f"joint_states stamp went backwards ({stamp:.9f} s after the last accepted "
                     f"{self._joint_est.last_stamp:.9f} s)")
        else:
            pos, vel, error = self._map_joints(list(names), position, velocity)
        if error:
            self._joint = _JointRecord(stamp=stamp, error=error)
            return error
        assert pos is not None and vel is not None
        acc, note = self._joint_est.update(stamp, vel)
        if acc is None:
            error = f"estimating joint accelerations ({note})"
        self._joint = _JointRecord(stamp=stamp, position=pos, velocity=vel, acceleration=acc, error=error)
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
        pos, vel = p[idx], v[idx]
        for what, arr in (("position", pos), ("velocity", vel)):
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                return None, None, f"joint_states {what} of joint '{fr.JOINTS[bad[0]]}' is not finite"
        return pos, vel, ""

    def _joint_index(self, names: list[str]) -> tuple[str, str, Optional[np.ndarray]]:
        """(duplicate-name reason, missing-joint reason, indices into `names` of the joints in
        frames.JOINTS order): cached per name list (a driver sends the same one every time)."""
        key = tuple(names)
        found = self._joint_index_cache.get(key)
        if found is None:
            found = _joint_index(names, self._names)
            if len(self._joint_index_cache) >= _JOINT_INDEX_CACHE_SIZE:
                self._joint_index_cache.clear()
            self._joint_index_cache[key] = found
        return found

    def on_imu(self, stamp: float, orientation_xyzw: Any, orientation_covariance0: float,
               angular_velocity_body: Any, linear_acceleration_body: Any) -> str:
        """A sensor_msgs/Imu (REP 145). Returns "" or what is wrong with it."""
        stamp = float(stamp)
        if self._imu_last_accepted is not None and not stamp > self._imu_last_accepted:
            # keep the buffer ordered: the fault is recorded at the last accepted stamp
            err = (f"imu stamp went backwards ({stamp:.9f} s after the last accepted "
                   f"{self._imu_last_accepted:.9f} s)")
            self._imu.append(self._imu_last_accepted, _ImuRecord(error=err))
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
        if not err and not np.all(np.isfinite(w)):
            err = "imu angular_velocity is not finite"
        if not err and not np.all(np.isfinite(f)):
            err = "imu linear_acceleration is not finite"
        frame = None
        if not err:
            try:
                frame = imu_in_heading_frame(q, w, f, self.params.gravity, self.config.quaternion_tolerance)
            except QuaternionError as exc:
                err = f"imu {exc}"
        if err or frame is None:
            self._imu.append(stamp, _ImuRecord(error=err))
            return err
        self._imu_last_accepted = stamp
        alpha = self._ang_est.update(stamp, frame)
        self._imu.append(stamp, _ImuRecord(frame=frame, angular_acceleration=alpha))
        return ""

    def on_terrain(self, stamp: float, ground_height: Any, slope_longitudinal: Any,
                   slope_lateral: Any, contact_hint: Any) -> str:
        """A rover_stability_msgs/TerrainContact (physical wheel order RF, RR, LF, LR; heights m,
        slopes rad, hints 0 unknown / 1 contact / 2 no contact). Returns "" or what is wrong."""
        stamp = float(stamp)
        if self._terrain_last_accepted is not None and not stamp > self._terrain_last_accepted:
            err = (f"terrain stamp went backwards ({stamp:.9f} s after the last accepted "
                   f"{self._terrain_last_accepted:.9f} s)")
            self._terrain.append(self._terrain_last_accepted, _TerrainRecord(error=err))
            return err
        vals: dict[str, np.ndarray] = {}
        err = ""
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
        if err:
            self._terrain.append(stamp, _TerrainRecord(error=err))
            return err
        self._terrain_last_accepted = stamp
        self._terrain.append(stamp, _TerrainRecord(**vals))
        return ""

    # --- cycle ----------------------------------------------------------------------------------
    def _select(self, buffer: StampedBuffer, kind: str, t: float, timeout: float) -> tuple[Any, str]:
        found = buffer.latest_at(t)
        if found is None:
            if buffer.newest_stamp is None:
                return None, f"no {kind} received"
            return None, f"no {kind} at or before the joint-state stamp"
        stamp, record = found
        if t - stamp > timeout:
            return None, f"{kind} older than {timeout:g} s (age {t - stamp:.3f} s)"
        if record.error:
            return None, record.error
        return record, ""

    def cycle(self, stamp: float) -> CycleResult:
        """One cycle at time `stamp` (s): with the latest joint state (its stamp t must not be
        older than joint_timeout), the latest IMU/terrain samples with stamp <= t, one model step
        and the level monitor. Never raises on bad data."""
        start = time.perf_counter()
        now = float(stamp)
        reasons: list[str] = []
        joint = self._joint
        t = now
        if joint is None:
            reasons.append("no joint_states received")
        else:
            t = joint.stamp
            if joint.error:
                reasons.append(joint.error)
            elif now - t > self.config.joint_timeout:
                reasons.append(f"joint_states older than {self.config.joint_timeout:g} s (age {now - t:.3f} s)")
        c = self.config
        imu, imu_err = self._select(self._imu, "imu", t, c.imu_timeout)
        if imu_err and c.imu_required:
            reasons.append(imu_err)
        terrain, terrain_err = self._select(self._terrain, "terrain", t, c.terrain_timeout)
        if terrain_err:
            reasons.append(terrain_err)
        if reasons:
            return self._unknown(t, "; ".join(reasons), None, start, math.nan)
        assert joint is not None and terrain is not None
        inp = self._model_input(joint, imu, terrain)
        try:
            with np.errstate(all="ignore"):
                inp, out, lifted = self._step_with_contact_from_geometry(inp)
                peers = crit.criteria(out, crit.support_from_hint(inp.contact_hint))
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            return self._unknown(t, str(exc) or type(exc).__name__, inp, start,
                                 functools.partial(self._discrepancy, inp, imu, None))
        level, reason, ttt = self._level(t, out, peers)
        return CycleResult(stamp=t, level=level, reason=reason, output=out, model_input=inp,
                           compute_time=time.perf_counter() - start,
                           attitude_discrepancy=functools.partial(self._discrepancy, inp, imu, out),
                           criteria=peers, time_to_tip=ttt, lifted_wheels=lifted)

    def _step_with_contact_from_geometry(self, inp: ModelInput) -> tuple[ModelInput, ModelOutput, tuple[str, ...]]:
        """One model step with wheel contact from geometry: at the cycle's attitude (the IMU's, or
        the kinematic rest pose) the clearance of each wheel's contact point above its ground, the
        platform height fitted to the lowest (rest_pose.contact_clearance of the step's own contact
        points); the wheels above contact_height_tolerance get the hint NO_CONTACT and the step
        runs again without them (the attitude, hence the geometry, does not depend on the hints).
        Returns the input the model ran on, its output and the lifted wheels' labels."""
        out = self.model.step(inp)
        clearance = contact_clearance(out.contact_points[..., 2], inp.ground_height)
        lifted = lifted_wheels(clearance, self.config.contact_height_tolerance)[0]
        if not lifted.any():
            return inp, out, ()
        hint = inp.contact_hint.copy()
        hint[0, lifted] = HINT_NO_CONTACT
        inp = replace(inp, contact_hint=hint)
        names = tuple(w.upper() for w, off in zip(fr.WHEELS, lifted) if off)
        return inp, self.model.step(inp), names

    def driving_value(self, out: ModelOutput, peers: crit.CriteriaOutput) -> tuple[float, int]:
        """(the driving criterion's minimum over the edges for sample 0, its edge): m, or rad
        for force_angle (beta / W); NaN (edge -1) for a peer criterion without support polygon."""
        name = self.config.criterion
        if name == "thesis":
            return float(out.margin_min_per_weight[0]), int(out.min_edge[0])
        values = {"dynamic_margin": peers.dynamic_margin, "static_margin": peers.static_margin,
                  "energy_margin": peers.energy_margin,
                  "force_angle": peers.force_angle / float(out.weight)}[name][0]
        if not np.all(np.isfinite(values)):
            return math.nan, -1
        edge = int(np.argmin(values))
        return float(values[edge]), edge

    def _level(self, t: float, out: ModelOutput, peers: crit.CriteriaOutput) -> tuple[int, str, float]:
        """(level, reason, time to tip) of a known cycle at joint-state stamp t."""
        c = self.config
        value, edge = self.driving_value(out, peers)
        if math.isnan(value):
            # no support polygon: the peer criterion is undefined, the rover is tipping
            self.levels.update(t, -math.inf, True)
            self.time_to_tip.reset()
            self._ttt_stamp = None
            return ALARM, NO_SUPPORT_REASON, 0.0
        if self._ttt_stamp is None or t > self._ttt_stamp:   # timer cycles may repeat a joint state
            self.time_to_tip.update(t, value)
            self._ttt_stamp = t
        ttt = float(self.time_to_tip.value)
        if c.criterion == "thesis":
            reached = bool(out.reached(c.levels.reached_tolerance)[0])
        else:
            reached = value <= c.levels.reached_tolerance
        early = (c.time_to_tip_warn > 0 and c.levels.warn > c.levels.alarm
                 and bool(crit.warn_early(ttt, c.time_to_tip_warn)))
        level = self.levels.update(t, min(value, c.levels.warn) if early else value, reached)
        if level == OK:
            return level, "", ttt
        what = "margin" if c.criterion == "thesis" else (
            "force_angle / weight" if c.criterion == "force_angle" else c.criterion)
        reason = f"minimum {what} {value:.4f} {CRITERION_UNITS[c.criterion]} at the {fr.EDGES[edge]} edge"
        if early and level == WARN and value > c.levels.warn:
            reason = f"time to tip {ttt:.2f} s below {c.time_to_tip_warn:g} s; {reason}"
        return level, reason, ttt

    def _unknown(self, t: float, reason: str, inp: Optional[ModelInput], start: float,
                 discrepancy: float | Callable[[], float]) -> CycleResult:
        self.restart_monitors()
        return CycleResult(stamp=t, level=UNKNOWN, reason=reason, output=None, model_input=inp,
                           compute_time=time.perf_counter() - start, attitude_discrepancy=discrepancy)

    def _model_input(self, joint: _JointRecord, imu: Optional[_ImuRecord], terrain: _TerrainRecord) -> ModelInput:
        """One-sample ModelInput. IMU quantities are used only when the IMU is required (then
        `imu` is a good, fresh record); otherwise rates are None (zero in the model)."""
        c = self.config

        def row(a: Any) -> np.ndarray:
            return np.asarray(a, dtype=float)[None, :]

        frame = imu.frame if c.imu_required and imu is not None else None
        alpha = imu.angular_acceleration if frame is not None and imu is not None else None
        return ModelInput(
            joint_position=row(joint.position), joint_velocity=row(joint.velocity),
            joint_acceleration=row(joint.acceleration),
            ground_height=row(terrain.ground_height), slope_longitudinal=row(terrain.slope_longitudinal),
            slope_lateral=row(terrain.slope_lateral),
            contact_hint=np.asarray(terrain.contact_hint, dtype=np.uint8)[None, :],
            attitude=row(frame.attitude) if frame is not None and c.attitude_source == "imu" else None,
            angular_velocity=row(frame.angular_velocity) if frame is not None else None,
            angular_acceleration=row(alpha) if alpha is not None else None,
            linear_acceleration=(row(frame.linear_acceleration)
                                 if frame is not None and c.acceleration_source == "imu" else None),
        )

    def _discrepancy(self, inp: ModelInput, imu: Optional[_ImuRecord], out: Optional[ModelOutput]) -> float:
        """tilt_discrepancy between the IMU attitude and the kinematic one (rad), NaN if either
        is unavailable. Called when CycleResult.attitude_discrepancy is first read: it depends
        on its arguments and the (fixed) rover parameters only."""
        if imu is None or imu.frame is None:
            return math.nan
        imu_att = fr.attitude_from_rep(imu.frame.attitude[None, :])
        try:
            with np.errstate(all="ignore"):
                if out is not None and inp.attitude is None:
                    kin = fr.attitude_from_rep(out.attitude)
                else:
                    kin = kinematic_attitude(
                        self.params, fr.joints_to_thesis_legs(inp.joint_position),
                        fr.wheels_from_physical(inp.ground_height),
                        fr.wheels_from_physical(inp.slope_longitudinal),
                        fr.wheels_from_physical(inp.contact_hint))
                d = float(tilt_discrepancy(imu_att, kin)[0])
        except (ValueError, ArithmeticError, np.linalg.LinAlgError):
            return math.nan
        return d if math.isfinite(d) else math.nan

    # --- messages -------------------------------------------------------------------------------
    def feed(self, kind: str, stamp: float, payload: Mapping[str, Any] | Sequence[Any]) -> Optional[CycleResult]:
        """One message: kind in MESSAGE_KINDS, stamp (s), payload = the keyword arguments (a
        mapping) or positional arguments (a sequence) of on_joint_state/on_imu/on_terrain after
        the stamp. A joint state runs one cycle at its stamp and returns its result; imu and
        terrain return None."""
        handler = {"joint_states": self.on_joint_state, "imu": self.on_imu, "terrain": self.on_terrain}.get(kind)
        if handler is None:
            raise ValueError(f"unknown message kind {kind!r}; use one of {MESSAGE_KINDS}")
        if isinstance(payload, Mapping):
            handler(stamp, **payload)
        else:
            handler(stamp, *payload)
        return self.cycle(stamp) if kind == "joint_states" else None

    def run_messages(self, messages: Iterable[tuple[str, float, Any]]) -> list[CycleResult]:
        """Offline use: (kind, stamp, payload) messages sorted by stamp, imu and terrain before
        joint_states at equal stamps (see :func:`sort_messages`); each joint state gives exactly
        one CycleResult, in order."""
        results = []
        for kind, stamp, payload in messages:
            r = self.feed(kind, stamp, payload)
            if r is not None:
                results.append(r)
        return results


def sort_messages(messages: Iterable[tuple[str, float, Any]]) -> list[tuple[str, float, Any]]:
    """Messages sorted by stamp, imu and terrain before joint_states at equal stamps (stable:
    messages of one kind with equal stamps keep their order)."""
    msgs = list(messages)
    for kind, _, _ in msgs:
        if kind not in _KIND_ORDER:
            raise ValueError(f"unknown message kind {kind!r}; use one of {MESSAGE_KINDS}")
    return sorted(msgs, key=lambda m: (float(m[1]), _KIND_ORDER[m[0]]))
