"""The stability pipeline over a whole recording at once (offline evaluation; no ROS).

:func:`run_batch` gives, for decoded input arrays (bag_io.InputArrays), the cycles that
:meth:`StabilityPipeline.run_messages` gives for the same messages, cycle by cycle to 1e-9
(test_batch_evaluate checks every output field on every thesis bag in both conventions):

1. **inputs**: stamps as int ns (durations and ages as stamps.seconds, vectorised); every
   message through the node's own compiled steps at once (pipeline/input_kernel.py, from a
   fresh state: joint_rows the joint-state guard, checks and acceleration filter, after the
   layout rule once per distinct name list and counts, input_stage.joint_layout; imu_rows the
   IMU's checks, mounting, heading frame, angular acceleration and lever arm; terrain_rows the
   terrain check), the refused ones' reasons
   worded by the input stage's functions (joint_reason, imu_reason, terrain_reason);
2. **causal estimators, the node's own functions over the whole recording**: inside those
   steps (joint_rows, imu_rows; their state starts fresh here, the node calls them one message
   at a time with its state);
3. **selection**: per joint state the latest IMU and terrain sample at or before it among
   those received before it (input_kernel.select_received, the node's selection, over every
   cycle, each among the samples the node's buffer held when it ran: every input in arrival
   order, log time, as the node receives them and run_messages is fed them, the stamp guard
   the node's, _stamp_guard), UNKNOWN with the pipeline's reasons when missing, older
   than the timeouts or refused; the ground from terrain_source.cycle_terrain (the topic or the
   support plane);
4. **the known cycles' stages in one call** (known_cycles.run_known, the node's own call
   sequence with k = the known cycles): the model (model_stage.evaluate_with_contact_from_geometry:
   RoverModel.evaluate, the compiled kernel, parallel from fastpath.PARALLEL_MIN_SAMPLES samples;
   a cycle the model refuses is UNKNOWN with its message), the peer criteria, the level policy
   over every known cycle (level_policy.decide, restarted after every UNKNOWN cycle: the level
   monitor and the time to tip) and the acceleration envelope.

There is no fallback: every input the per-cycle pipeline takes, the batch takes. A recording
that jumps back in time runs timeline by timeline (:func:`run_timelines`).
"""
from __future__ import annotations

import functools
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any, TypeVar, overload

import numpy as np

from rover_stability.criteria import peer_criteria as crit
from rover_stability.criteria.acceleration_envelope import EnvelopeArrays, cycle_envelopes
from rover_stability.model import frames as fr
from rover_stability.model.margins import UNKNOWN
from rover_stability.model.rover_model import ModelInput, ModelOutput, RoverModel
from rover_stability.model.rover_parameters import RoverParams
from rover_stability.pipeline import input_kernel as kern
from rover_stability.pipeline.config import AccelerationSource, AttitudeSource, PipelineConfig, TerrainSource
from rover_stability.pipeline.cycle_result import CycleResult
from rover_stability.pipeline.estimation import (
    BUFFER_MAX_LEN,
    AngularFilterState,
    JointFilterState,
    imu_constants,
    imu_frames,
    imu_raw,
)
from rover_stability.pipeline.input_stage import (
    _joint_index,
    imu_reason,
    joint_layout,
    joint_reason,
    selection_reason,
    terrain_reason,
    terrain_reasons,
)
from rover_stability.pipeline.known_cycles import MODEL_ERRORS, model_stage, run_known
from rover_stability.pipeline.level_policy import PolicyState
from rover_stability.pipeline.map_stage import MapInputs, map_ground, select_maps
from rover_stability.pipeline.reasons import Reason, ReasonCode, reason_text
from rover_stability.pipeline.stamps import ns_from_seconds
from rover_stability.pipeline.terrain_source import (
    TERRAIN_FIELDS,
    USED_GRID_MAP,
    USED_SUPPORT_PLANE,
    USED_TOPIC,
    choose,
    cycle_terrain,
)

#: No map messages (run_batch's and run_timelines' default).
_NO_MAPS = MapInputs()


