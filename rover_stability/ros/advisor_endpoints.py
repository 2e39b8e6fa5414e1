"""The configuration advisor on the stability_monitor node (issue 21, docs/advisor.md): the
service ``~/advise_configuration`` (rover_stability_msgs/srv/AdviseConfiguration) and the topic
``/stability/margin_sensitivity`` (rover_stability_msgs/MarginSensitivity).

Conversion only: the advice and the sensitivity are advisor/'s plain classes, run on the node's
newest cycle (the CycleResult the node keeps for its diagnostics, ``diagnostics.CycleStats.latest``:
its model input, output and lifted wheels) and the pipeline's model.
"""
from __future__ import annotations

import math
from typing import Any, Optional

import numpy as np
from builtin_interfaces.msg import Time
from std_msgs.msg import Header

from rover_stability.advisor.configuration_advisor import (
    DEFAULT_MAX_STEP,
    NODE_TIME_BUDGET,
    Advice,
    AdviceRequest,
    AdviceStatus,
    ConfigurationAdvisor,
    Prediction,
    unknown,
)
from rover_stability.advisor.sensitivity import RECONFIGURABLE_JOINTS, margin_sensitivity
from rover_stability.advisor.sensitivity import MarginSensitivity as MarginSensitivity_
from rover_stability.model import support as sp
from rover_stability.model.margins import UNKNOWN
from rover_stability.model.rover_model import RoverModel
from rover_stability.pipeline.cycle_result import CycleResult
from rover_stability.pipeline.monitor_settings import NodeSettings
from rover_stability_msgs.msg import MarginSensitivity
from rover_stability_msgs.srv import AdviseConfiguration

#: The topic and the service (README, Topics and Services).
SENSITIVITY_TOPIC = "/stability/margin_sensitivity"
ADVISE_SERVICE = "~/advise_configuration"
#: AdviseConfiguration.status of each AdviceStatus.
STATUS_CODES: dict[str, int] = {AdviceStatus.IMPROVED: AdviseConfiguration.Response.IMPROVED,
                                AdviceStatus.ALREADY_BEST: AdviseConfiguration.Response.ALREADY_BEST,
                                AdviceStatus.INFEASIBLE: AdviseConfiguration.Response.INFEASIBLE,
                                AdviceStatus.UNKNOWN: AdviseConfiguration.Response.UNKNOWN}


