"""The stability pipeline over a whole recording at once (offline evaluation; pure numpy).

:func:`run_batch` gives, for decoded input arrays (bag_io.InputArrays), the cycles that
:meth:`StabilityPipeline.run_messages` gives for the same messages, cycle by cycle to 1e-9
(test_batch_evaluate checks every output field on every thesis bag in both conventions):

1. **inputs**: stamps as int ns (durations and ages as stamps.seconds, vectorised); the joint
   states' names mapped once to frames.JOINTS; every IMU sample turned into the heading frame
   at once (estimation.imu_in_heading_frame_numpy on stacked arrays: the model's heading
   removal, model.attitude.remove_heading);
2. **causal estimators, vectorised, the same filters and lags**: the joint velocities' backward
   difference over consecutive stamps and the first-order low-pass (estimation.
   JointAccelerationEstimator: restarted after a gap above max_stamp_gap; its recursion is a
   loop over samples on 12-vectors, the rest array operations); the IMU's angular acceleration
   by backward difference of its world angular velocity (AngularAccelerationEstimator);
3. **selection**: per joint state the latest IMU and terrain sample at or before it (a
   searchsorted on the ns stamps, the order run_messages feeds them), UNKNOWN with the
   pipeline's reasons when missing or older than the timeouts;
4. **the model in one batch call** (RoverModel.evaluate: the compiled kernel, parallel from
   fastpath.PARALLEL_MIN_SAMPLES samples) and the peer criteria in one vectorised call;
5. **sequentially**: the level monitor (stability.LevelMonitor, one update per cycle, restarted
   on UNKNOWN) and the time to tip: TimeToTip's sliding-window least-squares fit, solved for all
   cycles at once from the window sums (the normal equations of the same fit; its rounding
   differs from lstsq's by ~1e-15 relative), restarted where TimeToTip restarts.

Inputs the batch path does not reproduce message by message (a message the pipeline would
refuse: non-finite or non-unit values, stamps that do not increase, joint-name lists that change,
an IMU without orientation; a model error) make :func:`run_batch` raise :class:`NotBatchable`;
the caller then runs the per-cycle pipeline, which handles them, so results never depend on the
path.
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any, overload

import numpy as np

from rover_stability.criteria import peer_criteria as crit
from rover_stability.criteria.acceleration_envelope import EnvelopeArrays, envelope
from rover_stability.model import frames as fr
from rover_stability.model.attitude import HINT_NO_CONTACT, rotate_about_vertical
from rover_stability.model.margins import ALARM, OK, UNKNOWN, WARN, LevelMonitor
from rover_stability.model.rest_pose import contact_clearance, lifted_wheels
from rover_stability.model.rover_model import ModelInput, ModelOutput, RoverModel
from rover_stability.model.rover_parameters import RoverParams
from rover_stability.pipeline.config import (
    CRITERION_UNITS,
    AccelerationSource,
    AttitudeSource,
    Criterion,
    PipelineConfig,
    TerrainSource,
)
from rover_stability.pipeline.cycle_result import CycleResult
from rover_stability.pipeline.estimation import imu_in_heading_frame_numpy
from rover_stability.pipeline.input_stage import _joint_index
from rover_stability.pipeline.level_policy import NO_SUPPORT_REASON
from rover_stability.pipeline.terrain_source import USED_SUPPORT_PLANE, USED_TOPIC, choose


class NotBatchable(ValueError):
    """The inputs need the per-cycle pipeline (the message says why)."""


@dataclass
class BatchResult:
    """The cycles of a recording as arrays. n joint states, k of them known (not UNKNOWN).

    stamp_ns: (n,) int64 joint-state stamps; level: (n,) uint8 codes; reason: n strings (made
    on first access: LazyTexts);
    known: (k,) indices of the known
    cycles; output: ModelOutput of the k known cycles; model_input: their ModelInput;
    criteria: CriteriaOutput of the k; time_to_tip: (n,) s (NaN when UNKNOWN); elapsed: s."""

    stamp_ns: np.ndarray
    level: np.ndarray
    reason: Sequence[str]
    known: np.ndarray
    output: ModelOutput
    model_input: ModelInput
    criteria: crit.CriteriaOutput
    time_to_tip: np.ndarray
    elapsed: float
    lifted: list[tuple[str, ...]] = field(default_factory=list)
    #: the acceleration envelopes of the known cycles (config.computes_envelope), else None
    envelopes: EnvelopeArrays | None = None

    def __len__(self) -> int:
        return int(self.stamp_ns.shape[0])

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
                                          reason=self.reason[i], output=None, model_input=None,
                                          compute_time=per))
                continue
            s = slice(j, j + 1)
            out = ModelOutput(**{k: (v if k in ("weight", "convention") else v[s]) for k, v in out_fields})
            in_kw: dict[str, Any] = {k: (None if v is None else v[s]) for k, v in in_fields}
            inp = ModelInput(**in_kw)
            peers = crit.CriteriaOutput(**{k: v[s] for k, v in cr_fields})
            result.append(CycleResult(stamp_ns=stamps[i], level=int(self.level[i]),
                                      reason=self.reason[i], output=out, model_input=inp, compute_time=per,
                                      criteria=peers, time_to_tip=float(self.time_to_tip[i]),
                                      lifted_wheels=self.lifted[j] if self.lifted else (),
                                      terrain_source=USED_TOPIC,
                                      envelope=None if self.envelopes is None else self.envelopes.cycle(j)))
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
    if duplicate or missing or idx is None:
        raise NotBatchable(duplicate or missing)
    k = len(first)
    pos, vel = js.columns["position"], js.columns["velocity"]
    if not (np.all(js.counts["position"] == k) and np.all(js.counts["velocity"] == k)):
        raise NotBatchable("joint-state positions/velocities do not match the names")
    p, v = np.asarray(pos, float)[:, idx], np.asarray(vel, float)[:, idx]
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(v))):
        raise NotBatchable("a joint state is not finite")
    return p, v


def joint_accelerations(stamps_ns: np.ndarray, velocity: np.ndarray, time_constant: float, max_gap: float
                        ) -> tuple[np.ndarray, list[str]]:
    """JointAccelerationEstimator over a whole stream (int ns stamps, increasing): (n, 12)
    accelerations (NaN rows where it gives none) and per sample the note ("" or why none).
    The differences are array operations; the low-pass recursion loops over the samples with
    the estimator's expression, a + dt / (tau + dt) * (raw - a), on 12-vectors."""
    n = stamps_ns.shape[0]
    acc = np.full(velocity.shape, np.nan)
    notes = [""] * n
    if n == 0:
        return acc, notes
    dt = seconds(np.diff(stamps_ns))
    raw = (velocity[1:] - velocity[:-1]) / dt[:, None]
    tau = float(time_constant)
    notes[0] = "first joint state"
    a: np.ndarray | None = None
    for k, d in enumerate(dt.tolist(), start=1):
        if d > max_gap:
            notes[k] = f"estimator reset after a gap of {d:.3f} s"
            a = None
            continue
        r = raw[k - 1]
        a = r if tau <= 0.0 or a is None else a + (d / (tau + d)) * (r - a)
        acc[k] = a
    return acc, notes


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
    norm = np.linalg.norm(q, axis=-1)
    if np.any(norm < 1e-12) or np.any(np.abs(norm - 1.0) > config.quaternion_tolerance):
        raise NotBatchable("an imu quaternion is not unit")
    frame = imu_in_heading_frame_numpy(q, w, f, params.gravity, config.quaternion_tolerance)
    w_world = frame.angular_velocity_world
    alpha = np.zeros_like(w_world)
    if ns.size > 1:                                          # AngularAccelerationEstimator
        dt = seconds(np.diff(ns))
        d = rotate_about_vertical((w_world[1:] - w_world[:-1]) / dt[:, None], frame.heading[1:])
        ok = ~(dt > config.max_stamp_gap)
        alpha[1:][ok] = d[ok]
    return _Imu(ns, frame.attitude, frame.angular_velocity, frame.linear_acceleration, alpha)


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


