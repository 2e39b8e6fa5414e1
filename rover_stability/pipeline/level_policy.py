"""The criterion and level policy (no ROS): from the known cycles' model outputs and peer
criteria to their levels, reasons and times to tip — written once, compiled, over k cycles, with
its state passed in and returned (:func:`decide`; the ``zi`` pattern of scipy.signal.lfilter: the
same call decides one cycle of the node or every known cycle of a recording, and a recording
decided in one call equals it decided cycle by cycle, bit for bit).

The computation is level_policy_kernel.decide_rows (numba); this module picks its inputs, holds
its state (:class:`PolicyState`) and words its outcome (:class:`PolicyResult`, lazily). The
driving value is the configured criterion's minimum over the edges (config.Criterion,
:func:`driving_values`); it feeds the time to tip (criteria/time_to_tip_kernel.py: the sliding-
window least squares of criteria.TimeToTip) and the level monitor (margins.LevelMonitor's
thresholds, hysteresis and minimum duration). In the physical convention a tipping rover or a
support of fewer than three wheels is ALARM whatever the criterion (reasons.support_reason: that
reason comes first). A restart (an UNKNOWN cycle: the caller passes ``restart`` or starts again
from ``PolicyState()``) clears both. The plain per-cycle version, the tests' oracle:
pipeline/reference/level_policy.py.
"""
from __future__ import annotations

import math

import numpy as np

from rover_stability.criteria import peer_criteria as crit
from rover_stability.criteria import time_to_tip_kernel as ttk
from rover_stability.model import frames as fr
from rover_stability.model.kernel_runtime import kernel_array
from rover_stability.model.margins import ALARM, OK, WARN
from rover_stability.model.rover_model import ModelOutput
from rover_stability.model.support import pair_name
from rover_stability.pipeline import level_policy_kernel as lpk
from rover_stability.pipeline.config import Criterion, PipelineConfig
from rover_stability.pipeline.reasons import Reason, ReasonCode, support_reason


class PolicyState:
    """The level policy's state between calls; ``PolicyState()`` is the state after a restart.
    decide advances it in place (``copy()`` keeps an independent one).

    Held as level_policy_kernel's arrays: ints (6,) int64, reals (2,) float64, window (2, C) the
    time-to-tip window (level_policy_kernel's docstring). Read as: level, pending, pending_since
    (the level monitor's: the level, the lower level waiting for min_duration (-1 none) and since
    when, s); window_t, window_value (w,) the time-to-tip window (s and the driving value, oldest
    first); last_ns: the newest joint-state stamp fed to the time to tip (None after a restart;
    a cycle repeating it is not fed again); time_to_tip: its prediction (s)."""

    __slots__ = ("ints", "reals", "window")

    def __init__(self, ints: np.ndarray | None = None, reals: np.ndarray | None = None,
                 window: np.ndarray | None = None) -> None:
        if ints is None or reals is None or window is None:
            ints, reals, window = lpk.initial_state()
        self.ints, self.reals, self.window = ints, reals, window

    def copy(self, room: int = 0) -> PolicyState:
        """An independent copy with room for ``room`` more time-to-tip samples."""
        i = self.ints
        window = ttk.room(self.window, int(i[lpk.HEAD]), int(i[lpk.COUNT]), room)
        return PolicyState(i.copy(), self.reals.copy(), window.copy() if window is self.window else window)

    @property
    def level(self) -> int:
        return int(self.ints[lpk.LEVEL])

    @property
    def pending(self) -> int:
        return int(self.ints[lpk.PENDING])

    @property
    def pending_since(self) -> float:
        return float(self.reals[lpk.PENDING_SINCE])

    @property
    def last_ns(self) -> int | None:
        return int(self.ints[lpk.LAST_NS]) if self.ints[lpk.HAS_LAST] else None

    @property
    def time_to_tip(self) -> float:
        return float(self.reals[lpk.TIME_TO_TIP])

    @property
    def window_t(self) -> np.ndarray:
        head, count = int(self.ints[lpk.HEAD]), int(self.ints[lpk.COUNT])
        return self.window[0, head:head + count].copy()

    @property
    def window_value(self) -> np.ndarray:
        head, count = int(self.ints[lpk.HEAD]), int(self.ints[lpk.COUNT])
        return self.window[1, head:head + count].copy()