@dataclass
class BatchResult:
    """The cycles of a recording as arrays. n joint states, k of them known (not UNKNOWN).

    stamp_ns: (n,) int64 joint-state stamps; level: (n,) uint8 codes; reasons: n tuples of
    reasons.Reason (made on first access: Lazy), :attr:`reason` their texts;
    known: (k,) indices of the known
    cycles; output: ModelOutput of the k known cycles; model_input: their ModelInput;
    criteria: CriteriaOutput of the k; time_to_tip: (n,) s (NaN when UNKNOWN); elapsed: s."""

    stamp_ns: np.ndarray
    level: np.ndarray
    reasons: Sequence[tuple[Reason, ...]]
    known: np.ndarray
    output: ModelOutput
    model_input: ModelInput
    criteria: crit.CriteriaOutput
    time_to_tip: np.ndarray
    elapsed: float
    lifted: list[tuple[str, ...]] = field(default_factory=list)
    #: the acceleration envelopes of the known cycles (config.computes_envelope), else None
    envelopes: EnvelopeArrays | None = None
    #: (n,) str: the ground each cycle used (terrain_source.USED_*; "" when UNKNOWN before a
    #: choice), None: the topic for every known cycle
    terrain_source: np.ndarray | None = None
    #: cycle index -> the wheels that got the support plane instead of the map, and why
    #: (CycleResult.terrain_notes; only the cycles that have notes)
    terrain_notes: dict[int, tuple[str, ...]] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.stamp_ns.shape[0])

    @functools.cached_property
    def reason(self) -> Sequence[str]:
        """The reasons' texts (reasons.reason_text), n strings made on first access."""
        return Lazy(len(self), lambda: [reason_text(r) for r in self.reasons])

    def cycles(self) -> list[CycleResult]:
        """One CycleResult per joint state, as the per-cycle pipeline returns them (output and
        criteria one-sample views; compute_time the mean per cycle; attitude_discrepancy NaN:
        a diagnostic of the node, not an output)."""
        n = len(self)
        per = self.elapsed / max(n, 1)
        where = np.full(n, -1, dtype=np.intp)
        where[self.known] = np.arange(self.known.size)
        out_fields = [(f.name, getattr(self.output, f.name)) for f in fields(self.output)]
        in_fields = [(f.name, getattr(self.model_input, f.name)) for f in fields(self.model_input)]
        cr_fields = [(f.name, getattr(self.criteria, f.name)) for f in fields(self.criteria)]
        result = []
        stamps = self.stamp_ns.tolist()
        for i in range(n):
            j = int(where[i])
            if j < 0:
                result.append(CycleResult(stamp_ns=stamps[i], level=int(self.level[i]),
                                          reasons=self.reasons[i], output=None, model_input=None,
                                          compute_time=per, terrain_source=(
                                              "" if self.terrain_source is None else str(self.terrain_source[i]))))
                continue
            s = slice(j, j + 1)
            out = ModelOutput(**{k: (v if k in ("weight", "convention") else v[s]) for k, v in out_fields})
            in_kw: dict[str, Any] = {k: (None if v is None else v[s]) for k, v in in_fields}
            inp = ModelInput(**in_kw)
            peers = crit.CriteriaOutput(**{k: v[s] for k, v in cr_fields})
            result.append(CycleResult(stamp_ns=stamps[i], level=int(self.level[i]),
                                      reasons=self.reasons[i], output=out, model_input=inp, compute_time=per,
                                      criteria=peers, time_to_tip=float(self.time_to_tip[i]),
                                      lifted_wheels=self.lifted[j] if self.lifted else (),
                                      terrain_source=(USED_TOPIC if self.terrain_source is None
                                                      else str(self.terrain_source[i])),
                                      envelope=None if self.envelopes is None else self.envelopes.cycle(j),
                                      terrain_notes=self.terrain_notes.get(i, ())))
        return result


# --- inputs ------------------------------------------------------------------------------------
def seconds(ns: np.ndarray) -> np.ndarray:
    """stamps.seconds (int ns * 1e-9) of an int64 array, vectorised (the same float operations)."""
    return np.asarray(ns, dtype=np.int64).astype(np.float64) * 1e-9


