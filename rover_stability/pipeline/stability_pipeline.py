"""The input pipeline shared by the on-line node and the offline evaluation (pure numpy, no ROS).

Sensor samples go in with their header stamps (int ns, pipeline/stamps.py); each cycle selects the inputs
for one joint-state stamp t, runs one :meth:`RoverModel.step` and the level monitor, and returns
a :class:`CycleResult`. The ``stability_monitor`` node and the offline ``evaluate`` tool both feed
this class (the node through :meth:`StabilityPipeline.feed`, the tool through
:meth:`StabilityPipeline.run_messages`), so the same messages give the same results.

Frames and orders: the model's frame is gravity-aligned at the platform centre, REP 103 axes,
turned about z with the platform's heading, so that the model's yaw is 0
(:func:`model.attitude.remove_heading`: the IMU's world yaw drops out, because the model's geometry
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

Structure: :class:`~rover_stability.pipeline.input_stage.InputStage` (validation, estimators,
buffers, one stamp guard per input), the model step and the peer criteria, then
:class:`~rover_stability.pipeline.level_policy.LevelPolicy` (driving value, level, time to tip);
this class only orchestrates them.
"""
from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any, Optional

import numpy as np

from rover_stability.criteria import peer_criteria as crit
from rover_stability.model import frames as fr
from rover_stability.model.attitude import kinematic_attitude, tilt_discrepancy
from rover_stability.model.rover_model import ModelInput, ModelOutput, RoverModel
from rover_stability.model.rover_parameters import RoverParams
from rover_stability.pipeline import input_kernel as kern
from rover_stability.pipeline.config import AccelerationSource, AttitudeSource, PipelineConfig
from rover_stability.pipeline.cycle_result import CycleResult, unknown_result
from rover_stability.pipeline.input_stage import (
    KIND_ORDER,
    MESSAGE_KINDS,
    ImuRecord,
    InputStage,
    JointRecord,
    MessageKind,
)
from rover_stability.pipeline.known_cycles import MODEL_ERRORS, run_known
from rover_stability.pipeline.level_policy import PolicyState, driving_values
from rover_stability.pipeline.map_stage import map_ground
from rover_stability.pipeline.reasons import Reason, ReasonCode
from rover_stability.pipeline.terrain_source import (
    TERRAIN_FIELDS,
    USED_GRID_MAP,
    cycle_terrain,
)
from rover_stability.pipeline.time_jump import TimeJumpDetector

_NO_TOPIC = {name: np.zeros((1, 4), dtype=np.uint8 if name == "contact_hint" else float) for name in TERRAIN_FIELDS}
#: cycle_terrain's use_plane of one cycle: the support plane.
_PLANE = np.ones(1, dtype=bool)
_PLANE.flags.writeable = False


_F64 = np.dtype(np.float64)


def _row(a: np.ndarray) -> np.ndarray:
    """A record's (k,) float64 values as a (1, k) row (ModelInput's one sample): a view."""
    return a[None]


#: The IMU record's columns (input_kernel's IMU_COLUMNS layout) of each ModelInput field.
_I_ATTITUDE = slice(kern.I_ATTITUDE, kern.I_ATTITUDE + 3)
_I_ANGULAR_VELOCITY = slice(kern.I_ANGULAR_VELOCITY, kern.I_ANGULAR_VELOCITY + 3)
_I_ANGULAR_ACCELERATION = slice(kern.I_ANGULAR_ACCELERATION, kern.I_ANGULAR_ACCELERATION + 3)
_I_LINEAR_ACCELERATION = slice(kern.I_LINEAR_ACCELERATION, kern.I_LINEAR_ACCELERATION + 3)


#: A pipeline message: (kind, header stamp in ns, payload).
Message = tuple[str, int, Any]