class PolicyResult:
    """The policy's outcome for k known cycles: level (k,) int64 (margins.Level values);
    time_to_tip (k,) s; value (k,) the driving value (NaN without a support polygon) and edge (k,)
    int64 its edge index (frames.EDGES for a side, -1 none); early (k,) bool: the time to tip
    warned; support (k,) bool: the support alone makes the cycle ALARM (reasons.support_reason).
    Views of the kernel's outputs ints (2, k), flags (2, k), reals (2, k). :meth:`reasons` words
    them."""

    __slots__ = ("ints", "flags", "reals", "output", "config")

    def __init__(self, ints: np.ndarray, flags: np.ndarray, reals: np.ndarray, output: ModelOutput,
                 config: PipelineConfig) -> None:
        self.ints, self.flags, self.reals, self.output, self.config = ints, flags, reals, output, config

    @property
    def level(self) -> np.ndarray:
        return self.ints[0]

    @property
    def edge(self) -> np.ndarray:
        return self.ints[1]

    @property
    def early(self) -> np.ndarray:
        return self.flags[0]

    @property
    def support(self) -> np.ndarray:
        return self.flags[1]

    @property
    def time_to_tip(self) -> np.ndarray:
        return self.reals[0]

    @property
    def value(self) -> np.ndarray:
        return self.reals[1]

    def __len__(self) -> int:
        return int(self.ints.shape[1])

    def reasons(self, j: int) -> tuple[Reason, ...]:
        """The reasons of known cycle j, most important first (() when OK)."""
        c, out = self.config, self.output
        v = float(self.reals[1, j])
        if math.isnan(v):
            return (Reason(ReasonCode.NO_SUPPORT_POLYGON),)
        level = int(self.ints[0, j])
        if level == OK:
            return ()
        thesis = c.criterion == Criterion.THESIS
        pair = pair_name(int(out.margin_min_edge[j]))
        edge = pair if thesis and out.convention != "thesis" else fr.EDGES[int(self.ints[1, j])]
        items = [Reason(ReasonCode.BELOW_ALARM if level == ALARM else ReasonCode.BELOW_WARN, edge, v,
                        c.levels.alarm if level == ALARM else c.levels.warn, str(c.criterion))]
        if self.flags[1, j]:
            sr = support_reason(int(out.support_count[j]), bool(out.tipping[j]), pair)
            assert sr is not None
            items = [sr] if thesis and not pair else [sr, *items]
        if self.flags[0, j] and level == WARN and v > c.levels.warn:
            items.insert(0, Reason(ReasonCode.TIME_TO_TIP, "", float(self.reals[0, j]), c.time_to_tip_warn))
        return tuple(items)


#: The criteria's per-edge fields (CriteriaOutput), by criterion.
_PEER_FIELDS = {Criterion.DYNAMIC_MARGIN: "dynamic_margin", Criterion.STATIC_MARGIN: "static_margin",
                Criterion.ENERGY_MARGIN: "energy_margin", Criterion.FORCE_ANGLE: "force_angle"}
#: The last configurations' parameter arrays (by identity; a few live configurations at a time).
_PARAMS: dict[int, tuple[PipelineConfig, bool, float, np.ndarray]] = {}


def _params(config: PipelineConfig, physical: bool, weight: float) -> np.ndarray:
    """level_policy_kernel.params_array of a configuration, the convention and the weight (cached
    by the configuration's identity: a PipelineConfig is frozen and its LevelConfig is not
    changed after validation)."""
    hit = _PARAMS.get(id(config))
    if hit is not None and hit[0] is config and hit[1] == physical and hit[2] == weight:
        return hit[3]
    c, lv = config, config.levels
    ttc = c.time_to_tip_config()
    params = lpk.params_array(
        warn=lv.warn, alarm=lv.alarm, hysteresis=lv.hysteresis, min_duration=lv.min_duration,
        reached_tolerance=lv.reached_tolerance, time_to_tip_warn=float(c.time_to_tip_warn),
        thesis_criterion=c.criterion == Criterion.THESIS, physical=physical,
        divisor=weight if c.criterion == Criterion.FORCE_ANGLE else 1.0, weight=weight,
        time_to_tip=ttk.config_array(ttc.window, ttc.horizon, ttc.order, ttc.min_samples))
    if len(_PARAMS) > 8:
        _PARAMS.clear()
    _PARAMS[id(config)] = (config, physical, weight, params)
    return params


_I64, _F64, _BOOL = np.dtype(np.int64), np.dtype(np.float64), np.dtype(np.bool_)


def params_of(config: PipelineConfig, physical: bool, weight: float) -> np.ndarray:
    """level_policy_kernel.params_array of a configuration (cached; what decide passes)."""
    return _params(config, physical, weight)