def _stamp_guard(ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The node's stamp guard over a kind's samples in arrival order ns (m,) int64, from a fresh
    state (input_kernel.guard_rows): (refused (m,) bool: a stamp not after the last accepted
    one; buffered (m,) int64: the stamp each sample holds in the input's buffer, its own, or the
    last accepted one for a refused sample, where the guard records the refusal)."""
    m = ns.shape[0]
    refused, buffered = np.empty(m, dtype=np.bool_), np.empty(m, dtype=np.int64)
    kern.guard_rows(np.ascontiguousarray(ns, dtype=np.int64), np.zeros(2, np.int64), buffered, refused)
    return refused, buffered


@dataclass
class _Joints:
    position: np.ndarray          # (n, 12) frames.JOINTS order (rows of refused states: whatever was there)
    velocity: np.ndarray          # (n, 12)
    acceleration: np.ndarray      # (n, 12) NaN rows where there is none
    reasons: dict[int, Reason]    # the refused or pending joint states' reasons


def _joint_arrays(arrays: Any, config: PipelineConfig, joint_ns: np.ndarray) -> _Joints:
    """The joint states through the node's steps: the layout (input_stage.joint_layout, once per
    distinct name list and counts of the recording, the positions and velocities then mapped to
    frames.JOINTS for all its rows at once), then the stamp guard, the finiteness check and the
    acceleration filter over the whole recording at once (input_kernel.joint_rows, from a fresh
    state); the reasons worded by input_stage.joint_reason."""
    js = arrays.arrays["joint_states"]
    n = len(js)
    names = js.columns["name"]
    wanted = [config.joint_names[j] for j in fr.JOINTS]
    pos_c, vel_c = np.asarray(js.columns["position"], float), np.asarray(js.columns["velocity"], float)
    rows = np.zeros((n, kern.JOINT_COLUMNS))
    meta = np.zeros((n, 2), np.int64)
    # group the rows by layout (a recording has one or a few): by runs of rows sharing one name
    # object (the decoder gives the rows of one template the same tuple) and the same counts
    npos_a, nvel_a = js.counts["position"], js.counts["velocity"]
    ids = np.fromiter(map(id, names), dtype=np.int64, count=n)
    starts = np.flatnonzero(np.concatenate([[n > 0], (ids[1:] != ids[:-1]) | (npos_a[1:] != npos_a[:-1])
                                            | (nvel_a[1:] != nvel_a[:-1])])).tolist()
    layouts: dict[tuple[tuple[str, ...], int, int], list[tuple[int, int]]] = {}
    for a, b in zip(starts, starts[1:] + [n]):
        layouts.setdefault((tuple(names[a]), int(npos_a[a]), int(nvel_a[a])), []).append((a, b))
    pre: dict[int, Reason] = {}
    for (key, n_position, n_velocity), runs in layouts.items():
        index = _joint_index(list(key), wanted)
        err = joint_layout(key, n_position, n_velocity, index)
        group = np.concatenate([np.arange(a, b, dtype=np.intp) for a, b in runs])
        if err is not None:
            pre.update((i, err) for i in group.tolist())
            meta[group, 0] = kern.JOINT_PRE_REFUSED
            continue
        assert index[2] is not None
        rows[group, kern.J_POSITION:kern.J_POSITION + 12] = pos_c[group][:, index[2]]
        rows[group, kern.J_VELOCITY:kern.J_VELOCITY + 12] = vel_c[group][:, index[2]]
    state = JointFilterState()
    kern.joint_rows(np.ascontiguousarray(joint_ns, dtype=np.int64), rows, meta, state.ints, state.floats,
                    float(config.joint_accel_time_constant), float(config.max_stamp_gap))
    reasons: dict[int, Reason] = {}
    for i in np.flatnonzero(meta[:, 0] != kern.JOINT_OK).tolist():
        r = joint_reason(int(meta[i, 0]), int(meta[i, 1]), float(rows[i, kern.J_GAP]), int(joint_ns[i]), pre.get(i))
        assert r is not None
        reasons[i] = r
    return _Joints(rows[:, kern.J_POSITION:kern.J_POSITION + 12], rows[:, kern.J_VELOCITY:kern.J_VELOCITY + 12],
                   rows[:, kern.J_ACCELERATION:kern.J_ACCELERATION + 12], reasons)


@dataclass
class _Imu:
    stamp_ns: np.ndarray          # (m,) int64 the stamps as held in the buffer (_stamp_guard)
    attitude: np.ndarray          # (m, 3) REP roll, pitch, yaw (NaN rows: refused samples)
    angular_velocity: np.ndarray  # (m, 3) heading frame
    linear_acceleration: np.ndarray
    angular_acceleration: np.ndarray
    refused: dict[int, Reason]    # the refused samples' reasons


def _imu(arrays: Any, params: RoverParams, config: PipelineConfig) -> _Imu:
    """Every IMU sample, in arrival order, through the node's step at once (input_kernel.imu_rows
    from a fresh state over the rows the stamp guard passes: checks, mounting, heading frame,
    angular acceleration, lever arm); the refused ones' reasons: a stamp not after the last
    accepted one (the guard, _stamp_guard), or input_stage.imu_reason of the step's status."""
    imu = arrays.arrays["imu"]
    c = imu.columns
    ns = np.asarray(arrays.stamp_ns["imu"], dtype=np.int64)
    m = ns.shape[0]
    raw = imu_raw(np.column_stack([np.asarray(c[f"orientation.{k}"], float) for k in "xyzw"]).reshape(m, 4),
                  np.asarray(c["orientation_covariance"], float).reshape(m, -1)[:, 0],
                  np.column_stack([np.asarray(c[f"angular_velocity.{k}"], float) for k in "xyz"]).reshape(m, 3),
                  np.column_stack([np.asarray(c[f"linear_acceleration.{k}"], float) for k in "xyz"]).reshape(m, 3))
    backwards, buffered = _stamp_guard(ns)
    rows = np.flatnonzero(~backwards)
    constants = imu_constants(config.imu_mounting, params.gravity, config.quaternion_tolerance, config.max_stamp_gap)
    out = np.full((m, kern.IMU_COLUMNS), np.nan)
    status = np.full(m, -1, np.int64)
    frames, status[rows], _ = imu_frames(ns[rows], raw[rows], constants, AngularFilterState())
    good = status == kern.IMU_OK
    out[rows] = frames
    out[~good] = np.nan
    refused: dict[int, Reason] = {}
    for i in np.flatnonzero(~good).tolist():
        if backwards[i]:
            refused[i] = Reason(ReasonCode.IMU_BACKWARDS, "", int(ns[i]), int(buffered[i]))
            continue
        err = imu_reason(int(status[i]), float(frames[np.searchsorted(rows, i), kern.I_NORM]))
        assert err is not None
        refused[i] = err
    return _Imu(buffered, out[:, kern.I_ATTITUDE:kern.I_ATTITUDE + 3],
                out[:, kern.I_ANGULAR_VELOCITY:kern.I_ANGULAR_VELOCITY + 3],
                out[:, kern.I_LINEAR_ACCELERATION:kern.I_LINEAR_ACCELERATION + 3],
                out[:, kern.I_ANGULAR_ACCELERATION:kern.I_ANGULAR_ACCELERATION + 3], refused)


