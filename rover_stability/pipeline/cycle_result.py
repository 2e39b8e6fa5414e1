"""The outcome of one stability cycle (:class:`CycleResult`) and the one way to make an UNKNOWN one."""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Optional

from rover_stability.criteria import peer_criteria as crit
from rover_stability.model.margins import LEVEL_NAMES, UNKNOWN
from rover_stability.model.rover_model import ModelInput, ModelOutput
from rover_stability.pipeline.reasons import Reason, reason_text
from rover_stability.pipeline.stamps import seconds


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
        return float(value)

    def __set__(self, obj: Any, value: Any) -> None:
        obj.__dict__[self.slot] = value


@dataclass
class CycleResult:
    """The outcome of one cycle.

    stamp_ns: the joint-state header stamp of the inputs (int ns), or the cycle time when there
      was none; the outputs' header stamp.
    level: margins.Level (OK / WARN / ALARM / UNKNOWN); reasons: why UNKNOWN (or WARN/ALARM: the
      edge), most important first (pipeline/reasons.py), empty when OK; :attr:`reason` words them.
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
    terrain_source: the ground the cycle used, 'topic', 'grid_map' or 'support_plane'
      (pipeline/terrain_source.py), "" when it was UNKNOWN before one was chosen.
    terrain_notes: with the grid map, the wheels that got the support plane instead and why
      (/diagnostics "terrain fallback"); empty otherwise.
    envelope: the admissible acceleration envelope of the sample
      (criteria.acceleration_envelope.AccelerationEnvelope), None when UNKNOWN or not computed.
    """

    stamp_ns: int
    level: int
    reasons: tuple[Reason, ...]
    output: Optional[ModelOutput]
    model_input: Optional[ModelInput]
    compute_time: float
    #: a float, or a zero-argument callable computing it on first read (see _Deferred)
    attitude_discrepancy: float | Callable[[], float] = _Deferred(math.nan)  # type: ignore[assignment]
    criteria: Optional[crit.CriteriaOutput] = None
    time_to_tip: float = math.nan
    lifted_wheels: tuple[str, ...] = ()
    terrain_source: str = ""
    #: criteria.acceleration_envelope.AccelerationEnvelope (None when UNKNOWN or not computed)
    envelope: Optional[Any] = None
    terrain_notes: tuple[str, ...] = ()

    def __getstate__(self) -> dict[str, Any]:
        self.attitude_discrepancy  # noqa: B018 - a deferred value is computed before pickling
        return self.__dict__

    @property
    def reason(self) -> str:
        """The published text of the reasons (reasons.reason_text; "" when OK)."""
        return reason_text(self.reasons)

    @property
    def stamp(self) -> float:
        """The stamp in seconds (float; for display and time axes: the stamp is `stamp_ns`)."""
        return seconds(self.stamp_ns)

    @property
    def level_name(self) -> str:
        return LEVEL_NAMES[self.level]

    @property
    def known(self) -> bool:
        return self.level != UNKNOWN


def unknown_result(stamp_ns: int, reasons: Reason | Sequence[Reason], *, model_input: Optional[ModelInput] = None,
                   compute_time: float = 0.0,
                   attitude_discrepancy: float | Callable[[], float] = math.nan,
                   terrain_source: str = "") -> CycleResult:
    """The UNKNOWN CycleResult (no output, NaN margins and time to tip downstream): the one
    constructor the pipeline, the node's guards and its inactive state use."""
    items = (reasons,) if isinstance(reasons, Reason) else tuple(reasons)
    return CycleResult(stamp_ns=int(stamp_ns), level=UNKNOWN, reasons=items, output=None, model_input=model_input,
                       compute_time=compute_time, attitude_discrepancy=attitude_discrepancy,
                       terrain_source=terrain_source)