def driving_row(config: PipelineConfig) -> int:
    """The row of criteria_kernel.criteria_rows' values that holds the configured criterion per
    edge, or -1 for the thesis criterion (margin_min_per_weight; known_kernel.THESIS_CRITERION)."""
    if config.criterion == Criterion.THESIS:
        return -1
    return int(getattr(crit._compiled(), _PEER_FIELDS[config.criterion].upper()))


def room_for(state: PolicyState, k: int) -> PolicyState:
    """`state` with room in its time-to-tip window for k more samples (in place; as decide)."""
    ints, window = state.ints, state.window
    if ints[lpk.COUNT] + k > window.shape[1]:
        state.window = ttk.room(window, int(ints[lpk.HEAD]), int(ints[lpk.COUNT]), k)
    return state


def driving_values(out: ModelOutput, peers: crit.CriteriaOutput, config: PipelineConfig
                   ) -> tuple[np.ndarray, np.ndarray]:
    """The driving criterion's minimum over the edges of every sample and its edge: (value (k,)
    m, or rad for force_angle (beta / W); edge (k,) index, frames.EDGES for a peer criterion,
    ModelOutput.min_edge for the thesis); NaN and -1 for a peer criterion without a support
    polygon. (decide's first stage, from a restart.)"""
    k = len(out.margin_min)
    result, _ = decide(np.zeros(k, np.int64), out, peers, np.zeros(k, bool), PolicyState(), config)
    return result.value.copy(), result.edge.copy()


def decide(t_ns: np.ndarray, out: ModelOutput, peers: crit.CriteriaOutput, restart: np.ndarray,
           state: PolicyState, config: PipelineConfig) -> tuple[PolicyResult, PolicyState]:
    """Levels and times to tip of k known cycles in order: t_ns (k,) int64 their joint-state
    stamps (non-decreasing; a repeated stamp, the node's timer cycle, is not fed to the time to
    tip again: it repeats the last prediction, or gives 0 when its driving value is <= 0), out /
    peers their model outputs and peer criteria, restart (k,) bool: the policy
    restarts before that cycle (it follows an UNKNOWN one). Returns the result and the state
    after the last cycle: ``state`` itself, advanced in place (no copy per cycle; keep an earlier
    one with PolicyState.copy)."""
    t_ns = kernel_array(t_ns, _I64)
    k = t_ns.shape[0]
    criterion = config.criterion
    if criterion == Criterion.THESIS:
        values = out.margin_min_per_weight.reshape(-1, 1)
    else:
        values = kernel_array(getattr(peers, _PEER_FIELDS[criterion]), _F64)
    restart = kernel_array(restart, _BOOL)
    edge, margin_min, tipping, count = out.min_edge, out.margin_min, out.tipping, out.support_count
    if not (values.shape[0] == restart.shape[0] == edge.shape[0] == margin_min.shape[0] == tipping.shape[0]
            == count.shape[0] == k):          # (the kernel reads k rows of each, unchecked)
        raise ValueError(f"level policy: {k} stamps but {values.shape[0]} rows of the inputs")
    params = _params(config, out.convention != "thesis", out.weight)
    ints, window = state.ints, state.window
    if ints[lpk.COUNT] + k > window.shape[1]:
        state.window = window = ttk.room(window, int(ints[lpk.HEAD]), int(ints[lpk.COUNT]), k)
    ints_out, flags, reals = np.empty((2, k), np.int64), np.empty((2, k), np.bool_), np.empty((2, k))
    lpk.decide_rows(t_ns, values, edge, margin_min, tipping, count, restart, params, ints, state.reals, window,
                    ints_out, flags, reals)
    return PolicyResult(ints_out, flags, reals, out, config), state


def warm() -> None:
    """Compile (or load) the policy's kernels for their argument types (model/kernel_cache)."""
    ttk.warm()
    for thesis, e in ((True, 1), (False, 4)):
        state = PolicyState()
        cfg = ttk.config_array(2.0, 60.0, 1, 5)
        params = lpk.params_array(warn=0.05, alarm=0.02, hysteresis=0.005, min_duration=0.5, reached_tolerance=1e-9,
                                  time_to_tip_warn=0.0, thesis_criterion=thesis, physical=True, divisor=1.0,
                                  weight=1.0, time_to_tip=cfg)
        lpk.decide_rows(np.zeros(1, np.int64), np.ones((1, e)), np.zeros(1, np.uint8), np.ones(1), np.zeros(1, bool),
                        np.full(1, 4, np.uint8), np.zeros(1, bool), params, state.ints, state.reals, state.window,
                        np.empty((2, 1), np.int64), np.empty((2, 1), bool), np.empty((2, 1)))