def _terrain(arrays: Any) -> tuple[dict[str, np.ndarray], dict[int, Reason], np.ndarray]:
    """The terrain samples' columns (arrival order), the refused ones' reasons: a stamp not after
    the last accepted one (the guard, _stamp_guard), or input_stage.terrain_reason of the node's
    check over every sample at once (input_kernel.terrain_rows); and the stamps as held in the
    buffer (_stamp_guard)."""
    ter = arrays.arrays["terrain"]
    ns = np.asarray(arrays.stamp_ns["terrain"], dtype=np.int64)
    rows = np.stack([np.asarray(ter.columns[name], dtype=float).reshape(-1, 4) for name in TERRAIN_FIELDS], axis=1)
    status = np.empty((rows.shape[0], 3), np.int64)
    kern.terrain_rows(rows, status)
    backwards, buffered = _stamp_guard(ns)
    good = ~backwards & (status[:, 0] == kern.TERRAIN_OK)
    refused: dict[int, Reason] = {}
    for i in np.flatnonzero(~good).tolist():
        if backwards[i]:
            refused[i] = Reason(ReasonCode.TERRAIN_BACKWARDS, "", int(ns[i]), int(buffered[i]))
            continue
        err = terrain_reason(status[i], rows[i])
        assert err is not None
        refused[i] = err
    cols = {name: rows[:, f] for f, name in enumerate(TERRAIN_FIELDS)}
    cols["contact_hint"] = np.where(good[:, None], cols["contact_hint"], 0).astype(np.uint8)
    return cols, refused, buffered


def _windows(buffered: np.ndarray, sample_log: np.ndarray, joint_log: np.ndarray, duration: float,
             max_len: int = BUFFER_MAX_LEN) -> tuple[np.ndarray, np.ndarray]:
    """The node's buffer (estimation.StampedBuffer) of one input when each cycle ran: (lo, hi)
    (n,) int64, the samples lo <= j < hi it held then. hi: those received before the cycle (logged
    before its joint state, or at its log time: they come first, KIND_ORDER); lo: after the
    buffer's pruning to `duration` s behind the newest (one older sample kept) and to max_len
    samples (StampedBuffer's)."""
    hi = np.searchsorted(sample_log, joint_log, side="right").astype(np.int64)
    newest = buffered[np.maximum(hi - 1, 0)] if buffered.size else np.zeros(hi.shape, np.int64)
    pruned = np.searchsorted(buffered[1:], newest - ns_from_seconds(duration), side="left").astype(np.int64)
    lo = np.maximum(np.minimum(pruned, np.maximum(hi - 1, 0)), hi - max_len)
    return np.ascontiguousarray(np.maximum(lo, 0)), np.ascontiguousarray(hi)


