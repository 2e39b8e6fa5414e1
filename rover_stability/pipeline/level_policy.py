"""The criterion and level policy of the pipeline (pure numpy, no ROS): from a known cycle's model
output and peer criteria to (level, reason, time to tip).

The driving value is the configured criterion's minimum over the edges (config.Criterion); it
feeds the time-to-tip fit (criteria.TimeToTip) and the level monitor (margins.LevelMonitor, with
its thresholds, hysteresis and minimum duration). In the physical convention a tipping rover or
a support of fewer than three wheels is ALARM whatever the criterion (ModelOutput.alarm_reason,
margins.support_alarm_reason: the reason comes first). An UNKNOWN cycle restarts both (:meth:`reset`).
"""
from __future__ import annotations

import math

import numpy as np

from rover_stability.criteria import peer_criteria as crit
from rover_stability.model import frames as fr
from rover_stability.model.margins import ALARM, OK, WARN, LevelMonitor
from rover_stability.model.rover_model import ModelOutput
from rover_stability.pipeline.config import CRITERION_UNITS, Criterion, PipelineConfig
from rover_stability.pipeline.stamps import seconds

NO_SUPPORT_REASON = "no support polygon (fewer than two wheels can support the rover)"


def _edge_name(out: ModelOutput, edge: int, criterion: str) -> str:
    """'<name> edge' of the driving minimum: the support polygon's edge for the thesis criterion
    in the physical convention (e.g. "front edge (rf-lf)", "rr-lf edge"), else EDGES[edge]."""
    if criterion != Criterion.THESIS or out.convention == "thesis":
        return f"{fr.EDGES[edge]} edge"
    name = out.margin_min_edge_name(0)
    return f"{fr.EDGES[edge]} edge ({name})" if edge < len(fr.EDGES) else f"{name or 'no'} edge"


class LevelPolicy:
    """Level and time to tip of consecutive known cycles (see the module docstring)."""

    def __init__(self, config: PipelineConfig) -> None:
        self.config = config
        self.monitor = LevelMonitor(config.levels)
        self.time_to_tip = crit.TimeToTip(config.time_to_tip_config())
        self._ttt_stamp: int | None = None

    def reset(self) -> None:
        """Restart the level monitor and the time-to-tip history (as an UNKNOWN cycle does)."""
        self.monitor.reset()
        self.time_to_tip.reset()
        self._ttt_stamp = None

    def driving_value(self, out: ModelOutput, peers: crit.CriteriaOutput) -> tuple[float, int]:
        """(the driving criterion's minimum over the edges for sample 0, its edge): m, or rad
        for force_angle (beta / W); NaN (edge -1) for a peer criterion without support polygon."""
        name = self.config.criterion
        if name == Criterion.THESIS:
            return float(out.margin_min_per_weight[0]), int(out.min_edge[0])
        values = {Criterion.DYNAMIC_MARGIN: peers.dynamic_margin, Criterion.STATIC_MARGIN: peers.static_margin,
                  Criterion.ENERGY_MARGIN: peers.energy_margin,
                  Criterion.FORCE_ANGLE: peers.force_angle / float(out.weight)}[name][0]
        if not np.all(np.isfinite(values)):
            return math.nan, -1
        edge = int(np.argmin(values))
        return float(values[edge]), edge

    def decide(self, t_ns: int, out: ModelOutput, peers: crit.CriteriaOutput) -> tuple[int, str, float]:
        """(level, reason, time to tip) of a known cycle at joint-state stamp `t_ns` (ns)."""
        c = self.config
        t = seconds(t_ns)
        value, edge = self.driving_value(out, peers)
        if math.isnan(value):
            # no support polygon: the peer criterion is undefined, the rover is tipping
            self.monitor.update(t, -math.inf, True)
            self.time_to_tip.reset()
            self._ttt_stamp = None
            return ALARM, NO_SUPPORT_REASON, 0.0
        if self._ttt_stamp is None or t_ns > self._ttt_stamp:   # timer cycles may repeat a joint state
            self.time_to_tip.update(t, value)
            self._ttt_stamp = t_ns
        ttt = float(self.time_to_tip.value)
        if c.criterion == Criterion.THESIS:
            reached = bool(out.reached(c.levels.reached_tolerance)[0])
        else:
            reached = value <= c.levels.reached_tolerance
        support_reason = out.alarm_reason(0)        # tipping or < 3 supporting wheels: ALARM
        reached = reached or bool(support_reason)
        early = (c.time_to_tip_warn > 0 and c.levels.warn > c.levels.alarm
                 and bool(crit.warn_early(ttt, c.time_to_tip_warn)))
        level = self.monitor.update(t, min(value, c.levels.warn) if early else value, reached)
        if level == OK:
            return level, "", ttt
        what = "margin" if c.criterion == Criterion.THESIS else (
            "force_angle / weight" if c.criterion == Criterion.FORCE_ANGLE else str(c.criterion))
        where = _edge_name(out, edge, c.criterion)
        reason = f"minimum {what} {value:.4f} {CRITERION_UNITS[c.criterion]} at the {where}"
        if support_reason:
            no_edge = c.criterion == Criterion.THESIS and not out.margin_min_edge_name(0)
            reason = support_reason if no_edge else f"{support_reason}; {reason}"
        if early and level == WARN and value > c.levels.warn:
            reason = f"time to tip {ttt:.2f} s below {c.time_to_tip_warn:g} s; {reason}"
        return level, reason, ttt
