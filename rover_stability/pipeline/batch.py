"""The stability pipeline over a whole recording at once (offline evaluation; pure numpy).

:func:`run_batch` gives, for decoded input arrays (bag_io.InputArrays), the cycles that
:meth:`StabilityPipeline.run_messages` gives for the same messages, cycle by cycle to 1e-9
(test_batch_evaluate checks every output field on every thesis bag in both conventions):

1. **inputs**: stamps as int ns (durations and ages as stamps.seconds, vectorised); the joint
   states' names mapped once to frames.JOINTS; every IMU sample turned into the heading frame
   at once (estimation.imu_in_heading_frame_numpy on stacked arrays: the model's heading
   removal, model.attitude.remove_heading);
2. **causal estimators, the node's own functions over the whole recording** (estimation.
   joint_accelerations, angular_accelerations: their state starts fresh here; the node calls
   them one message at a time with its state);
3. **selection**: per joint state the latest IMU and terrain sample at or before it (a
   searchsorted on the ns stamps, the order run_messages feeds them), UNKNOWN with the
   pipeline's reasons when missing or older than the timeouts;
4. **the model in one batch call** (RoverModel.evaluate: the compiled kernel, parallel from
   fastpath.PARALLEL_MIN_SAMPLES samples) and the peer criteria in one vectorised call;
5. **the level policy over every known cycle** (level_policy.decide, the node's own, restarted
   after every UNKNOWN cycle: the level monitor and the time to tip).

Inputs the batch path does not reproduce message by message (a message the pipeline would
refuse: non-finite or non-unit values, stamps that do not increase, joint-name lists that change,
an IMU without orientation; a model error) make :func:`run_batch` raise :class:`NotBatchable`;
the caller then runs the per-cycle pipeline, which handles them, so results never depend on the
path.
"""
from __future__ import annotations

import functools
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field, fields
from typing import Any, TypeVar, overload

import numpy as np

from rover_stability.criteria import peer_criteria as crit
from rover_stability.criteria.acceleration_envelope import AccelerationEnvelope, cycle_envelope
from rover_stability.model import frames as fr
from rover_stability.model.margins import UNKNOWN
from rover_stability.model.rover_model import ModelInput, ModelOutput, RoverModel
from rover_stability.model.rover_parameters import RoverParams
from rover_stability.pipeline.config import AccelerationSource, AttitudeSource, PipelineConfig
from rover_stability.pipeline.cycle_result import CycleResult
from rover_stability.pipeline.estimation import (
    AngularFilterState,
    JointFilterState,
    angular_accelerations,
    at_platform_centre,
    imu_in_heading_frame_numpy,
    joint_accelerations,
    mounted_in_platform_axes,
)
from rover_stability.pipeline.input_stage import _joint_index
from rover_stability.pipeline.level_policy import PolicyState, decide
from rover_stability.pipeline.model_stage import evaluate_with_contact_from_geometry
from rover_stability.pipeline.reasons import Reason, ReasonCode, reason_text
from rover_stability.pipeline.terrain_source import (
    TERRAIN_FIELDS,
    USED_SUPPORT_PLANE,
    USED_TOPIC,
    choose,
    cycle_terrain,
)


class NotBatchable(ValueError):
    """The inputs need the per-cycle pipeline (the message says why)."""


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
    #: the acceleration envelope of each known cycle (config.acceleration_envelope), else empty
    envelopes: list[AccelerationEnvelope] = field(default_factory=list)
    #: (n,) str: the ground each cycle used (terrain_source.USED_*; "" when UNKNOWN before a
    #: choice), None: the topic for every known cycle
    terrain_source: np.ndarray | None = None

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
                                      envelope=self.envelopes[j] if self.envelopes else None))
        return result


# --- inputs ------------------------------------------------------------------------------------
def seconds(ns: np.ndarray) -> np.ndarray:
    """stamps.seconds (int ns * 1e-9) of an int64 array, vectorised (the same float operations)."""
    return np.asarray(ns, dtype=np.int64).astype(np.float64) * 1e-9


def _increasing(ns: np.ndarray, what: str) -> None:
    """The stamp guard: every stamp after the last accepted one (else NotBatchable)."""
    if ns.size > 1 and not np.all(ns[1:] > ns[:-1]):
        raise NotBatchable(f"{what} stamps do not increase")