def _select(kind: str, buffered: np.ndarray, sample_log: np.ndarray, joint_ns: np.ndarray, joint_log: np.ndarray,
            config: PipelineConfig, timeout: float, refused: dict[int, Reason]) -> tuple[np.ndarray, dict[int, Reason]]:
    """Index of the sample each cycle selects ((n,), -1 none) and the pipeline's reason where
    there is no fresh good one (input_kernel.select_received: the node's selection, each cycle
    among the samples its buffer held when it ran, _windows): none, too old, or the selected
    sample's refusal (`refused`: sample row -> its reason). buffered: the samples' stamps as the
    buffer holds them (_stamp_guard), in arrival order (their log times sample_log)."""
    buffered = np.ascontiguousarray(buffered, dtype=np.int64)
    usable = np.ones(buffered.shape[0], dtype=np.bool_)
    usable[list(refused)] = False
    n = joint_ns.shape[0]
    out = np.empty((n, 2), np.int64)
    age = np.empty(n)
    lo, hi = _windows(buffered, np.asarray(sample_log, dtype=np.int64), joint_log, config.buffer_duration)
    kern.select_received(buffered, usable, lo, hi, np.ascontiguousarray(joint_ns, dtype=np.int64), float(timeout),
                         out, age)
    reasons: dict[int, Reason] = {}
    for i in np.flatnonzero(out[:, 1] != kern.SELECT_OK).tolist():
        status = int(out[i, 1])
        r = (refused[int(out[i, 0])] if status == kern.SELECT_REFUSED
             else selection_reason(kind, status, float(age[i]), timeout))
        assert r is not None
        reasons[i] = r
    return out[:, 0], reasons


