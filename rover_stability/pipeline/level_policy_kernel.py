"""The level policy compiled (numba): `decide_rows`, level_policy.decide's one computation over k
known cycles with the policy's state carried in three small arrays.

Per cycle, in order (level_policy's module docstring states the rules):

1. the driving value: the minimum over the edges of the criterion's values (k, E) divided by
   ``divisor`` (the weight for force_angle, else 1), NaN (no support polygon) unless every edge
   is finite; the thesis criterion passes its minimum (k, 1) and the model's edge;
2. the time to tip (criteria/time_to_tip_kernel.py: `push`, `predict`), fed with the cycles whose
   stamp is after the last one fed since the last restart (a repeated stamp repeats the last
   prediction, or gives 0, "now", when its value is <= 0: a supervisor never reads a time left
   beside a crossed margin); a cycle without support predicts 0 and restarts it after itself;
3. the early warning (the prediction below time_to_tip_warn feeds the monitor the warn threshold)
   and the support flag (physical convention: tipping or fewer than three carrying wheels);
4. the level monitor: model/margins.LevelMonitor's thresholds, hysteresis and minimum duration
   (its plain code is the test oracle of this one), ALARM without support.

State (the ``zi`` of scipy.signal.lfilter, advanced in place): ``ints`` (6,) int64 at LEVEL,
PENDING (-1 none), HAS_LAST, LAST_NS, HEAD, COUNT; ``reals`` (2,) float64 at PENDING_SINCE (s),
TIME_TO_TIP (s); ``window`` (2, C) the time-to-tip window (time_to_tip_kernel), room for k more
samples. Outputs (preallocated): ``ints_out`` (2, k) int64: the level and the driving edge (-1
none); ``flags_out`` (2, k) bool: early, support; ``reals_out`` (2, k) float64: the time to tip
(s) and the driving value.

The parameters as one float64 array (`params_array`, positions P_*).
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np

from rover_stability.criteria import time_to_tip_kernel as ttk
from rover_stability.model.kernel import _JIT

#: Positions in the state's ints and reals.
LEVEL, PENDING, HAS_LAST, LAST_NS, HEAD, COUNT = range(6)
PENDING_SINCE, TIME_TO_TIP = range(2)
N_INTS, N_REALS = 6, 2
#: Positions in the parameter array: the thresholds (margins.LevelConfig), the early warning,
#: the flags (0/1), then the time-to-tip configuration (time_to_tip_kernel.config_array).
(P_WARN, P_ALARM, P_HYSTERESIS, P_MIN_DURATION, P_REACHED_TOLERANCE, P_TTT_WARN, P_EARLY, P_THESIS,
 P_PHYSICAL, P_DIVISOR, P_WEIGHT) = range(11)
P_TTT = 11
N_PARAMS = P_TTT + ttk.N_CONFIG
#: The level values (margins.Level; tested equal).
_OK, _WARN, _ALARM, _UNKNOWN = 0, 1, 2, 3


def params_array(*, warn: float, alarm: float, hysteresis: float, min_duration: float, reached_tolerance: float,
                 time_to_tip_warn: float, thesis_criterion: bool, physical: bool, divisor: float, weight: float,
                 time_to_tip: np.ndarray) -> np.ndarray:
    """The policy's parameters as `decide_rows` takes them: (N_PARAMS,) float64. early: the
    time to tip warns (time_to_tip_warn > 0 and a WARN band); thesis_criterion: the thesis
    margin drives (reached: margin_min <= reached_tolerance * weight); physical: the physical
    convention (the support flag); time_to_tip: time_to_tip_kernel.config_array."""
    early = time_to_tip_warn > 0 and warn > alarm
    head = [warn, alarm, hysteresis, min_duration, reached_tolerance, time_to_tip_warn, float(early),
            float(thesis_criterion), float(physical), divisor, weight]
    return np.concatenate([np.array(head, dtype=np.float64), np.asarray(time_to_tip, dtype=np.float64)])


def initial_state(capacity: int = ttk.CAPACITY) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ints, reals, window) after a restart: level UNKNOWN, nothing pending, no stamp fed, the
    time to tip +inf, an empty window."""
    ints = np.zeros(N_INTS, np.int64)
    ints[LEVEL] = _UNKNOWN
    ints[PENDING] = -1
    reals = np.array([0.0, math.inf])
    return ints, reals, np.empty((2, capacity))


@nb.njit(**_JIT)
def _raw_levels(m: float, reached: bool, warn: float, alarm: float, h: float) -> tuple[int, int]:
    """(level by thresholds, level the current one may fall to under hysteresis):
    margins.LevelMonitor._raw."""
    if reached or m <= alarm:
        raw = _ALARM
    elif m <= warn:
        raw = _WARN
    else:
        raw = _OK
    if reached or m <= alarm + h:
        hyst = _ALARM
    elif m <= warn + h:
        hyst = _WARN
    else:
        hyst = _OK
    return raw, hyst


