"""Message conversions of the ``stability_monitor`` node: ROS messages -> pipeline payloads, and
CycleResults -> output messages. No computation beyond copying values.

Payloads are (kind, stamp, payload) triples as StabilityPipeline.feed/run_messages take them, so
an offline tool that reads the same messages from a bag gets the same pipeline input as the node.

Output messages are filled from rover_stability/outputs.py's values (outputs.cycle_values and
outputs.MESSAGE_FIELDS: the ONE mapping CycleResult -> /stability/* fields, which evaluate's
outputs bag uses too, through outputs.as_fields) by fill functions generated once from
MESSAGE_FIELDS (one direct assignment per field), so the node and the offline tools cannot
diverge.
"""
from __future__ import annotations

import array
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Header

from rover_stability.model.frames import JOINTS
from rover_stability.pipeline import stamps
from rover_stability.pipeline.cycle_result import CycleResult
from rover_stability.pipeline.input_stage import MessageKind
from rover_stability.pipeline.payloads import pipeline_message
from rover_stability.results import messages as outputs
from rover_stability_msgs.msg import (
    AccelerationLimits,
    CriticalMoments,
    NormalForces,
    StabilityCriteria,
    StabilityMargin,
    TerrainContact,
    UniversalMoment,
)

CRITERION = outputs.CRITERION
Message = tuple[str, int, dict[str, Any]]
#: rclpy message class of each output (outputs.OUTPUT_TOPICS key).
OUTPUT_CLASSES: dict[str, type] = {"normal_forces": NormalForces, "universal_moment": UniversalMoment,
                                   "critical_moments": CriticalMoments, "joint_torques": JointState,
                                   "criteria": StabilityCriteria, "acceleration_limits": AccelerationLimits,
                                   "margin": StabilityMargin}


def stamp_ns_of(stamp: Time) -> int:
    """builtin_interfaces/Time -> int ns (exact; pipeline/stamps.py)."""
    return stamps.stamp_ns(stamp.sec, stamp.nanosec)


def time_msg(stamp_ns: int) -> Time:
    """int ns -> builtin_interfaces/Time (exact)."""
    sec, nanosec = stamps.split_ns(stamp_ns)
    return Time(sec=sec, nanosec=nanosec)


def joint_state_message(msg: JointState) -> Message:
    return pipeline_message(MessageKind.JOINT_STATES, msg)


def imu_message(msg: Imu) -> Message:
    return pipeline_message(MessageKind.IMU, msg)


def terrain_message(msg: TerrainContact) -> Message:
    return pipeline_message(MessageKind.TERRAIN, msg)


def _filler_source(key: str, cls: type) -> str:
    """Python source of `fill(msg, header, v)` for output `key` on rclpy class `cls`: one direct
    assignment per field of outputs.MESSAGE_FIELDS[key] (values v in that order), converted to
    what the rclpy field holds (its declared type)."""
    types = cls.get_fields_and_field_types()          # type: ignore[attr-defined]
    fields = outputs.MESSAGE_FIELDS[key]
    names = [name for name, _ in fields]
    if sorted(types) != sorted(["header", *names]):
        raise TypeError(f"{cls.__name__}: fields {sorted(types)} differ from outputs.MESSAGE_FIELDS[{key!r}]")
    lines = ["def fill(msg, header, v):", "    msg.header = header"]
    for i, (name, kind) in enumerate(fields):
        ftype = types[name]
        if kind == outputs.F64:
            lines.append(f"    msg.{name} = float(v[{i}])")
        elif kind == outputs.INT:
            lines.append(f"    msg.{name} = int(v[{i}])")
        elif kind == outputs.STR:
            lines.append(f"    msg.{name} = str(v[{i}])")
        elif kind == outputs.BOOL:
            lines.append(f"    msg.{name} = bool(v[{i}])")
        elif kind == outputs.F64_ARRAY and ftype.startswith("sequence<"):
            lines.append(f"    msg.{name} = _array('d', v[{i}].tolist())")      # array.array
        elif kind == outputs.F64_ARRAY:
            lines.append(f"    msg.{name} = v[{i}]")      # the numpy setter copies to a float64 array
        elif kind == outputs.U8_ARRAY:
            lines.append(f"    msg.{name} = v[{i}]")      # the numpy setter copies to a uint8 array
        elif kind == outputs.BOOL_ARRAY:
            lines.append(f"    msg.{name} = [bool(x) for x in v[{i}]]")
        elif kind == outputs.STR_LIST:
            lines.append(f"    msg.{name} = [str(n) for n in v[{i}]]")
        elif kind == outputs.VEC3:
            lines.append(f"    m = msg.{name}")
            lines.append(f"    m.x, m.y, m.z = _floats3(v[{i}])")
        else:
            raise TypeError(f"{key}.{name}: unknown field kind {kind!r}")
    lines.append("    return msg")
    return "\n".join(lines) + "\n"