# --- the whole recording -------------------------------------------------------------------------
def run_batch(arrays: Any, params: RoverParams, config: PipelineConfig,
              model: RoverModel | None = None, *, maps: MapInputs = _NO_MAPS) -> BatchResult:
    """The cycles of `arrays` (bag_io.InputArrays: each kind's rows in arrival order, one
    timeline) as the per-cycle pipeline fed them in arrival order gives them (see the module
    docstring); maps: the recording's grid map and odometry messages (bag_io.read_map_messages),
    used under terrain_source grid_map or auto (pipeline/map_stage). ValueError without joint
    states (a bag reader requires them)."""
    start = time.perf_counter()
    c = config
    if "joint_states" not in arrays.arrays:
        raise ValueError("run_batch: no joint states")
    joint_ns = np.asarray(arrays.stamp_ns["joint_states"], dtype=np.int64)
    joint_log = np.asarray(arrays.arrays["joint_states"].log_time_ns, dtype=np.int64)
    n = joint_ns.size
    joints = _joint_arrays(arrays, c, joint_ns)
    position, velocity, acc = joints.position, joints.velocity, joints.acceleration
    # why each cycle is UNKNOWN, in the pipeline's order (joints, imu, terrain): only the cycles
    # that have a reason get a list (a recording has few)
    reasons: dict[int, list[Reason]] = {}

    def add(i: int, reason: Reason) -> None:
        reasons.setdefault(i, []).append(reason)

    for i, r in sorted(joints.reasons.items()):    # refused, or no acceleration yet (pending)
        add(i, r)
    imu = None
    if c.imu_required and "imu" not in arrays.arrays:
        for i in range(n):
            add(i, Reason(ReasonCode.NO_IMU))
    elif c.imu_required:
        imu = _imu(arrays, params, c)
        imu_idx, imu_refusals = _select("imu", imu.stamp_ns, arrays.arrays["imu"].log_time_ns, joint_ns, joint_log, c,
                                        c.imu_timeout, imu.refused)
        for i, r in sorted(imu_refusals.items()):
            add(i, r)
    has_topic = "terrain" in arrays.arrays
    terrain, ter_refused, ter_ns = (_terrain(arrays) if has_topic else (
        {name: np.zeros((0, 4)) for name in TERRAIN_FIELDS}, {}, np.zeros(0, dtype=np.int64)))
    ter_log = arrays.arrays["terrain"].log_time_ns if has_topic else np.zeros(0, dtype=np.int64)
    ter_idx, ter_reason = _select("terrain", ter_ns, ter_log, joint_ns, joint_log, c, c.terrain_timeout, ter_refused)
    # as InputStage.select, per cycle: the choice depends only on whether the topic is fresh
    plane = c.support_plane_possible
    stale = sorted(ter_reason)
    selection = None
    if c.terrain_source == TerrainSource.GRID_MAP or (c.terrain_source == TerrainSource.AUTO and maps):
        # the map inputs cycle by cycle (map_stage: the input stage's own intake and choice)
        selection = select_maps(params, c, maps, joint_ns, joint_log, ter_reason)
        source = np.empty(n, dtype=object)
        for i in range(n):
            source[i] = choose(c.terrain_source, i not in ter_reason, plane, selection.maps[i] is not None)
            for r in terrain_reasons(c.terrain_source, source[i], bool(selection.refuse[i]), ter_reason.get(i),
                                     selection.reasons[i]):
                add(i, r)
    else:
        used = {fresh: choose(c.terrain_source, fresh, plane) for fresh in (True, False)}
        if not used[False]:
            for i in stale:
                add(i, ter_reason[i])
        if not used[True]:                                   # (a valid configuration never has it)
            for i in sorted(set(range(n)) - set(stale)):
                add(i, Reason(ReasonCode.NONE))
        fresh_topic = np.ones(n, dtype=bool)
        fresh_topic[stale] = False
        source = np.where(fresh_topic, used[True], used[False]).astype(object)
    is_known = np.ones(n, dtype=bool)
    is_known[list(reasons)] = False
    known = np.flatnonzero(is_known)
    # the terrain stage: the topic's sample, the map or the support plane, as the cycle uses it
    ii = imu_idx[known] if imu is not None else None
    ti = ter_idx[known]
    topic = {name: (terrain[name][ti] if terrain[name].shape[0] else np.zeros((known.size, 4), terrain[name].dtype))
             for name in TERRAIN_FIELDS}
    use_plane = source[known] == USED_SUPPORT_PLANE
    rows, plane_errors = cycle_terrain(params, use_plane, topic, position[known],
                                       imu.attitude[ii] if imu is not None and ii is not None else None)
    ground_errors = {j: Reason(ReasonCode.SUPPORT_PLANE_ERROR, detail=text) for j, text in plane_errors.items()}
    notes: dict[int, tuple[str, ...]] = {}
    if selection is not None:
        for j in np.flatnonzero(source[known] == USED_GRID_MAP).tolist():
            i = int(known[j])
            emap, odom = selection.maps[i], selection.odometry[i]
            assert emap is not None and odom is not None
            ground, notes_i, error = map_ground(params, emap, odom, position[i])
            if error is not None:
                ground_errors[j] = error
                continue
            assert ground is not None
            for name in TERRAIN_FIELDS:
                rows[name][j] = getattr(ground, name)
            if notes_i:
                notes[i] = notes_i
    if ground_errors:                        # those cycles are UNKNOWN: no ground under them
        for j in sorted(ground_errors):
            reasons[int(known[j])] = [ground_errors[j]]
        keep = np.setdiff1d(np.arange(known.size), np.array(sorted(ground_errors), dtype=np.intp))
        known, ti = known[keep], ti[keep]
        ii = ii[keep] if ii is not None else None
        rows = {name: v[keep] for name, v in rows.items()}
    source_all = np.where(is_known, source, "").astype(object)
    kw: dict[str, Any] = {}
    if imu is not None:
        assert ii is not None
        kw["attitude"] = imu.attitude[ii] if c.attitude_source == AttitudeSource.IMU else None
        kw["angular_velocity"] = imu.angular_velocity[ii]
        kw["angular_acceleration"] = imu.angular_acceleration[ii]
        from_imu = c.acceleration_source == AccelerationSource.IMU
        kw["linear_acceleration"] = imu.linear_acceleration[ii] if from_imu else None
    inp = ModelInput(joint_position=position[known], joint_velocity=velocity[known],
                     joint_acceleration=acc[known], **rows, **kw)
    model = model if model is not None else RoverModel(params, c.convention, backend=c.model_backend)
    if known.size == 0:                  # not one known cycle: the outputs with no rows
        return _no_known_cycle(model, c, joint_ns, reasons, source_all, start)
    restart = np.ones(known.size, dtype=bool)        # the policy restarts after an UNKNOWN cycle
    restart[1:] = np.diff(known) != 1
    try:
        # the known cycles' stages (pipeline/known_cycles.py: the node's call sequence, k = n)
        stages, _ = run_known(model, c, inp, joint_ns[known], restart, PolicyState())
    except MODEL_ERRORS:
        # the cycles the model refuses, each alone (its own message), are UNKNOWN; the rest again
        refused: dict[int, str] = {}
        for j in range(len(inp)):
            try:
                model_stage(model, inp.sample(j), c)
            except MODEL_ERRORS as exc:
                refused[j] = str(exc) or type(exc).__name__
        if not refused:
            raise RuntimeError("the model refused the batch but no cycle alone") from None
        for j, text in refused.items():
            reasons[int(known[j])] = [Reason(ReasonCode.MODEL_ERROR, detail=text)]
        keep = np.setdiff1d(np.arange(len(inp)), np.array(sorted(refused), dtype=np.intp))
        known = known[keep]
        kept: dict[str, Any] = {f.name: (None if getattr(inp, f.name) is None else getattr(inp, f.name)[keep])
                                for f in fields(inp)}
        inp = ModelInput(**kept)
        if known.size == 0:
            return _no_known_cycle(model, c, joint_ns, reasons, source_all, start)
        restart = np.ones(known.size, dtype=bool)
        restart[1:] = np.diff(known) != 1
        stages, _ = run_known(model, c, inp, joint_ns[known], restart, PolicyState())
    inp, out, lifted, peers, policy, envelope_rows = stages
    level = np.full(n, UNKNOWN, dtype=np.uint8)
    level[known] = policy.level
    ttt = np.full(n, np.nan)
    ttt[known] = policy.time_to_tip

    def reason_items() -> list[tuple[Reason, ...]]:
        items: list[tuple[Reason, ...]] = [()] * n
        for i, r in reasons.items():
            items[i] = tuple(r)
        for j, i in enumerate(known.tolist()):
            items[i] = policy.reasons(j)
        return items

    envelopes = None if envelope_rows is None else envelope_rows.arrays()
    return BatchResult(lifted=lifted, stamp_ns=joint_ns, level=level, reasons=Lazy(n, reason_items), known=known,
                       output=out, model_input=inp, criteria=peers, time_to_tip=ttt,
                       elapsed=time.perf_counter() - start, envelopes=envelopes, terrain_source=source_all,
                       terrain_notes=notes)