def _joint_arrays(arrays: Any, config: PipelineConfig) -> tuple[np.ndarray, np.ndarray]:
    """(position, velocity) (n, 12) in frames.JOINTS order; NotBatchable unless every joint
    state has the same names, all joints, and finite positions and velocities."""
    js = arrays.arrays["joint_states"]
    names = js.columns["name"]
    first = names[0]
    if any(n is not first and n != first for n in names):
        raise NotBatchable("joint-state names change")
    duplicate, missing, idx = _joint_index(list(first), [config.joint_names[j] for j in fr.JOINTS])
    if duplicate is not None or missing is not None or idx is None:
        raise NotBatchable(reason_text(r for r in (duplicate, missing) if r is not None))
    k = len(first)
    pos, vel = js.columns["position"], js.columns["velocity"]
    if not (np.all(js.counts["position"] == k) and np.all(js.counts["velocity"] == k)):
        raise NotBatchable("joint-state positions/velocities do not match the names")
    p, v = np.asarray(pos, float)[:, idx], np.asarray(vel, float)[:, idx]
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(v))):
        raise NotBatchable("a joint state is not finite")
    return p, v


@dataclass
class _Imu:
    stamp_ns: np.ndarray          # (m,) int64
    attitude: np.ndarray          # (m, 3) REP roll, pitch, yaw
    angular_velocity: np.ndarray  # (m, 3) heading frame
    linear_acceleration: np.ndarray
    angular_acceleration: np.ndarray


def _imu(arrays: Any, params: RoverParams, config: PipelineConfig) -> _Imu:
    """imu_in_heading_frame and the angular-acceleration estimate for every IMU sample;
    NotBatchable when a sample would be refused (no orientation, not finite, not unit)."""
    imu = arrays.arrays["imu"]
    c = imu.columns
    ns = np.asarray(arrays.stamp_ns["imu"], dtype=np.int64)
    _increasing(ns, "imu")
    q = np.column_stack([np.asarray(c[f"orientation.{k}"], float) for k in "xyzw"])
    w = np.column_stack([np.asarray(c[f"angular_velocity.{k}"], float) for k in "xyz"])
    f = np.column_stack([np.asarray(c[f"linear_acceleration.{k}"], float) for k in "xyz"])
    if np.any(np.asarray(c["orientation_covariance"], float)[:, 0] == -1.0):
        raise NotBatchable("an imu sample has no orientation")
    if not (np.all(np.isfinite(w)) and np.all(np.isfinite(f)) and np.all(np.isfinite(q))):
        raise NotBatchable("an imu sample is not finite")
    mounting = config.imu_mounting
    if not mounting.is_identity:        # the samples in the platform's axes (model/imu_mounting.py)
        q, w, f = mounted_in_platform_axes(mounting, q, w, f)
    norm = np.linalg.norm(q, axis=-1)
    if np.any(norm < 1e-12) or np.any(np.abs(norm - 1.0) > config.quaternion_tolerance):
        raise NotBatchable("an imu quaternion is not unit")
    frame = imu_in_heading_frame_numpy(q, w, f, params.gravity, config.quaternion_tolerance)
    alpha, _ = angular_accelerations(ns, frame.angular_velocity_world, frame.heading, AngularFilterState(),
                                     max_gap=config.max_stamp_gap)
    linear = frame.linear_acceleration
    if any(mounting.xyz):               # the specific force at the platform centre
        linear = at_platform_centre(mounting, frame.rotation, linear, frame.angular_velocity, alpha)
    return _Imu(ns, frame.attitude, frame.angular_velocity, linear, alpha)


def _terrain(arrays: Any) -> dict[str, np.ndarray]:
    ter = arrays.arrays["terrain"]
    _increasing(np.asarray(arrays.stamp_ns["terrain"], dtype=np.int64), "terrain")
    cols = {name: np.asarray(ter.columns[name], float) for name in
            ("ground_height", "slope_longitudinal", "slope_lateral", "contact_hint")}
    if not all(np.all(np.isfinite(v)) for v in cols.values()):
        raise NotBatchable("a terrain sample is not finite")
    if not np.all(np.isin(cols["contact_hint"], (0.0, 1.0, 2.0))):
        raise NotBatchable("a terrain contact hint is not 0, 1 or 2")
    cols["contact_hint"] = cols["contact_hint"].astype(np.uint8)
    return cols


#: per kind: the reason codes of no sample received and of one older than the timeout
_SELECT_CODES = {"imu": (ReasonCode.NO_IMU, ReasonCode.IMU_STALE),
                 "terrain": (ReasonCode.NO_TERRAIN, ReasonCode.TERRAIN_STALE)}