class AdvisorEndpoints:
    """The node's advisor: `sensitivity_msg` for the timer, `advise` for the service."""

    def __init__(self, model: RoverModel, settings: NodeSettings) -> None:
        self.model = model
        self.frame_id = str(settings["frame_id"])
        self.names = tuple(settings.joint_names[:len(RECONFIGURABLE_JOINTS)])       # JointState names
        self._product = {n: j for n, j in zip(self.names, RECONFIGURABLE_JOINTS)}
        self._product.update({j: j for j in RECONFIGURABLE_JOINTS})
        self.advisor = ConfigurationAdvisor(model, contact_height_tolerance=settings.pipeline.contact_height_tolerance,
                                            criterion=settings.pipeline.criterion, time_budget=NODE_TIME_BUDGET)
        self._sent: Optional[int] = None                    # stamp of the last cycle published
        self._sensitivity: Optional[tuple[int, MarginSensitivity_]] = None   # and its sensitivity

    def _header(self, stamp_ns: int) -> Header:
        return Header(stamp=Time(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000),
                      frame_id=self.frame_id)

    def sensitivity_msg(self, result: Optional[CycleResult]) -> Optional[MarginSensitivity]:
        """The sensitivity of the newest cycle (None when there is none or it was sent already)."""
        if result is None or result.stamp_ns == self._sent:
            return None
        self._sent = result.stamp_ns
        msg = MarginSensitivity(header=self._header(result.stamp_ns), joint_names=list(self.names))
        if result.level == UNKNOWN or result.output is None or result.model_input is None:
            msg.derivative = [math.nan] * len(self.names)
            msg.margin_min_per_weight = math.nan
            msg.valid, msg.reason = False, f"UNKNOWN cycle: {result.reason}"
            return msg
        s = margin_sensitivity(self.model, result.model_input, result.output)
        self._sensitivity = (result.stamp_ns, s)
        msg.derivative = [float(v) for v in s.derivative]
        msg.active_edge = s.active_edge
        msg.margin_min_per_weight = float(result.output.margin_min_per_weight[0])
        msg.valid, msg.reason, msg.at_switch = bool(s.valid), s.reason, bool(s.at_switch)
        return msg

    def request(self, req: Any) -> AdviceRequest | str:
        """The AdviceRequest of a service request, or why it is bad."""
        joints = []
        for name in req.joints:
            if name not in self._product:
                return (f"unknown joint {name!r}: the reconfigurable joints are {list(self.names)} "
                        f"(or {list(RECONFIGURABLE_JOINTS)})")
            joints.append(self._product[name])
        step = float(req.max_step)
        accel = None
        if req.use_linear_acceleration:
            a = req.linear_acceleration
            accel = [float(a.x), float(a.y), float(a.z)]
        return AdviceRequest(joints=tuple(joints) or RECONFIGURABLE_JOINTS,
                             max_step=DEFAULT_MAX_STEP if step == 0.0 else step,
                             linear_acceleration=None if accel is None else np.array(accel),
                             criterion=str(req.criterion))

    def advise(self, req: Any, res: Any, result: Optional[CycleResult], active: bool = True) -> Any:
        """Fill the service response `res` for request `req` on the newest cycle `result`."""
        request = self.request(req)
        if not active:
            advice = unknown("stability_monitor inactive")
        elif isinstance(request, str):
            advice = unknown(request)
        elif result is None:
            advice = unknown("no cycle yet")
        elif result.level == UNKNOWN or result.output is None or result.model_input is None:
            advice = unknown(f"the newest cycle is UNKNOWN: {result.reason}")
        else:
            try:
                cached = self._sensitivity
                advice = self.advisor.advise(result.model_input, request, lifted_wheels=result.lifted_wheels,
                                             output=result.output, sensitivity=cached[1] if cached is not None
                                             and cached[0] == result.stamp_ns else None)
            except Exception as exc:  # noqa: BLE001 - a bug must not end the node; the caller gets the reason
                advice = unknown(f"internal error in the advisor: {type(exc).__name__}: {exc}")
        return fill_response(res, advice, self.names, self._header(result.stamp_ns) if result is not None
                             else Header(frame_id=self.frame_id))


def fill_response(res: Any, advice: Advice, names: tuple[str, ...], header: Header) -> Any:
    """An AdviseConfiguration response from an Advice (NaN fields where there is no prediction)."""
    res.status = STATUS_CODES[advice.status]
    res.reason = advice.reason
    res.header = header
    res.joint_names = list(names)
    res.edge_names = list(sp.PAIR_NAMES)
    res.compute_time = float(advice.elapsed)
    for prefix, p in (("", advice.recommended), ("current_", advice.current)):
        _fill(res, prefix, p, len(names))
    return res


def _fill(res: Any, prefix: str, p: Optional[Prediction], n: int) -> None:
    nan = math.nan
    setattr(res, prefix + "joint_position", [nan] * n if p is None else [float(v) for v in p.joint_position])
    setattr(res, prefix + "attitude", [nan] * 3 if p is None else [float(v) for v in p.attitude])
    setattr(res, prefix + "support", "" if p is None else p.support)
    setattr(res, prefix + "margin_min", nan if p is None else p.margin_min)
    setattr(res, prefix + "margin_min_per_weight", nan if p is None else p.margin_min_per_weight)
    setattr(res, prefix + "margin_min_edge", "" if p is None else p.margin_min_edge)
    setattr(res, prefix + "edge_margin", [nan] * len(sp.PAIR_NAMES) if p is None else [float(v) for v in p.edge_margin])