class StabilityPipeline:
    """Stateful pipeline: sensor samples in, one CycleResult per :meth:`cycle`.

    Method arguments are plain Python/numpy values; stamps are header stamps in int ns.
    Bad input never raises: it is recorded and the affected cycle is UNKNOWN with the reason;
    good data afterwards recovers at once (the level monitor restarts).
    """

    def __init__(self, params: RoverParams, config: PipelineConfig | None = None) -> None:
        self.params = params
        self.config = config if config is not None else PipelineConfig()
        self.config.validate()
        self.model = RoverModel(params, self.config.convention, backend=self.config.model_backend)
        self.inputs = InputStage(params, self.config)
        self.policy_state = PolicyState()
        self.time_jumps = TimeJumpDetector(self.config.time_jump_tolerance)
        self._imu_attitude = self.config.attitude_source == AttitudeSource.IMU
        #: the level policy's restart flag of a known cycle (never written: the policy reads it)
        self._no_restart = np.zeros(1, dtype=bool)
        self._imu_acceleration = self.config.acceleration_source == AccelerationSource.IMU

    def starts_new_timeline(self, stamp_ns: int) -> bool:
        """Whether a message stamped `stamp_ns` (ns) arriving now would be a jump back in time."""
        return self.time_jumps.jumps(int(stamp_ns))

    def check_time(self, kind: str, stamp_ns: int) -> None:
        """A jump back in time (pipeline/time_jump.py) clears every buffer and estimator state
        and the level policy's; the message then starts the new timeline. Called by every on_*
        with a time check (the arrival order); the node's stamp sync calls it for a joint state
        when it arrives and holds it, and takes it in later with ``time_checked``."""
        if self.time_jumps.check(kind, int(stamp_ns)) is not None:
            self.inputs = InputStage(self.params, self.config)
            self.policy_state = PolicyState()

    def restart_monitors(self) -> None:
        """Restart the level monitor and the time-to-tip history (as an UNKNOWN cycle does)."""
        self.policy_state = PolicyState()

    # --- inputs (the input stage's) ---------------------------------------------------------------
    @property
    def latest_joint_stamp(self) -> Optional[int]:
        """Stamp (ns) of the latest joint state given to on_joint_state (accepted or not)."""
        return self.inputs.latest_stamp(MessageKind.JOINT_STATES)

    def latest_stamp(self, kind: str) -> Optional[int]:
        """Newest stamp (ns) received of 'joint_states', 'imu' or 'terrain' (None before the first)."""
        return self.inputs.latest_stamp(kind)

    def required_kinds(self) -> tuple[str, ...]:
        """The inputs a cycle needs besides the joint state: ('imu', 'terrain') or ('terrain',)."""
        return self.inputs.required_kinds()

    def on_joint_state(self, stamp_ns: int, names: Sequence[str], position: Any, velocity: Any, *,
                       time_checked: bool = False) -> str:
        """See InputStage.on_joint_state (after the time-jump check, unless `time_checked`: the
        check was made when it arrived, :meth:`check_time`; a joint state held by the node's stamp
        sync is taken in after inputs that arrived after it, whose stamps are no jump for it)."""
        if not time_checked:
            self.check_time(MessageKind.JOINT_STATES, stamp_ns)
        return self.inputs.on_joint_state(stamp_ns, names, position, velocity)

    def on_imu(self, stamp_ns: int, orientation_xyzw: Any, orientation_covariance0: float,
               angular_velocity_body: Any, linear_acceleration_body: Any) -> str:
        """See InputStage.on_imu (after the time-jump check)."""
        self.check_time(MessageKind.IMU, stamp_ns)
        return self.inputs.on_imu(stamp_ns, orientation_xyzw, orientation_covariance0, angular_velocity_body,
                                  linear_acceleration_body)

    def on_imu_raw(self, stamp_ns: int, raw: np.ndarray) -> str:
        """See InputStage.on_imu_raw (after the time-jump check)."""
        self.check_time(MessageKind.IMU, stamp_ns)
        return self.inputs.on_imu_raw(stamp_ns, raw)

    def on_terrain(self, stamp_ns: int, ground_height: Any, slope_longitudinal: Any,
                   slope_lateral: Any, contact_hint: Any) -> str:
        """See InputStage.on_terrain (after the time-jump check)."""
        self.check_time(MessageKind.TERRAIN, stamp_ns)
        return self.inputs.on_terrain(stamp_ns, ground_height, slope_longitudinal, slope_lateral, contact_hint)

    def on_terrain_rows(self, stamp_ns: int, rows: np.ndarray) -> str:
        """See InputStage.on_terrain_rows (after the time-jump check)."""
        self.check_time(MessageKind.TERRAIN, stamp_ns)
        return self.inputs.on_terrain_rows(stamp_ns, rows)

    def on_grid_map(self, stamp_ns: int, **fields: Any) -> str:
        """See InputStage.on_grid_map."""
        return self.inputs.on_grid_map(stamp_ns, **fields)

    def on_odometry(self, stamp_ns: int, frame_id: str, position: Any, orientation_xyzw: Any) -> str:
        """See InputStage.on_odometry."""
        return self.inputs.on_odometry(stamp_ns, frame_id, position, orientation_xyzw)

    # --- cycle ----------------------------------------------------------------------------------
    def cycle(self, now_ns: int) -> CycleResult:
        """One cycle at time `now_ns` (ns): with the latest joint state (its stamp t must not be
        older than joint_timeout), the latest IMU/terrain samples with stamp <= t, one model step,
        the peer criteria and the level policy. Never raises on bad data."""
        start = time.perf_counter()
        t, selected, reasons = self.inputs.select(int(now_ns))
        if selected is None:
            return self._unknown(t, reasons, None, start, math.nan)
        imu = selected.imu
        source = selected.terrain_source
        assert selected.joint.position is not None
        record = selected.terrain
        notes: tuple[str, ...] = ()
        if source == USED_GRID_MAP:
            # the elevation map under the wheels at the odometry's pose (a wheel without map
            # cells: the support plane, noted)
            assert selected.grid_map is not None and selected.odometry is not None
            ground, notes, error = map_ground(self.params, selected.grid_map, selected.odometry,
                                              selected.joint.position)
            if error is not None:
                return self._unknown(t, [error], None, start, math.nan, source)
            assert ground is not None
            terrain = {name: getattr(ground, name)[None, :] for name in TERRAIN_FIELDS}
        elif record is not None:
            # the topic's sample: its (4, 4) row (terrain_source.TERRAIN_FIELDS' order) as the
            # cycle's (1, 4) rows, one copy (cycle_terrain's rows where use_plane is False)
            assert record.row is not None
            row = record.row.copy()
            terrain = {"ground_height": row[0:1], "slope_longitudinal": row[1:2], "slope_lateral": row[2:3],
                       "contact_hint": row[3:4].astype(np.uint8)}
        else:
            # the support plane under the wheels from the joints and the IMU attitude
            attitude = imu.frame.attitude[None, :] if imu is not None and imu.frame is not None else None
            terrain, errors = cycle_terrain(self.params, _PLANE, _NO_TOPIC, selected.joint.position[None, :], attitude)
            if errors:
                return self._unknown(t, [Reason(ReasonCode.SUPPORT_PLANE_ERROR, detail=errors[0])],
                                     None, start, math.nan, source)
        inp = self._model_input(selected.joint, imu, terrain)
        # the known cycle's stages (pipeline/known_cycles.py: the batch's call sequence, k = 1)
        try:
            known, self.policy_state = run_known(self.model, self.config, inp, np.array([t], dtype=np.int64),
                                                 self._no_restart, self.policy_state)
        except MODEL_ERRORS as exc:
            return self._unknown(t, [Reason(ReasonCode.MODEL_ERROR, detail=str(exc) or type(exc).__name__)], inp, start,
                                 functools.partial(self._discrepancy, inp, imu, None), source)
        inp, out, lifted, peers, policy, envelopes = known
        return CycleResult(stamp_ns=t, level=int(policy.level[0]), reasons=policy.reasons(0), output=out,
                           model_input=inp, compute_time=time.perf_counter() - start,
                           attitude_discrepancy=functools.partial(self._discrepancy, inp, imu, out),
                           criteria=peers, time_to_tip=float(policy.time_to_tip[0]), lifted_wheels=lifted[0],
                           terrain_source=source, envelope=None if envelopes is None else envelopes.cycle(0),
                           terrain_notes=notes)

    def driving_value(self, out: ModelOutput, peers: crit.CriteriaOutput) -> tuple[float, int]:
        """level_policy.driving_values of sample 0: (value, edge)."""
        value, edge = driving_values(out, peers, self.config)
        return float(value[0]), int(edge[0])

    def _unknown(self, t: int, reasons: Sequence[Reason], inp: Optional[ModelInput], start: float,
                 discrepancy: float | Callable[[], float], terrain_source: str = "") -> CycleResult:
        self.restart_monitors()
        return unknown_result(t, reasons, model_input=inp, compute_time=time.perf_counter() - start,
                              attitude_discrepancy=discrepancy, terrain_source=terrain_source)

    def _model_input(self, joint: JointRecord, imu: Optional[ImuRecord],
                     terrain: Mapping[str, np.ndarray]) -> ModelInput:
        """One-sample ModelInput from the joint record, the IMU record and the terrain stage's
        (1, 4) rows (terrain_source.TERRAIN_FIELDS). IMU quantities are used only when the IMU is
        required (then `imu` is a good, fresh record); otherwise rates are None (zero in the model).
        The fields are (1, k) views of the records' float64 arrays (the model checks their types
        and shapes, and copies what its kernel cannot take)."""
        c = self.config
        row = imu.row if c.imu_required and imu is not None else None
        if row is None:
            attitude = angular_velocity = angular_acceleration = linear_acceleration = None
        else:
            one = row[None]                      # (1, IMU_COLUMNS): the heading frame's values
            attitude = one[:, _I_ATTITUDE] if self._imu_attitude else None
            angular_velocity, angular_acceleration = one[:, _I_ANGULAR_VELOCITY], one[:, _I_ANGULAR_ACCELERATION]
            linear_acceleration = one[:, _I_LINEAR_ACCELERATION] if self._imu_acceleration else None
        assert joint.position is not None and joint.velocity is not None and joint.acceleration is not None
        return ModelInput(
            _row(joint.position), _row(joint.velocity), _row(joint.acceleration),
            np.asarray(terrain["ground_height"], dtype=float), np.asarray(terrain["slope_longitudinal"], dtype=float),
            np.asarray(terrain["slope_lateral"], dtype=float), np.asarray(terrain["contact_hint"], dtype=np.uint8),
            attitude, angular_velocity, angular_acceleration, linear_acceleration)

    def _discrepancy(self, inp: ModelInput, imu: Optional[ImuRecord], out: Optional[ModelOutput]) -> float:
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
    def feed(self, kind: str, stamp_ns: int, payload: Mapping[str, Any] | Sequence[Any]) -> Optional[CycleResult]:
        """One message: kind in MESSAGE_KINDS, stamp (ns), payload = the keyword arguments (a
        mapping) or positional arguments (a sequence) of on_joint_state/on_imu/on_terrain after
        the stamp. A joint state runs one cycle at its stamp and returns its result; imu and
        terrain return None."""
        handler = {MessageKind.JOINT_STATES: self.on_joint_state, MessageKind.IMU: self.on_imu,
                   MessageKind.TERRAIN: self.on_terrain, MessageKind.GRID_MAP: self.on_grid_map,
                   MessageKind.ODOMETRY: self.on_odometry}.get(kind)    # type: ignore[call-overload]
        if handler is None:
            raise ValueError(f"unknown message kind {kind!r}; use one of {list(MESSAGE_KINDS)}")
        if isinstance(payload, Mapping):
            handler(stamp_ns, **payload)
        else:
            handler(stamp_ns, *payload)
        return self.cycle(stamp_ns) if kind == MessageKind.JOINT_STATES else None

    def run_messages(self, messages: Iterable[Message]) -> list[CycleResult]:
        """Offline use: (kind, stamp ns, payload) messages in the order a node receives them
        (evaluate: a recording's arrival order, bag_io.InputArrays.pipeline_messages; a list in
        stamp order: :func:`sort_messages`); each joint state gives exactly one CycleResult, in
        order."""
        results = []
        for kind, stamp_ns, payload in messages:
            r = self.feed(kind, stamp_ns, payload)
            if r is not None:
                results.append(r)
        return results


def sort_messages(messages: Iterable[Message]) -> list[Message]:
    """Messages sorted by stamp, imu and terrain before joint_states at equal stamps (stable:
    messages of one kind with equal stamps keep their order)."""
    msgs = list(messages)
    for kind, _, _ in msgs:
        if kind not in KIND_ORDER:
            raise ValueError(f"unknown message kind {kind!r}; use one of {list(MESSAGE_KINDS)}")
    return sorted(msgs, key=lambda m: (int(m[1]), KIND_ORDER[m[0]]))