def _select(kind: str, sample_ns: np.ndarray, joint_ns: np.ndarray, timeout: float
            ) -> tuple[np.ndarray, dict[int, Reason]]:
    """Index of the latest sample at or before each joint state ((n,), -1 none) and the
    pipeline's reason where there is no fresh one ("" otherwise)."""
    sample_ns = np.asarray(sample_ns, dtype=np.int64)
    idx = np.searchsorted(sample_ns, joint_ns, side="right") - 1
    none, stale = _SELECT_CODES[kind]
    reasons: dict[int, Reason] = {}
    for i in np.flatnonzero(idx < 0).tolist():
        reasons[i] = Reason(none)
    has = idx >= 0
    age = np.full(joint_ns.size, -np.inf)
    age[has] = seconds(joint_ns[has] - sample_ns[idx[has]])
    for i in np.flatnonzero(age > timeout).tolist():
        reasons[i] = Reason(stale, "", float(age[i]), timeout)
    return idx, reasons


# --- the whole recording -------------------------------------------------------------------------
def run_batch(arrays: Any, params: RoverParams, config: PipelineConfig,
              model: RoverModel | None = None) -> BatchResult:
    """The cycles of `arrays` (bag_io.InputArrays) as the per-cycle pipeline gives them (see the
    module docstring); NotBatchable when they need the per-cycle pipeline."""
    start = time.perf_counter()
    c = config
    if "joint_states" not in arrays.arrays:
        raise NotBatchable("no joint states")
    if c.imu_required and "imu" not in arrays.arrays:
        raise NotBatchable("no imu")
    joint_ns = np.asarray(arrays.stamp_ns["joint_states"], dtype=np.int64)
    _increasing(joint_ns, "joint_states")
    n = joint_ns.size
    position, velocity = _joint_arrays(arrays, c)
    acc, gap, _ = joint_accelerations(joint_ns, velocity, JointFilterState(),
                                      time_constant=c.joint_accel_time_constant, max_gap=c.max_stamp_gap)
    # why each cycle is UNKNOWN, in the pipeline's order (joints, imu, terrain): only the cycles
    # that have a reason get a list (a recording has few)
    reasons: dict[int, list[Reason]] = {}

    def add(i: int, reason: Reason) -> None:
        reasons.setdefault(i, []).append(reason)

    for i in np.flatnonzero(np.isnan(acc[:, 0])).tolist():        # the first, and the first after a gap
        add(i, Reason(ReasonCode.JOINT_ACCELERATION_PENDING, "", float(gap[i])))
    imu = None
    if c.imu_required:
        imu = _imu(arrays, params, c)
        imu_idx, imu_reason = _select("imu", arrays.stamp_ns["imu"], joint_ns, c.imu_timeout)
        for i, r in sorted(imu_reason.items()):
            add(i, r)
    has_topic = "terrain" in arrays.arrays
    terrain = _terrain(arrays) if has_topic else {name: np.zeros((0, 4)) for name in TERRAIN_FIELDS}
    ter_ns = arrays.stamp_ns["terrain"] if has_topic else np.zeros(0, dtype=np.int64)
    ter_idx, ter_reason = _select("terrain", ter_ns, joint_ns, c.terrain_timeout)
    # as InputStage.select, per cycle: the choice depends only on whether the topic is fresh
    plane = c.support_plane_possible
    used = {fresh: choose(c.terrain_source, fresh, plane) for fresh in (True, False)}
    stale = sorted(ter_reason)
    if not used[False]:
        for i in stale:
            add(i, ter_reason[i])
    if not used[True]:                                       # (a valid configuration never has it)
        for i in sorted(set(range(n)) - set(stale)):
            add(i, Reason(ReasonCode.NONE))
    is_known = np.ones(n, dtype=bool)
    is_known[list(reasons)] = False
    known = np.flatnonzero(is_known)
    # the terrain stage: the topic's sample, or the support plane where the cycle uses it
    fresh_topic = np.ones(n, dtype=bool)
    fresh_topic[stale] = False
    source = np.where(fresh_topic, used[True], used[False]).astype(object)
    ii = imu_idx[known] if imu is not None else None
    ti = ter_idx[known]
    topic = {name: (terrain[name][ti] if terrain[name].shape[0] else np.zeros((known.size, 4), terrain[name].dtype))
             for name in TERRAIN_FIELDS}
    use_plane = source[known] == USED_SUPPORT_PLANE
    rows, plane_errors = cycle_terrain(params, use_plane, topic, position[known],
                                       imu.attitude[ii] if imu is not None and ii is not None else None)
    if plane_errors:                        # those cycles are UNKNOWN: no support plane under them
        for j in sorted(plane_errors):
            reasons[int(known[j])] = [Reason(ReasonCode.SUPPORT_PLANE_ERROR, detail=plane_errors[j])]
        keep = np.setdiff1d(np.arange(known.size), np.array(sorted(plane_errors), dtype=np.intp))
        known, ti = known[keep], ti[keep]
        ii = ii[keep] if ii is not None else None
        rows = {name: v[keep] for name, v in rows.items()}
    source_all = np.where(is_known, source, "").astype(object)
    source_all[[int(k) for k in np.setdiff1d(np.flatnonzero(is_known), known)]] = USED_SUPPORT_PLANE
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
    try:
        inp, out, lifted, peers = _model_stage(model, inp, c.contact_height_tolerance)
    except _MODEL_ERRORS:
        # the cycles the model refuses, each alone (its own message), are UNKNOWN; the rest again
        refused: dict[int, str] = {}
        for j in range(len(inp)):
            try:
                _model_stage(model, inp.sample(j), c.contact_height_tolerance)
            except _MODEL_ERRORS as exc:
                refused[j] = str(exc) or type(exc).__name__
        if not refused:
            raise NotBatchable("the model refused the batch but no cycle alone") from None
        for j, text in refused.items():
            reasons[int(known[j])] = [Reason(ReasonCode.MODEL_ERROR, detail=text)]
        keep = np.setdiff1d(np.arange(len(inp)), np.array(sorted(refused), dtype=np.intp))
        known = known[keep]
        kept: dict[str, Any] = {f.name: (None if getattr(inp, f.name) is None else getattr(inp, f.name)[keep])
                                for f in fields(inp)}
        inp = ModelInput(**kept)
        inp, out, lifted, peers = _model_stage(model, inp, c.contact_height_tolerance)
    restart = np.ones(known.size, dtype=bool)        # the policy restarts after an UNKNOWN cycle
    restart[1:] = np.diff(known) != 1
    policy, _ = decide(joint_ns[known], out, peers, restart, PolicyState(), c)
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

    envelopes = ([cycle_envelope(model, inp.sample(j), c.levels.alarm, out.sample(j)) for j in range(len(known))]
                 if c.acceleration_envelope else [])
    return BatchResult(lifted=lifted, stamp_ns=joint_ns, level=level, reasons=Lazy(n, reason_items), known=known,
                       output=out, model_input=inp, criteria=peers, time_to_tip=ttt,
                       elapsed=time.perf_counter() - start, envelopes=envelopes, terrain_source=source_all)