def _select(kind: str, sample_ns: np.ndarray, joint_ns: np.ndarray, timeout: float) -> tuple[np.ndarray, list[str]]:
    """Index of the latest sample at or before each joint state ((n,), -1 none) and the
    pipeline's reason where there is no fresh one ("" otherwise)."""
    sample_ns = np.asarray(sample_ns, dtype=np.int64)
    idx = np.searchsorted(sample_ns, joint_ns, side="right") - 1
    reasons = [""] * joint_ns.size
    for i in np.flatnonzero(idx < 0).tolist():
        reasons[i] = f"no {kind} received"
    has = idx >= 0
    age = np.full(joint_ns.size, -np.inf)
    age[has] = seconds(joint_ns[has] - sample_ns[idx[has]])
    for i in np.flatnonzero(age > timeout).tolist():
        reasons[i] = f"{kind} older than {timeout:g} s (age {age[i]:.3f} s)"
    return idx, reasons


# --- time to tip ---------------------------------------------------------------------------------
def time_to_tip(t: np.ndarray, value: np.ndarray, segment: np.ndarray, config: crit.TimeToTipConfig) -> np.ndarray:
    """TimeToTip.update over known cycles in order: t (k,) s increasing, value (k,) the driving
    value, segment (k,) int: a new segment where TimeToTip restarts (its history is empty)."""
    k = t.shape[0]
    out = np.full(k, math.inf)
    if k == 0:
        return out
    # window start: the first sample of the segment with t >= t_i - window (drop_before)
    new = np.flatnonzero(np.diff(segment) != 0) + 1
    starts = np.concatenate([[0], new])
    seg_of = np.repeat(np.arange(starts.size), np.diff(np.append(starts, k)))
    seg_start = starts[seg_of]
    lo = np.searchsorted(t, t - config.window, side="left")
    lo = np.maximum(lo, seg_start)
    count = np.arange(k) - lo + 1
    reached = value <= 0.0
    out[reached] = 0.0
    fit = ~reached & (count >= config.min_samples) & (count >= 2)
    rows = np.flatnonzero(fit)
    if rows.size == 0:
        return out
    width = int(count[rows].max())
    chunk = max(1, 500_000 // max(width, 1))                 # rows per pass: ~20 MB of window sums
    offs = np.arange(width)[None, :]
    for a in range(0, rows.size, chunk):
        r = rows[a:a + chunk]
        j = np.minimum(lo[r][:, None] + offs, r[:, None])    # the window, oldest first
        s = (t[j] - t[r][:, None]) / config.window
        out[r] = crit.fit_time_to_tip(s, value[j], count[r], config)
    return out


# --- the whole recording -------------------------------------------------------------------------
def run_batch(arrays: Any, params: RoverParams, config: PipelineConfig,
              model: RoverModel | None = None) -> BatchResult:
    """The cycles of `arrays` (bag_io.InputArrays) as the per-cycle pipeline gives them (see the
    module docstring); NotBatchable when they need the per-cycle pipeline."""
    start = time.perf_counter()
    c = config
    if "joint_states" not in arrays.arrays or "terrain" not in arrays.arrays:
        raise NotBatchable("no joint states or terrain")
    if not c.imu_mounting.is_identity:
        raise NotBatchable("a mounted IMU (imu_mounting_*): the per-cycle pipeline brings it to the platform")
    if c.imu_required and "imu" not in arrays.arrays:
        raise NotBatchable("no imu")
    joint_ns = np.asarray(arrays.stamp_ns["joint_states"], dtype=np.int64)
    _increasing(joint_ns, "joint_states")
    n = joint_ns.size
    position, velocity = _joint_arrays(arrays, c)
    acc, notes = joint_accelerations(joint_ns, velocity, c.joint_accel_time_constant, c.max_stamp_gap)
    # why each cycle is UNKNOWN, in the pipeline's order (joints, imu, terrain): only the cycles
    # that have a reason get a list (a recording has few)
    reasons: dict[int, list[str]] = {}

    def add(i: int, text: str) -> None:
        reasons.setdefault(i, []).append(text)

    for i, note in enumerate(notes):
        if note:
            add(i, f"estimating joint accelerations ({note})")
    imu = None
    if c.imu_required:
        imu = _imu(arrays, params, c)
        imu_idx, imu_reason = _select("imu", arrays.stamp_ns["imu"], joint_ns, c.imu_timeout)
        for i, r in enumerate(imu_reason):
            if r:
                add(i, r)
    terrain = _terrain(arrays)
    ter_idx, ter_reason = _select("terrain", arrays.stamp_ns["terrain"], joint_ns, c.terrain_timeout)
    # as InputStage.select, per cycle: the choice depends only on whether the topic is fresh
    plane = c.support_plane_possible
    used = {fresh: choose(c.terrain_source, fresh, plane) for fresh in (True, False)}
    stale = [i for i, r in enumerate(ter_reason) if r]
    present = ({False} if stale else set()) | ({True} if len(stale) < n else set())
    for fresh in present:
        if used[fresh] == USED_SUPPORT_PLANE:
            raise NotBatchable("a cycle would use the support plane (terrain_source): the per-cycle pipeline")
    if c.terrain_source == TerrainSource.GRID_MAP:
        raise NotBatchable("terrain_source grid_map: the per-cycle pipeline samples the map")
    if not used[False]:
        for i in stale:
            add(i, ter_reason[i])
    if not used[True]:                                       # (a valid configuration never has it)
        for i in sorted(set(range(n)) - set(stale)):
            add(i, "")
    is_known = np.ones(n, dtype=bool)
    is_known[list(reasons)] = False
    known = np.flatnonzero(is_known)
    ti = ter_idx[known]
    rows = {name: terrain[name][ti] for name in terrain}
    kw: dict[str, Any] = {}
    if imu is not None:
        ii = imu_idx[known]
        kw["attitude"] = imu.attitude[ii] if c.attitude_source == AttitudeSource.IMU else None
        kw["angular_velocity"] = imu.angular_velocity[ii]
        kw["angular_acceleration"] = imu.angular_acceleration[ii]
        from_imu = c.acceleration_source == AccelerationSource.IMU
        kw["linear_acceleration"] = imu.linear_acceleration[ii] if from_imu else None
    inp = ModelInput(joint_position=position[known], joint_velocity=velocity[known],
                     joint_acceleration=acc[known], **rows, **kw)
    model = model if model is not None else RoverModel(params, c.convention, backend=c.model_backend)
    try:
        with np.errstate(all="ignore"):
            inp, out, lifted = _evaluate_with_contact_from_geometry(model, inp,
                                                                    c.contact_height_tolerance)
            peers = crit.criteria(out, crit.support_from_hint(inp.contact_hint))
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
        raise NotBatchable(f"the model refused a sample ({exc})") from None
    level, known_reasons, ttt = _levels(seconds(joint_ns), known, n, out, peers, c)

    def reason_texts() -> list[str]:
        texts = [""] * n
        for i, r in reasons.items():
            texts[i] = "; ".join(r)
        for j, text in zip(known.tolist(), known_reasons()):
            texts[j] = text
        return texts

    envelopes = envelope(model, inp, out, c.levels.alarm) if c.computes_envelope else None
    return BatchResult(lifted=lifted, stamp_ns=joint_ns, level=level, reason=LazyTexts(n, reason_texts), known=known,
                       output=out, model_input=inp, criteria=peers, time_to_tip=ttt,
                       elapsed=time.perf_counter() - start, envelopes=envelopes)


def _evaluate_with_contact_from_geometry(model: RoverModel, inp: ModelInput, tolerance: float
                                        ) -> tuple[ModelInput, ModelOutput, list[tuple[str, ...]]]:
    """StabilityPipeline._step_with_contact_from_geometry for all samples: one batch, then the
    samples with a wheel above `tolerance` again with those wheels NO_CONTACT (one batch)."""
    out = model.evaluate(inp)
    clearance = contact_clearance(out.contact_points[..., 2], inp.ground_height)
    lifted = np.asarray(lifted_wheels(clearance, tolerance), bool)
    rows = np.flatnonzero(lifted.any(axis=1))
    names: list[tuple[str, ...]] = [()] * len(inp)
    if rows.size == 0:
        return inp, out, names
    hint = inp.contact_hint.copy()
    hint[lifted] = HINT_NO_CONTACT
    inp = replace(inp, contact_hint=hint)
    sub_kw: dict[str, Any] = {f.name: (None if getattr(inp, f.name) is None else getattr(inp, f.name)[rows])
                              for f in fields(inp)}
    sub = ModelInput(**sub_kw)
    again = model.evaluate(sub)
    for f in fields(out):
        if f.name in ("weight", "convention"):
            continue
        getattr(out, f.name)[rows] = getattr(again, f.name)
    for j in rows.tolist():
        names[j] = tuple(w.upper() for w, off in zip(fr.WHEELS, lifted[j]) if off)
    return inp, out, names


def driving_values(out: ModelOutput, peers: crit.CriteriaOutput, config: PipelineConfig
                   ) -> tuple[np.ndarray, np.ndarray]:
    """LevelPolicy.driving_value for every sample: (value (k,), edge (k,); NaN, -1
    without a support polygon)."""
    name = config.criterion
    if name == Criterion.THESIS:
        return np.asarray(out.margin_min_per_weight, float), np.asarray(out.min_edge).astype(np.intp)
    values = {Criterion.DYNAMIC_MARGIN: peers.dynamic_margin, Criterion.STATIC_MARGIN: peers.static_margin,
              Criterion.ENERGY_MARGIN: peers.energy_margin,
              Criterion.FORCE_ANGLE: peers.force_angle / float(out.weight)}[name]
    ok = np.all(np.isfinite(values), axis=1)
    edge = np.where(ok, np.argmin(np.where(ok[:, None], values, 0.0), axis=1), -1)
    value = np.where(ok, np.take_along_axis(values, np.maximum(edge, 0)[:, None], axis=1)[:, 0], np.nan)
    return value, edge


def _edge_name(out: ModelOutput, j: int, edge: int, criterion: str) -> str:
    """level_policy._edge_name of sample j."""
    if criterion != Criterion.THESIS or out.convention == "thesis":
        return f"{fr.EDGES[edge]} edge"
    name = out.margin_min_edge_name(j)
    return f"{fr.EDGES[edge]} edge ({name})" if edge < len(fr.EDGES) else f"{name or 'no'} edge"


def _levels(t: np.ndarray, known: np.ndarray, n: int, out: ModelOutput, peers: crit.CriteriaOutput,
            c: PipelineConfig) -> tuple[np.ndarray, Callable[[], list[str]], np.ndarray]:
    """LevelPolicy.decide over the known cycles, with the monitors restarted on every
    UNKNOWN cycle: (levels (n,), a function giving the reasons of the known cycles, time to tip
    (n,)). The levels are computed here; the reasons' text (LevelPolicy's words, needed by the
    outputs bag and the cycles, not by the CSV) when the function is called."""
    level = np.full(n, UNKNOWN, dtype=np.uint8)
    ttt_all = np.full(n, np.nan)
    k = known.size
    if k == 0:
        return level, lambda: [], ttt_all
    value, edge = driving_values(out, peers, c)
    tk = t[known]
    no_support = np.isnan(value)
    # TimeToTip restarts after an UNKNOWN cycle (restart_monitors) and on no support (reset)
    gap = np.ones(k, dtype=bool)
    gap[1:] = np.diff(known) != 1
    restart = gap | np.concatenate([[False], no_support[:-1]])
    segment = np.cumsum(restart)
    ttt = np.full(k, np.nan)
    fit = ~no_support
    ttt[fit] = time_to_tip(tk[fit], value[fit], segment[fit], c.time_to_tip_config())
    ttt[no_support] = 0.0
    if c.criterion == Criterion.THESIS:
        reached = np.asarray(out.reached(c.levels.reached_tolerance), bool)
    else:
        reached = value <= c.levels.reached_tolerance
    # ModelOutput.alarm_reason is not empty exactly where the rover is tipping or fewer than
    # three wheels may carry load, in the physical convention (margins.support_alarm_reason)
    if out.convention != "thesis":
        has_sr = np.asarray(out.tipping, bool) | (np.asarray(out.support_count) < 3)
    else:
        has_sr = np.zeros(k, dtype=bool)
    early = np.zeros(k, dtype=bool)
    if c.time_to_tip_warn > 0 and c.levels.warn > c.levels.alarm:
        early = np.asarray(crit.warn_early(ttt, c.time_to_tip_warn), bool)
    monitor = LevelMonitor(c.levels)
    warn = c.levels.warn
    lv = np.empty(k, dtype=np.uint8)
    driving = np.where(early, np.minimum(value, warn), value).tolist()
    tl, nl, gl, ul = tk.tolist(), no_support.tolist(), gap.tolist(), (reached | has_sr).tolist()
    update, reset = monitor.update, monitor.reset
    for j in range(k):
        if gl[j]:
            reset()
        if nl[j]:
            update(tl[j], -math.inf, True)
            lv[j] = ALARM
            continue
        lv[j] = update(tl[j], driving[j], ul[j])
    level[known] = lv
    ttt_all[known] = ttt

    def reasons() -> list[str]:
        thesis = c.criterion == Criterion.THESIS
        what = "margin" if thesis else (
            "force_angle / weight" if c.criterion == Criterion.FORCE_ANGLE else str(c.criterion))
        unit = CRITERION_UNITS[c.criterion]
        texts = [""] * k
        vl, el, xl, ttl, codes = value.tolist(), edge.tolist(), early.tolist(), ttt.tolist(), lv.tolist()
        for j in np.flatnonzero(no_support).tolist():
            texts[j] = NO_SUPPORT_REASON
        for j in np.flatnonzero((lv != OK) & ~no_support).tolist():
            v, code = vl[j], codes[j]
            text = f"minimum {what} {v:.4f} {unit} at the {_edge_name(out, j, el[j], c.criterion)}"
            if has_sr[j]:
                sr = out.alarm_reason(j)
                no_edge = thesis and not out.margin_min_edge_name(j)
                text = sr if no_edge else f"{sr}; {text}"
            if xl[j] and code == WARN and v > warn:
                text = f"time to tip {ttl[j]:.2f} s below {c.time_to_tip_warn:g} s; {text}"
            texts[j] = text
        return texts

    return level, reasons, ttt_all


class LazyTexts(Sequence[str]):
    """n strings made on first access by `make` (BatchResult.reason: the CSV needs none)."""

    def __init__(self, n: int, make: Callable[[], list[str]]) -> None:
        self._n = n
        self._make: Callable[[], list[str]] | None = make
        self._texts: list[str] | None = None

    def _all(self) -> list[str]:
        if self._texts is None:
            assert self._make is not None
            self._texts = self._make()
            self._make = None
        return self._texts

    def __len__(self) -> int:
        return self._n

    @overload
    def __getitem__(self, i: int) -> str: ...

    @overload
    def __getitem__(self, i: slice) -> list[str]: ...

    def __getitem__(self, i: int | slice) -> str | list[str]:
        return self._all()[i]

    def __iter__(self) -> Iterator[str]:
        return iter(self._all())

    def __eq__(self, other: object) -> bool:
        if isinstance(other, Sequence):
            return list(self) == list(other)
        return NotImplemented

    __hash__ = None  # type: ignore[assignment]   # (a list's equality)
