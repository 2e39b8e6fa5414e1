"""The level policy in plain Python, one cycle at a time: the test oracle of
pipeline.level_policy.decide (its compiled kernel, level_policy_kernel.decide_rows).

The rules as pipeline/level_policy.py states them, written out with the plain parts: the
driving value by numpy's argmin, the time-to-tip window as a list and its fit by
criteria/reference/time_to_tip._fit_one, the hysteresis by model/margins.LevelMonitor.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rover_stability.criteria.reference.time_to_tip import _fit_one
from rover_stability.model.margins import ALARM, LevelMonitor
from rover_stability.pipeline.config import Criterion, PipelineConfig


@dataclass
class ReferenceState:
    """The oracle's state: the level monitor, the time-to-tip window (t s, value), the last stamp
    fed (None after a restart) and the last prediction (s)."""

    monitor: LevelMonitor
    window: list[tuple[float, float]] = field(default_factory=list)
    last_ns: int | None = None
    time_to_tip: float = math.inf


@dataclass
class ReferenceResult:
    """Per cycle: level, time_to_tip (s), value, edge, early, support (lists)."""

    level: list[int] = field(default_factory=list)
    time_to_tip: list[float] = field(default_factory=list)
    value: list[float] = field(default_factory=list)
    edge: list[int] = field(default_factory=list)
    early: list[bool] = field(default_factory=list)
    support: list[bool] = field(default_factory=list)


def initial_state(config: PipelineConfig) -> ReferenceState:
    return ReferenceState(LevelMonitor(config.levels))


def _driving(j: int, out: Any, peers: Any, config: PipelineConfig) -> tuple[float, int]:
    if config.criterion == Criterion.THESIS:
        return float(out.margin_min_per_weight[j]), int(out.min_edge[j])
    name = {Criterion.DYNAMIC_MARGIN: "dynamic_margin", Criterion.STATIC_MARGIN: "static_margin",
            Criterion.ENERGY_MARGIN: "energy_margin", Criterion.FORCE_ANGLE: "force_angle"}[config.criterion]
    row = np.asarray(getattr(peers, name)[j], float)
    if config.criterion == Criterion.FORCE_ANGLE:
        row = row / float(out.weight)
    if not np.all(np.isfinite(row)):
        return math.nan, -1
    e = int(np.argmin(row))
    return float(row[e]), e


def decide(t_ns: np.ndarray, out: Any, peers: Any, restart: np.ndarray, state: ReferenceState,
           config: PipelineConfig) -> ReferenceResult:
    """The k cycles in order, one at a time; ``state`` advances in place."""
    c = config
    ttc = c.time_to_tip_config()
    physical = out.convention != "thesis"
    early_on = c.time_to_tip_warn > 0 and c.levels.warn > c.levels.alarm
    res = ReferenceResult()
    for j in range(len(t_ns)):
        ns = int(t_ns[j])
        t = float(np.float64(ns) * 1e-9)
        value, edge = _driving(j, out, peers, c)
        no_support = math.isnan(value)
        if restart[j]:
            state.monitor.reset()
            state.window, state.last_ns = [], None
        if no_support:
            state.time_to_tip = 0.0
            state.window, state.last_ns = [], None
        elif state.last_ns is None or ns > state.last_ns:
            state.last_ns = ns
            state.window = [(ti, vi) for ti, vi in state.window + [(t, value)] if ti >= t - ttc.window]
            if value <= 0.0:
                state.time_to_tip = 0.0
            elif len(state.window) >= ttc.min_samples and len(state.window) >= 2:
                tw = np.array([p[0] for p in state.window])
                vw = np.array([p[1] for p in state.window])
                state.time_to_tip = _fit_one((tw - t) / ttc.window, vw, ttc)
            else:
                state.time_to_tip = math.inf
        # a repeated stamp repeats the last prediction, but 0 ("now") where its value has crossed
        ttt = 0.0 if value <= 0.0 else state.time_to_tip
        early = bool(early_on and ttt < c.time_to_tip_warn)
        support = bool(physical and (bool(out.tipping[j]) or int(out.support_count[j]) < 3))
        if no_support:
            state.monitor.update(t, -math.inf, True)
            level = int(ALARM)
        else:
            if c.criterion == Criterion.THESIS:
                reached = bool(out.margin_min[j] <= c.levels.reached_tolerance * out.weight)
            else:
                reached = value <= c.levels.reached_tolerance
            driving = min(value, c.levels.warn) if early else value
            level = int(state.monitor.update(t, driving, reached or support))
        res.level.append(level)
        res.time_to_tip.append(ttt)
        res.value.append(value)
        res.edge.append(edge)
        res.early.append(early)
        res.support.append(support)
    return res