def _no_rows(x: Any) -> Any:
    """A one-row result dataclass (ModelInput, ModelOutput, CriteriaOutput, EnvelopeArrays) with
    no rows: every per-row array cut to [:0], scalars kept."""
    return replace(x, **{f.name: v[:0] for f in fields(x)
                         if isinstance(v := getattr(x, f.name), np.ndarray) and v.ndim and v.shape[0] == 1})


def _no_known_cycle(model: RoverModel, c: PipelineConfig, joint_ns: np.ndarray, reasons: dict[int, list[Reason]],
                    source: np.ndarray, start: float) -> BatchResult:
    """The BatchResult of a recording without one known cycle: every cycle UNKNOWN with its
    reasons; the outputs with the shapes of the model's but no rows (the model refuses an empty
    input: its shapes come from one cycle of Conf_0 at rest, kernel_cache.warm_input, cut away)."""
    from rover_stability.model.kernel_cache import warm_input

    inp, out, _lifted, peers = model_stage(model, warm_input(1), c)
    envelopes = cycle_envelopes(model, inp, c.levels.alarm, out).arrays() if c.computes_envelope else None
    n = int(joint_ns.shape[0])
    items = [tuple(reasons.get(i, ())) for i in range(n)]
    return BatchResult(lifted=[], stamp_ns=joint_ns, level=np.full(n, UNKNOWN, dtype=np.uint8),
                       reasons=items, known=np.zeros(0, dtype=np.intp), output=_no_rows(out),
                       model_input=_no_rows(inp), criteria=_no_rows(peers), time_to_tip=np.full(n, np.nan),
                       elapsed=time.perf_counter() - start,
                       envelopes=None if envelopes is None else _no_rows(envelopes), terrain_source=source)


T = TypeVar("T")


class Lazy(Sequence[T]):
    """n items made on first access by `make` (BatchResult.reasons: the CSV needs none)."""

    def __init__(self, n: int, make: Callable[[], list[T]]) -> None:
        self._n = n
        self._make: Callable[[], list[T]] | None = make
        self._items: list[T] | None = None

    def _all(self) -> list[T]:
        if self._items is None:
            assert self._make is not None
            self._items = self._make()
            self._make = None
        return self._items

    def __len__(self) -> int:
        return self._n

    @overload
    def __getitem__(self, i: int) -> T: ...

    @overload
    def __getitem__(self, i: slice) -> list[T]: ...

    def __getitem__(self, i: int | slice) -> T | list[T]:
        return self._all()[i]

    def __iter__(self) -> Iterator[T]:
        return iter(self._all())

    def __eq__(self, other: object) -> bool:
        if isinstance(other, Sequence):
            return list(self) == list(other)
        return NotImplemented

    __hash__ = None  # type: ignore[assignment]   # (a list's equality)