@nb.njit(**_JIT)
def decide_rows(t_ns: np.ndarray, values: np.ndarray, model_edge: np.ndarray, margin_min: np.ndarray,
                tipping: np.ndarray, support_count: np.ndarray, restart: np.ndarray, params: np.ndarray,
                ints: np.ndarray, reals: np.ndarray, window: np.ndarray, ints_out: np.ndarray,
                flags_out: np.ndarray, reals_out: np.ndarray) -> None:
    """The policy over k cycles (module docstring): t_ns (k,) int64 joint-state stamps
    (non-decreasing within a restart); values (k, E) the criterion per edge (the thesis: (k, 1)
    margin_min_per_weight); model_edge (k,) the model's minimum edge (the thesis criterion's);
    margin_min (k,) N*m, tipping (k,) bool, support_count (k,) the model's; restart (k,) bool:
    the policy restarts before that cycle. The state advances in place; outputs are written."""
    warn = params[P_WARN]
    alarm = params[P_ALARM]
    h = params[P_HYSTERESIS]
    min_duration = params[P_MIN_DURATION]
    tol = params[P_REACHED_TOLERANCE]
    ttt_warn = params[P_TTT_WARN]
    early_on = params[P_EARLY] != 0.0
    thesis = params[P_THESIS] != 0.0
    physical = params[P_PHYSICAL] != 0.0
    divisor = params[P_DIVISOR]
    reached_moment = tol * params[P_WEIGHT]
    cfg = params[P_TTT:]
    span = cfg[ttk.CFG_WINDOW]
    level = ints[LEVEL]
    pending = ints[PENDING]
    has_last = ints[HAS_LAST] != 0
    last_ns = ints[LAST_NS]
    head = ints[HEAD]
    count = ints[COUNT]
    since = reals[PENDING_SINCE]
    prev = reals[TIME_TO_TIP]
    n_edges = values.shape[1]
    for j in range(t_ns.shape[0]):
        tj = np.float64(t_ns[j]) * 1e-9                      # stamps.seconds
        # 1. the driving value and its edge
        if thesis:
            value = values[j, 0]
            edge = int(model_edge[j])
        else:
            value = math.nan
            edge = -1
            finite = True
            for e in range(n_edges):
                x = values[j, e] / divisor
                if not math.isfinite(x):
                    finite = False
                    break
                if edge < 0 or x < value:
                    value = x
                    edge = e
            if not finite:
                value = math.nan
                edge = -1
        no_support = math.isnan(value)
        if restart[j]:
            has_last = False
            count = 0
            level = _UNKNOWN
            pending = -1
            since = 0.0
        # 2. the time to tip
        if no_support:
            prev = 0.0
            has_last = False
            count = 0
        elif not has_last or t_ns[j] > last_ns:
            has_last = True
            last_ns = t_ns[j]
            head, count = ttk.push(window, head, count, tj, value, span)
            prev = ttk.predict(window, head, count, value, cfg)
        # a repeated stamp repeats the last prediction, but 0 ("now") where its value has crossed
        ttt = 0.0 if value <= 0.0 else prev
        # 3. the early warning and the support
        early = early_on and ttt < ttt_warn
        support = physical and (tipping[j] or support_count[j] < 3)
        # 4. the level monitor
        if no_support:
            level = _ALARM
            pending = -1
        else:
            if thesis:
                reached = margin_min[j] <= reached_moment
            else:
                reached = value <= tol
            m = min(value, warn) if early else value
            raw, hyst = _raw_levels(m, reached or support, warn, alarm, h)
            if level == _UNKNOWN or raw >= level:
                level = raw
                pending = -1
            else:
                target = max(raw, hyst) if hyst < level else level
                if target >= level:
                    pending = -1
                else:
                    if pending != target:
                        pending = target
                        since = tj
                    if tj - since >= min_duration:
                        level = target
                        pending = -1
        ints_out[0, j] = level
        ints_out[1, j] = edge
        flags_out[0, j] = early
        flags_out[1, j] = support
        reals_out[0, j] = ttt
        reals_out[1, j] = value
    ints[LEVEL] = level
    ints[PENDING] = pending
    ints[HAS_LAST] = 1 if has_last else 0
    ints[LAST_NS] = last_ns
    ints[HEAD] = head
    ints[COUNT] = count
    reals[PENDING_SINCE] = since
    reals[TIME_TO_TIP] = prev
