"""The criterion and level policy (pure numpy, no ROS): from the known cycles' model outputs and
peer criteria to their levels, reasons and times to tip — written once, over k cycles, with its
state passed in and returned (:func:`decide`; the ``zi`` pattern of scipy.signal.lfilter: the
same call decides one cycle of the node or every known cycle of a recording, and a recording
decided in one call equals it decided cycle by cycle, bit for bit).

The driving value is the configured criterion's minimum over the edges (config.Criterion,
:func:`driving_values`); it feeds the time-to-tip fit (:func:`time_to_tip`: criteria.TimeToTip's
sliding-window least squares, solved from the window sums) and the level monitor
(margins.LevelMonitor, with its thresholds, hysteresis and minimum duration). In the physical
convention a tipping rover or a support of fewer than three wheels is ALARM whatever the
criterion (reasons.support_reason: that reason comes first). A restart (an UNKNOWN cycle: the
caller passes ``restart`` or starts again from ``PolicyState()``) clears both.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rover_stability.criteria import peer_criteria as crit
from rover_stability.model import frames as fr
from rover_stability.model.margins import ALARM, OK, UNKNOWN, WARN, LevelMonitor
from rover_stability.model.rover_model import ModelOutput
from rover_stability.model.support import pair_name
from rover_stability.pipeline.config import Criterion, PipelineConfig
from rover_stability.pipeline.reasons import Reason, ReasonCode, support_reason

_EMPTY = np.zeros(0)
_EMPTY.flags.writeable = False


@dataclass(frozen=True)
class PolicyState:
    """The level policy's state between calls; ``PolicyState()`` is the state after a restart.

    level, pending, pending_since: the level monitor's (margins.LevelMonitor: the level, the lower
    level waiting for min_duration (-1 none) and since when, s); window_t, window_value: (w,) the
    time-to-tip window (known cycles since the last restart, s and the driving value); last_ns:
    the newest joint-state stamp fed to the time to tip (a cycle repeating it is not fed again),
    time_to_tip: its prediction (s)."""

    level: int = UNKNOWN
    pending: int = -1
    pending_since: float = 0.0
    window_t: np.ndarray = field(default_factory=lambda: _EMPTY)
    window_value: np.ndarray = field(default_factory=lambda: _EMPTY)
    last_ns: int | None = None
    time_to_tip: float = math.inf


@dataclass(frozen=True)
class PolicyResult:
    """The policy's outcome for k known cycles: level (k,) uint8; time_to_tip (k,) s; value (k,)
    the driving value (NaN without a support polygon) and edge (k,) its edge index (frames.EDGES
    for a side, -1 none); early (k,) bool: the time to tip warned; support (k,) bool: the support
    alone makes the cycle ALARM (reasons.support_reason). :meth:`reasons` words them."""

    level: np.ndarray
    time_to_tip: np.ndarray
    value: np.ndarray
    edge: np.ndarray
    early: np.ndarray
    support: np.ndarray
    output: ModelOutput
    config: PipelineConfig

    def __len__(self) -> int:
        return int(self.level.shape[0])

    def reasons(self, j: int) -> tuple[Reason, ...]:
        """The reasons of known cycle j, most important first (() when OK)."""
        c, out = self.config, self.output
        v = float(self.value[j])
        if math.isnan(v):
            return (Reason(ReasonCode.NO_SUPPORT_POLYGON),)
        level = int(self.level[j])
        if level == OK:
            return ()
        thesis = c.criterion == Criterion.THESIS
        pair = pair_name(int(out.margin_min_edge[j]))
        edge = pair if thesis and out.convention != "thesis" else fr.EDGES[int(self.edge[j])]
        items = [Reason(ReasonCode.BELOW_ALARM if level == ALARM else ReasonCode.BELOW_WARN, edge, v,
                        c.levels.alarm if level == ALARM else c.levels.warn, str(c.criterion))]
        if self.support[j]:
            sr = support_reason(int(out.support_count[j]), bool(out.tipping[j]), pair)
            assert sr is not None
            items = [sr] if thesis and not pair else [sr, *items]
        if self.early[j] and level == WARN and v > c.levels.warn:
            items.insert(0, Reason(ReasonCode.TIME_TO_TIP, "", float(self.time_to_tip[j]), c.time_to_tip_warn))
        return tuple(items)


def driving_values(out: ModelOutput, peers: crit.CriteriaOutput, config: PipelineConfig
                   ) -> tuple[np.ndarray, np.ndarray]:
    """The driving criterion's minimum over the edges of every sample and its edge: (value (k,)
    m, or rad for force_angle (beta / W); edge (k,) index, frames.EDGES for a peer criterion,
    ModelOutput.min_edge for the thesis); NaN and -1 for a peer criterion without a support
    polygon."""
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


def time_to_tip(t: np.ndarray, value: np.ndarray, segment: np.ndarray, config: crit.TimeToTipConfig,
                first: int = 0) -> np.ndarray:
    """criteria.TimeToTip.update over samples in order, for rows first.. (the rows before are the
    carried window): t (m,) s increasing, value (m,) the driving value, segment (m,) int: a new
    segment where TimeToTip restarts (its history is empty). Returns (m - first,) s."""
    m = t.shape[0]
    out = np.full(m - first, math.inf)
    if m == first:
        return out
    if m - first == 1:                  # one new cycle (the node's): the same window, found directly
        r = m - 1
        lo1 = max(int(np.searchsorted(t, t[r] - config.window, side="left")),
                  int(np.searchsorted(segment, segment[r], side="left")))
        count1 = r - lo1 + 1
        if value[r] <= 0.0:
            out[0] = 0.0
        elif count1 >= config.min_samples and count1 >= 2:
            # the scalar form of fit_time_to_tip's row (the same sums and closed form: the same bits)
            out[0] = crit._fit_one((t[lo1:r + 1] - t[r]) / config.window, value[lo1:r + 1], config)
        return out
    new = np.flatnonzero(np.diff(segment) != 0) + 1
    starts = np.concatenate([[0], new])
    seg_of = np.repeat(np.arange(starts.size), np.diff(np.append(starts, m)))
    seg_start = starts[seg_of][first:]
    rows_all = np.arange(first, m)
    lo = np.maximum(np.searchsorted(t, t[first:] - config.window, side="left"), seg_start)
    count = rows_all - lo + 1
    v = value[first:]
    reached = v <= 0.0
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
        ra = rows_all[r]
        j = np.minimum(lo[r][:, None] + offs, ra[:, None])   # the window, oldest first
        s = (t[j] - t[ra][:, None]) / config.window
        out[r] = crit.fit_time_to_tip(s, value[j], count[r], config)
    return out


def decide(t_ns: np.ndarray, out: ModelOutput, peers: crit.CriteriaOutput, restart: np.ndarray,
           state: PolicyState, config: PipelineConfig) -> tuple[PolicyResult, PolicyState]:
    """Levels and times to tip of k known cycles in order: t_ns (k,) int64 their joint-state
    stamps (non-decreasing; a repeated stamp, the node's timer cycle, is not fed to the time to
    tip again), out / peers their model outputs and peer criteria, restart (k,) bool: the policy
    restarts before that cycle (it follows an UNKNOWN one). Returns the result and the state
    after the last cycle."""
    c = config
    k = int(t_ns.shape[0])
    value, edge = driving_values(out, peers, c)
    t = np.asarray(t_ns, dtype=np.int64).astype(np.float64) * 1e-9          # stamps.seconds
    no_support = np.isnan(value)
    restart = np.asarray(restart, bool).copy()
    # a cycle without support restarts the time to tip after it
    ttt_restart = restart.copy()
    ttt_restart[1:] |= no_support[:-1]
    # fed to the time to tip: a stamp after the last one fed (since its restart)
    last = state.last_ns
    fed = np.empty(k, dtype=bool)
    tl = np.asarray(t_ns, dtype=np.int64).tolist()
    for j in range(k):
        if ttt_restart[j]:
            last = None
        fed[j] = (last is None or tl[j] > last) and not no_support[j]
        if fed[j]:
            last = tl[j]
        elif no_support[j]:
            last = None
    # the carried window, then this call's fed cycles; a segment per restart
    keep = state.window_t.shape[0]
    seg = np.cumsum(ttt_restart)[fed]
    tt = np.concatenate([state.window_t, t[fed]])
    vv = np.concatenate([state.window_value, value[fed]])
    segment = np.concatenate([np.zeros(keep, dtype=np.int64), seg])
    fit = time_to_tip(tt, vv, segment, c.time_to_tip_config(), first=keep)
    ttt = np.empty(k)
    prev = state.time_to_tip
    fi = 0
    fit_l = fit.tolist()
    for j in range(k):                       # repeated stamps repeat the last prediction
        if no_support[j]:
            prev = 0.0
        elif fed[j]:
            prev = fit_l[fi]
            fi += 1
        elif ttt_restart[j]:
            prev = math.inf
        ttt[j] = prev
    if c.criterion == Criterion.THESIS:
        reached = np.asarray(out.reached(c.levels.reached_tolerance), bool)
    else:
        reached = value <= c.levels.reached_tolerance
    # the support alone is ALARM: tipping or fewer than three wheels may carry load (physical)
    if out.convention != "thesis":
        support = np.asarray(out.tipping, bool) | (np.asarray(out.support_count) < 3)
    else:
        support = np.zeros(k, dtype=bool)
    early = np.zeros(k, dtype=bool)
    if c.time_to_tip_warn > 0 and c.levels.warn > c.levels.alarm:
        early = np.asarray(crit.warn_early(ttt, c.time_to_tip_warn), bool)
    monitor = object.__new__(LevelMonitor)          # (c.levels was validated with the config)
    monitor.config = c.levels
    monitor.level, monitor._pending, monitor._pending_since = (
        state.level, None if state.pending < 0 else state.pending, state.pending_since)
    level = np.empty(k, dtype=np.uint8)
    driving = np.where(early, np.minimum(value, c.levels.warn), value).tolist()
    ul, nl, rl = (reached | support).tolist(), no_support.tolist(), restart.tolist()
    update, reset = monitor.update, monitor.reset
    for j in range(k):
        if rl[j]:
            reset()
        if nl[j]:
            update(t[j], -math.inf, True)
            level[j] = ALARM
            continue
        level[j] = update(float(t[j]), driving[j], ul[j])
    # the window after the last cycle (what TimeToTip keeps: its segment, within the window)
    if k and (no_support[-1] or not fed.any() and ttt_restart.any()):
        wt, wv = _EMPTY, _EMPTY
    else:
        last_seg = segment[-1] if segment.size else 0
        start = int(np.searchsorted(segment, last_seg, side="left")) if segment.size else 0
        if tt.size:
            start = max(start, int(np.searchsorted(tt, tt[-1] - c.time_to_tip_config().window, side="left")))
        wt, wv = tt[start:], vv[start:]
    new_state = PolicyState(level=monitor.level, pending=-1 if monitor._pending is None else monitor._pending,
                            pending_since=monitor._pending_since, window_t=wt, window_value=wv,
                            last_ns=last, time_to_tip=float(ttt[-1]) if k else state.time_to_tip)
    return PolicyResult(level=level, time_to_tip=ttt, value=value, edge=edge, early=early, support=support,
                        output=out, config=c), new_state