def _floats3(v: Any) -> list[float]:
    return v.tolist() if isinstance(v, np.ndarray) else [float(v[0]), float(v[1]), float(v[2])]


def _make_filler(key: str, cls: type) -> Callable[[Any, Header, tuple[Any, ...]], Any]:
    namespace: dict[str, Any] = {"_array": array.array, "_floats3": _floats3}
    exec(compile(_filler_source(key, cls), f"<fill {key}>", "exec"), namespace)  # noqa: S102 - our own source
    return namespace["fill"]


#: outputs.OUTPUT_TOPICS key -> fill(msg, header, values): the rclpy message of that output from
#: outputs.cycle_values, generated once from outputs.MESSAGE_FIELDS (the one mapping).
FILLERS: dict[str, Callable[[Any, Header, tuple[Any, ...]], Any]] = {
    key: _make_filler(key, cls) for key, cls in OUTPUT_CLASSES.items()}


def _settings(convention: str, joint_names: Sequence[str], criterion: str) -> outputs.OutputSettings:
    return outputs.OutputSettings(convention, tuple(str(n) for n in joint_names), criterion)


def output_msgs(result: CycleResult, header: Header, convention: str, joint_names: Sequence[str] = JOINTS,
                criterion: str = CRITERION) -> list[tuple[str, Any]]:
    """(outputs.OUTPUT_TOPICS key, rclpy message) of every message a cycle publishes, in publish
    order (the margin last): outputs.cycle_values through FILLERS, into fresh messages."""
    return [(key, FILLERS[key](OUTPUT_CLASSES[key](), header, values))
            for key, values in outputs.cycle_values(result, _settings(convention, joint_names, criterion))]


class OutputMessages:
    """One rclpy message per output, refilled every cycle: output_msgs without constructing six
    messages (~55 us) per cycle, and with one std_msgs/Header object shared by the cycle's
    messages. rclpy serializes a message when it is published, so the next cycle may refill it;
    the fillers set every field, so nothing of an earlier cycle remains. The node's settings
    that enter every message are fixed here."""

    def __init__(self, convention: str, joint_names: Sequence[str] = JOINTS, criterion: str = CRITERION) -> None:
        self.settings = _settings(convention, joint_names, criterion)
        self._msgs = {key: cls() for key, cls in OUTPUT_CLASSES.items()}
        self._header = Header()

    def build(self, result: CycleResult, stamp: Time, frame_id: str) -> list[tuple[str, Any]]:
        """(outputs.OUTPUT_TOPICS key, message) of every message the cycle publishes, in publish
        order (the margin last), header stamp and frame_id as given: the same messages as
        output_msgs. They are valid until the next build."""
        header = self._header
        header.stamp = stamp
        header.frame_id = frame_id
        msgs = self._msgs
        return [(key, FILLERS[key](msgs[key], header, values))
                for key, values in outputs.cycle_values(result, self.settings)]


def margin_msg(result: CycleResult, header: Header, convention: str, criterion: str = CRITERION) -> StabilityMargin:
    """StabilityMargin of any cycle: NaN margins (and min_edge 0, empty name) when UNKNOWN."""
    values = outputs.VALUE_FUNCTIONS[outputs.MARGIN_KEY](result, _settings(convention, JOINTS, criterion))
    return FILLERS[outputs.MARGIN_KEY](StabilityMargin(), header, values)


def limits_msg(result: CycleResult, header: Header) -> AccelerationLimits:
    """AccelerationLimits of any cycle: NaN bounds and empty edge names when UNKNOWN."""
    values = outputs.VALUE_FUNCTIONS[outputs.LIMITS_KEY](result, _settings("", JOINTS, CRITERION))
    return FILLERS[outputs.LIMITS_KEY](AccelerationLimits(), header, values)


def numeric_msgs(result: CycleResult, header: Header, joint_names: Sequence[str] = JOINTS) -> dict[str, Any]:
    """The numeric outputs of a known cycle by outputs.OUTPUT_TOPICS key (normal_forces,
    universal_moment, critical_moments, joint_torques and, when the result has them, criteria);
    result.output must not be None."""
    if result.output is None:
        raise ValueError("numeric_msgs: the cycle has no model output (UNKNOWN)")
    return {key: FILLERS[key](OUTPUT_CLASSES[key](), header, values)
            for key, values in outputs.cycle_values(result, _settings("", joint_names, CRITERION))
            if key not in outputs.STATE_KEYS}