_MODEL_ERRORS = (ValueError, ArithmeticError, np.linalg.LinAlgError)


def _model_stage(model: RoverModel, inp: ModelInput, tolerance: float
                 ) -> tuple[ModelInput, ModelOutput, list[tuple[str, ...]], crit.CriteriaOutput]:
    """The model stage and the peer criteria of k cycles (raises what the model raises)."""
    with np.errstate(all="ignore"):
        inp, out, lifted = evaluate_with_contact_from_geometry(model, inp, tolerance)
        peers = crit.criteria(out, crit.support_from_hint(inp.contact_hint))
    return inp, out, lifted, peers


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
                  model: RoverModel | None = None) -> BatchResult:
    """The cycles of a recording that jumps back in time (time_jump.py; `timelines`: kind ->
    (n,) the timeline of each row, bag_io.InputArrays.timelines): run_batch over each timeline
    from a fresh state, as the pipeline restarts on a jump, the results one after the other."""
    model = model if model is not None else RoverModel(params, config.convention, backend=config.model_backend)
    count = 1 + max(int(t.max()) for t in timelines.values() if t.size)
    parts = []
    for line in range(count):
        rows = {kind: np.flatnonzero(timelines[kind] == line) for kind in arrays.arrays}
        if rows.get("joint_states") is None or rows["joint_states"].size == 0:
            continue                                         # no cycle on this timeline
        sub = _Rows({kind: a.take(rows[kind]) for kind, a in arrays.arrays.items()},
                    {kind: np.asarray(arrays.stamp_ns[kind])[rows[kind]] for kind in arrays.arrays})
        parts.append(run_batch(sub, params, config, model))
    if not parts:
        raise NotBatchable("no joint states")
    return concatenate(parts)


@dataclass
class _Rows:
    """The rows of one timeline, as run_batch reads bag_io.InputArrays (arrays, stamp_ns)."""

    arrays: dict[str, Any]
    stamp_ns: dict[str, np.ndarray]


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
        envelopes=[e for p in parts for e in p.envelopes], terrain_source=np.concatenate(sources))