def _concatenate_rows(parts: Sequence[Any]) -> Any:
    """One dataclass of per-sample arrays from several (the arrays concatenated along the
    samples; other fields, weight and convention, from the first)."""
    first = parts[0]
    kw: dict[str, Any] = {}
    for f in fields(first):
        values = [getattr(p, f.name) for p in parts]
        if isinstance(values[0], np.ndarray):
            kw[f.name] = np.concatenate(values)
        else:
            kw[f.name] = values[0]
    return type(first)(**kw)


def run_timelines(arrays: Any, timelines: dict[str, np.ndarray], params: RoverParams, config: PipelineConfig,
                  model: RoverModel | None = None, *, maps: MapInputs = _NO_MAPS,
                  map_timelines: np.ndarray | None = None) -> BatchResult:
    """The cycles of a recording that jumps back in time (time_jump.py; `timelines`: kind ->
    (n,) the timeline of each row, bag_io.InputArrays.timelines): run_batch over each timeline
    from a fresh state, as the pipeline restarts on a jump, the results one after the other.
    maps (bag_io.read_map_messages, arrival order) with their timelines `map_timelines` (m,)
    (bag_io.InputArrays.map_timelines: the one current when each arrived; the node drops its
    maps at a jump): each timeline gets its own."""
    model = model if model is not None else RoverModel(params, config.convention, backend=config.model_backend)
    if map_timelines is None:
        if len(maps):
            raise ValueError("run_timelines: map messages need their timelines (InputArrays.map_timelines)")
        map_timelines = np.zeros(0, dtype=np.int64)
    count = 1 + max(int(t.max()) for t in timelines.values() if t.size)
    parts = []
    for line in range(count):
        rows = {kind: np.flatnonzero(timelines[kind] == line) for kind in arrays.arrays}
        if rows.get("joint_states") is None or rows["joint_states"].size == 0:
            continue                                         # no cycle on this timeline
        sub = _Rows({kind: a.take(rows[kind]) for kind, a in arrays.arrays.items()},
                    {kind: np.asarray(arrays.stamp_ns[kind])[rows[kind]] for kind in arrays.arrays})
        parts.append(run_batch(sub, params, config, model, maps=maps.take(np.flatnonzero(map_timelines == line))))
    if not parts:
        raise ValueError("run_timelines: no joint states")
    return concatenate(parts)


@dataclass
class _Rows:
    """The rows of one timeline, as run_batch reads bag_io.InputArrays (arrays, stamp_ns)."""

    arrays: dict[str, Any]
    stamp_ns: dict[str, np.ndarray]


def _concatenate_envelopes(parts: Sequence[EnvelopeArrays | None]) -> EnvelopeArrays | None:
    """The envelopes of consecutive stretches as one (None when the stretches have none)."""
    if any(p is None for p in parts):
        return None
    arrays = [p for p in parts if p is not None]
    columns: dict[str, Any] = {f.name: np.concatenate([getattr(p, f.name) for p in arrays])
                               for f in fields(arrays[0]) if f.name != "level"}
    return replace(arrays[0], **columns)


def concatenate(parts: Sequence[BatchResult]) -> BatchResult:
    """BatchResults of consecutive stretches of cycles as one."""
    if len(parts) == 1:
        return parts[0]
    offsets = np.cumsum([0] + [len(p) for p in parts[:-1]])
    n = sum(len(p) for p in parts)
    sources = [p.terrain_source if p.terrain_source is not None else
               np.where(np.isin(np.arange(len(p)), p.known), USED_TOPIC, "").astype(object) for p in parts]
    return BatchResult(
        stamp_ns=np.concatenate([p.stamp_ns for p in parts]), level=np.concatenate([p.level for p in parts]),
        reasons=Lazy(n, lambda: [r for p in parts for r in p.reasons]),
        known=np.concatenate([p.known + off for p, off in zip(parts, offsets.tolist())]),
        output=_concatenate_rows([p.output for p in parts]),
        model_input=_concatenate_rows([p.model_input for p in parts]),
        criteria=_concatenate_rows([p.criteria for p in parts]),
        time_to_tip=np.concatenate([p.time_to_tip for p in parts]), elapsed=sum(p.elapsed for p in parts),
        lifted=[x for p in parts for x in (p.lifted or [()] * p.known.size)],
        envelopes=_concatenate_envelopes([p.envelopes for p in parts]), terrain_source=np.concatenate(sources),
        terrain_notes={i + off: v for p, off in zip(parts, offsets.tolist()) for i, v in p.terrain_notes.items()})
