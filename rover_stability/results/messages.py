"""The output messages of one stability cycle as plain field values (no ROS import): the ONE
mapping CycleResult -> /stability/* message fields, shared by the offline writers (evaluate's
outputs bag, through rosbags: :func:`cycle_fields`) and the node (ros/conversions.py fills its
rclpy messages with functions generated once from :data:`MESSAGE_FIELDS`, one assignment per
field, from :func:`cycle_values`). The mapping is :data:`MESSAGE_FIELDS` (every field of each
message after its header, with its kind) plus :data:`VALUE_FUNCTIONS` (the values, in that order).

It reproduces what ``stability_monitor`` publishes (rover_stability/ros/conversions.py):

* every cycle: /stability/margin StabilityMargin; UNKNOWN cycles carry NaN margins, min_edge 0,
  min_edge_name "", empty support edges, the level and the reason; time_to_tip = CycleResult.time_to_tip (+inf no
  crossing predicted, NaN when UNKNOWN); criterion = the driving criterion's name
  (PipelineConfig.criterion_name, default :data:`CRITERION`); convention as configured; the
  margin fields are always the thesis margins;
* every cycle: /stability/acceleration_limits AccelerationLimits (CycleResult.envelope: the
  admissible ax, ay ranges, criteria/acceleration_envelope.py; NaN and empty edge names when
  UNKNOWN), published before the margin, RELIABLE + TRANSIENT_LOCAL depth 1 like the margin;
* known cycles also: /stability/normal_forces NormalForces, /stability/universal_moment
  UniversalMoment (with the attitude the model used, ModelOutput.attitude: x roll, y pitch,
  z yaw), /stability/critical_moments CriticalMoments, /stability/joint_torques
  sensor_msgs/JointState (name = the configured JointState names in frames.JOINTS order,
  effort = the joint torques (N*m), position and velocity empty), /stability/criteria
  StabilityCriteria (CycleResult.criteria, the peer criteria per edge and their minima, and the
  same time_to_tip; left out for a result without criteria);
* header: stamp = the joint-state stamp of the cycle's inputs (integer ns, never through a
  float), frame_id = the node's ``frame_id`` (default :data:`DEFAULT_FRAME_ID`).

Published (and written) in the order of :data:`OUTPUT_TOPICS`: the margin comes last, so a
margin seen means every output of that cycle was sent.

Field values: a message is a dict field -> value; nested messages are dicts (header ->
{"stamp": {"sec", "nanosec"}, "frame_id"}, Vector3 -> {"x", "y", "z"}); arrays are numpy arrays.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from rover_stability.model.contact import CASE_NAMES, CASE_NONE
from rover_stability.model.frames import EDGES, JOINTS
from rover_stability.model.support import PAIR_NAMES, support_name
from rover_stability.pipeline.reasons import Reason, message_value
from rover_stability.pipeline.stamps import split_ns
from rover_stability.results.authentication import MAC_BYTES

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

    from rover_stability.pipeline.cycle_result import CycleResult

CRITERION = "thesis_moment"
#: The node's default output frame: gravity-aligned at the platform centre, turned with its heading.
DEFAULT_FRAME_ID = "base_stabilized"

#: key -> (topic, message type), in publish order (margin last).
OUTPUT_TOPICS: dict[str, tuple[str, str]] = {
    "normal_forces": ("/stability/normal_forces", "rover_stability_msgs/msg/NormalForces"),
    "universal_moment": ("/stability/universal_moment", "rover_stability_msgs/msg/UniversalMoment"),
    "critical_moments": ("/stability/critical_moments", "rover_stability_msgs/msg/CriticalMoments"),
    "joint_torques": ("/stability/joint_torques", "sensor_msgs/msg/JointState"),
    "criteria": ("/stability/criteria", "rover_stability_msgs/msg/StabilityCriteria"),
    "acceleration_limits": ("/stability/acceleration_limits", "rover_stability_msgs/msg/AccelerationLimits"),
    "margin": ("/stability/margin", "rover_stability_msgs/msg/StabilityMargin"),
}
MARGIN_KEY = "margin"
LIMITS_KEY = "acceleration_limits"
#: Outputs published every cycle (also UNKNOWN ones) as state topics: RELIABLE + TRANSIENT_LOCAL,
#: depth 1 (results/qos.MARGIN_QOS: a late supervisor gets the current values at once).
STATE_KEYS = frozenset((MARGIN_KEY, LIMITS_KEY))
#: key -> (topic, message type): the node's own outputs besides OUTPUT_TOPICS (not a cycle's
#: message fields: markers at markers_rate_hz, diagnostics every diagnostics_period); replay
#: records them with OUTPUT_TOPICS (RECORDED_TOPICS), evaluate's outputs bag does not hold them.
NODE_OWN_TOPICS: dict[str, tuple[str, str]] = {
    "markers": ("/stability/markers", "visualization_msgs/msg/MarkerArray"),
    "diagnostics": ("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray"),
}
#: What ``replay --record`` records: every /stability/* topic and /diagnostics.
RECORDED_TOPICS: dict[str, tuple[str, str]] = {**OUTPUT_TOPICS, **NODE_OWN_TOPICS}
Fields = dict[str, Any]

# --- the mapping --------------------------------------------------------------------------------
#: Kinds of field value (what the value functions below return, and what each target makes of it):
#: F64 float; INT integer; STR str; F64_ARRAY a float64 array (a view: the targets copy it);
#: BOOL_ARRAY a bool array; STR_LIST a list of str; VEC3 a geometry_msgs/Vector3 as 3 floats.
#: U8_ARRAY a uint8 array (the auth code).
F64, INT, STR, F64_ARRAY, BOOL_ARRAY, STR_LIST, VEC3, BOOL, U8_ARRAY = (
    "f64", "int", "str", "f64[]", "bool[]", "str[]", "vec3", "bool", "u8[]")
#: The publication fields, last in StabilityMargin and AccelerationLimits (issue 20): the
#: per-activation sequence, the session id and the auth code (results/authentication.py). The
#: value functions give sequence = their `sequence` argument (evaluate: the cycle's index from 0,
#: which is the message's index on these every-cycle topics), session 0 and a zero code; the node
#: writes its own into the serialized bytes (authentication.Publication).
PUBLICATION_FIELDS: tuple[tuple[str, str], ...] = (("sequence", INT), ("session_id", INT), ("auth_code", U8_ARRAY))

#: key -> the message's fields after its header, (name, kind), in the order of the values that
#: the key's value function (:data:`VALUE_FUNCTIONS`) returns. Every field of the message is here.
MESSAGE_FIELDS: dict[str, tuple[tuple[str, str], ...]] = {
    "normal_forces": (("normal_force", F64_ARRAY), ("in_contact", BOOL_ARRAY), ("contact_case", INT),
                      ("contact_case_name", STR)),
    "universal_moment": (("attitude", VEC3), ("force", VEC3), ("moment", VEC3), ("moment_gravity", VEC3),
                         ("moment_inertial", VEC3), ("moment_normal", VEC3), ("moment_joint_torque", VEC3)),
    "critical_moments": (("front", F64), ("rear", F64), ("left", F64), ("right", F64),
                         ("normal_forces_front", F64_ARRAY), ("normal_forces_rear", F64_ARRAY),
                         ("normal_forces_left", F64_ARRAY), ("normal_forces_right", F64_ARRAY),
                         ("edge_names", STR_LIST), ("edge_margin", F64_ARRAY), ("edge_margin_per_weight", F64_ARRAY),
                         ("margin_min", F64), ("margin_min_edge", STR), ("level", INT), ("reason", STR)),
    "joint_torques": (("name", STR_LIST), ("position", F64_ARRAY), ("velocity", F64_ARRAY),
                      ("effort", F64_ARRAY)),
    "criteria": (("force_angle", F64_ARRAY), ("static_margin", F64_ARRAY), ("energy_margin", F64_ARRAY),
                 ("dynamic_margin", F64_ARRAY), ("force_angle_min", F64), ("static_margin_min", F64),
                 ("energy_margin_min", F64), ("dynamic_margin_min", F64), ("time_to_tip", F64)),
    "acceleration_limits": (("ax_min", F64), ("ax_max", F64), ("ay_min", F64), ("ay_max", F64),
                            ("ax_min_edge", STR), ("ax_max_edge", STR), ("ay_min_edge", STR),
                            ("ay_max_edge", STR), ("measured", VEC3), ("level", F64), ("min_edge", STR),
                            ("dmargin_dax", F64), ("dmargin_day", F64)) + PUBLICATION_FIELDS,
    "margin": (("margin", F64_ARRAY), ("margin_per_weight", F64_ARRAY), ("margin_min", F64),
               ("margin_min_per_weight", F64), ("min_edge", INT), ("min_edge_name", STR),
               ("time_to_tip", F64), ("level", INT), ("reason", STR), ("reason_code", INT), ("reason_edge", STR),
               ("reason_value", F64), ("criterion", STR),
               ("convention", STR), ("support", STR), ("edge_names", STR_LIST), ("edge_margin", F64_ARRAY),
               ("edge_margin_per_weight", F64_ARRAY), ("margin_min_edge", STR), ("tipping", BOOL),
               ("terrain_source", STR)) + PUBLICATION_FIELDS,
}


@dataclass(frozen=True)
class OutputSettings:
    """The node's settings that enter the messages (besides the header)."""

    convention: str
    joint_names: tuple[str, ...] = tuple(JOINTS)
    criterion: str = CRITERION


def _time_to_tip(result: CycleResult) -> float:
    return float(getattr(result, "time_to_tip", math.nan))


_NAN4 = np.full(4, math.nan)
_NAN4.flags.writeable = False
_EMPTY = np.zeros(0)
_EMPTY.flags.writeable = False


_NO_AUTH_CODE = np.zeros(MAC_BYTES, dtype=np.uint8)
_NO_AUTH_CODE.flags.writeable = False


def publication_values(sequence: int = 0) -> tuple[Any, ...]:
    """The values of PUBLICATION_FIELDS for an unsigned message: sequence, session 0, zero code."""
    return (int(sequence), 0, _NO_AUTH_CODE)


def _margin_values(result: CycleResult, s: OutputSettings, sequence: int = 0) -> tuple[Any, ...]:
    """StabilityMargin of any cycle (NaN margins, min_edge 0, empty names and edges when UNKNOWN)."""
    out = result.output
    return _margin_of(result, s, sequence, None if out is None else _support_edges(out), str(result.reason))


def _margin_of(result: CycleResult, s: OutputSettings, sequence: int,
               edges: tuple[tuple[str, ...], np.ndarray, np.ndarray] | None, reason: str) -> tuple[Any, ...]:
    """`_margin_values` with the cycle's `_support_edges` (None when UNKNOWN) and reason text
    (one tuple display: the node's per-cycle path)."""
    out = result.output
    code, reason_edge, reason_value = reason_fields(result.reasons)
    ttt, level, source = _time_to_tip(result), int(result.level), str(getattr(result, "terrain_source", ""))
    if out is None or edges is None:
        return (_NAN4, _NAN4, math.nan, math.nan, 0, "", ttt, level, reason, code, reason_edge, reason_value,
                str(s.criterion), str(s.convention), "", (), _EMPTY, _EMPTY, "", False, source, int(sequence), 0,
                _NO_AUTH_CODE)
    edge = int(out.min_edge[0])
    names, em, empw = edges
    pair = _PAIR_NAMES_OR_NONE[out.margin_min_edge[0]]
    return (out.margin[0], out.margin_per_weight[0], float(out.margin_min[0]), float(out.margin_min_per_weight[0]),
            edge, EDGES[edge] if edge < len(EDGES) else pair, ttt, level, reason, code, reason_edge, reason_value,
            str(s.criterion), str(s.convention), _support_name(out), names, em, empw, pair, bool(out.tipping[0]),
            source, int(sequence), 0, _NO_AUTH_CODE)


def reason_fields(reasons: Sequence[Reason]) -> tuple[int, str, float]:
    """StabilityMargin's (reason_code, reason_edge, reason_value): the first reason's
    (pipeline/reasons.py), (0, "", NaN) without one."""
    if not reasons:
        return 0, "", math.nan
    first = reasons[0]
    return int(first.code), first.edge, message_value(first)


#: support.support_name of the 16 support masks, code = sum of 2**wheel (physical order).
SUPPORT_NAMES: tuple[str, ...] = tuple(support_name(np.array([(b >> w) & 1 for w in range(4)], bool))
                                       for b in range(16))
#: The support polygon's edges for each of the 64 patterns of present edges (code = sum of
#: 2**pair, support.PAIRS order): their names and their indices.
_EDGE_PATTERNS: tuple[tuple[tuple[str, ...], np.ndarray], ...] = tuple(
    (tuple(PAIR_NAMES[k] for k in range(len(PAIR_NAMES)) if b >> k & 1),
     np.array([k for k in range(len(PAIR_NAMES)) if b >> k & 1], dtype=np.intp)) for b in range(1 << len(PAIR_NAMES)))


def _support_edges(out: Any) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    """(edge names, margins N*m, per weight m) of sample 0's support polygon (PAIRS order)."""
    em = out.edge_margin[0]
    code = 0
    for k, m in enumerate(em.tolist()):
        if m == m:                                  # not NaN: an edge of the support polygon
            code |= 1 << k
    names, index = _EDGE_PATTERNS[code]
    return names, em[index], out.edge_margin_per_weight[0][index]


#: support.pair_name by index (NO_EDGE, 255, and any other index past the pairs: "").
_PAIR_NAMES_OR_NONE: tuple[str, ...] = PAIR_NAMES + ("",) * (256 - len(PAIR_NAMES))


def _support_name(out: Any) -> str:
    """support.support_name of sample 0's support (by lookup)."""
    rf, rr, lf, lr = out.support[0].tolist()
    return SUPPORT_NAMES[rf + 2 * rr + 4 * lf + 8 * lr]


def _criteria_values(result: CycleResult, s: OutputSettings) -> tuple[Any, ...]:
    """StabilityCriteria of a known cycle (ValueError when result.criteria is None)."""
    peers = getattr(result, "criteria", None)
    if peers is None:
        raise ValueError("StabilityCriteria: the cycle has no peer criteria (UNKNOWN)")
    return (peers.force_angle[0], peers.static_margin[0], peers.energy_margin[0], peers.dynamic_margin[0],
            float(peers.force_angle_min[0]), float(peers.static_margin_min[0]),
            float(peers.energy_margin_min[0]), float(peers.dynamic_margin_min[0]), _time_to_tip(result))


def _known_output(result: CycleResult) -> Any:
    out = result.output
    if out is None:
        raise ValueError("numeric outputs: the cycle has no model output (UNKNOWN)")
    return out


def _normal_forces_values(result: CycleResult, s: OutputSettings) -> tuple[Any, ...]:
    out = _known_output(result)
    case = int(out.contact_case[0])
    return (out.normal_force[0], out.in_contact[0], case, CASE_NAMES.get(case, CASE_NAMES[CASE_NONE]))


def _universal_moment_values(result: CycleResult, s: OutputSettings) -> tuple[Any, ...]:
    """UniversalMoment, with the attitude the model used (x roll, y pitch, z yaw)."""
    out = _known_output(result)
    return (out.attitude[0], out.universal_force[0], out.universal_moment[0], out.moment_gravity[0],
            out.moment_inertial[0], out.moment_normal[0], out.moment_joint_torque[0])


def _critical_moments_values(result: CycleResult, s: OutputSettings) -> tuple[Any, ...]:
    out = _known_output(result)
    return _critical_moments_of(out, _support_edges(out), int(result.level), str(result.reason))


def _critical_moments_of(out: Any, edges: tuple[tuple[str, ...], np.ndarray, np.ndarray], level: int,
                         reason: str) -> tuple[Any, ...]:
    """`_critical_moments_values` of a known cycle's output with its `_support_edges`."""
    crit, cnf = out.critical_moments[0].tolist(), out.critical_normal_forces[0]
    names, em, empw = edges
    return (crit[0], crit[1], crit[2], crit[3], cnf[0], cnf[1], cnf[2], cnf[3], names, em, empw,
            float(out.margin_min[0]), _PAIR_NAMES_OR_NONE[out.margin_min_edge[0]], level, reason)


def _joint_torques_values(result: CycleResult, s: OutputSettings) -> tuple[Any, ...]:
    """sensor_msgs/JointState: the configured names in frames.JOINTS order, effort = the joint
    torques (N*m), position and velocity empty."""
    out = _known_output(result)
    return (s.joint_names, _EMPTY, _EMPTY, out.joint_torques[0])


_NAN3 = np.full(3, math.nan)
_NAN3.flags.writeable = False


def _limits_values(result: CycleResult, s: OutputSettings, sequence: int = 0) -> tuple[Any, ...]:
    """AccelerationLimits of any cycle, from CycleResult.envelope
    (criteria.acceleration_envelope): NaN bounds and slopes, empty edge names when UNKNOWN (or
    for a result without an envelope)."""
    from rover_stability.criteria.acceleration_envelope import edge_name

    env = getattr(result, "envelope", None)
    if env is None or result.output is None:
        return (math.nan,) * 4 + ("",) * 4 + (_NAN3, math.nan, "", math.nan, math.nan) + publication_values(sequence)
    x, y = env.x, env.y
    return (float(x.lo), float(x.hi), float(y.lo), float(y.hi), edge_name(x.edge_lo), edge_name(x.edge_hi),
            edge_name(y.edge_lo), edge_name(y.edge_hi), env.measured, float(env.level), edge_name(env.min_edge),
            float(env.slope_x), float(env.slope_y), int(sequence), 0, _NO_AUTH_CODE)


#: key -> value function (result, settings) -> the values of MESSAGE_FIELDS[key], in that order.
VALUE_FUNCTIONS: dict[str, Callable[[CycleResult, OutputSettings], tuple[Any, ...]]] = {
    "normal_forces": _normal_forces_values, "universal_moment": _universal_moment_values,
    "critical_moments": _critical_moments_values, "joint_torques": _joint_torques_values,
    "criteria": _criteria_values, "acceleration_limits": _limits_values, "margin": _margin_values,
}


def cycle_values(result: CycleResult, settings: OutputSettings, *, sequence: int = 0
                 ) -> list[tuple[str, tuple[Any, ...]]]:
    """(key of OUTPUT_TOPICS, values of MESSAGE_FIELDS[key]) of every message a cycle publishes,
    in publish order (OUTPUT_TOPICS order, the margin last): the numeric topics for a known cycle
    (the criteria when the result has them), then the margin. sequence: the state topics'
    PUBLICATION_FIELDS sequence (the cycle's index from 0 in an evaluation)."""
    items: list[tuple[str, tuple[Any, ...]]] = []
    out = result.output
    reason = str(result.reason)
    edges = None
    if out is not None:
        edges = _support_edges(out)                # shared by the critical moments and the margin
        items.append(("normal_forces", _normal_forces_values(result, settings)))
        items.append(("universal_moment", _universal_moment_values(result, settings)))
        items.append(("critical_moments", _critical_moments_of(out, edges, int(result.level), reason)))
        items.append(("joint_torques", _joint_torques_values(result, settings)))
        if getattr(result, "criteria", None) is not None:
            items.append(("criteria", _criteria_values(result, settings)))
    items.append((LIMITS_KEY, _limits_values(result, settings, sequence)))
    items.append((MARGIN_KEY, _margin_of(result, settings, sequence, edges, reason)))
    return items


# --- field dicts (the offline writers) ---------------------------------------------
def header_fields(stamp_ns: int, frame_id: str = DEFAULT_FRAME_ID) -> Fields:
    """std_msgs/Header fields for a stamp in ns since the epoch."""
    sec, nanosec = split_ns(stamp_ns)
    return {"stamp": {"sec": sec, "nanosec": nanosec}, "frame_id": str(frame_id)}


def _field_value(kind: str, v: Any) -> Any:
    if kind == F64:
        return float(v)
    if kind == INT:
        return int(v)
    if kind == STR:
        return str(v)
    if kind == BOOL:
        return bool(v)
    if kind == F64_ARRAY:
        return np.array(v, dtype=np.float64)
    if kind == BOOL_ARRAY:
        return np.array([bool(x) for x in v], dtype=np.bool_)
    if kind == U8_ARRAY:
        return np.array(v, dtype=np.uint8)
    if kind == STR_LIST:
        return [str(n) for n in v]
    if kind == VEC3:
        return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}
    raise ValueError(f"unknown field kind {kind!r}")


def as_fields(key: str, header: Fields, values: tuple[Any, ...]) -> Fields:
    """The field dict of message `key` from its values (MESSAGE_FIELDS[key] order)."""
    fields: Fields = {"header": header}
    for (name, kind), v in zip(MESSAGE_FIELDS[key], values, strict=True):
        fields[name] = _field_value(kind, v)
    return fields




def cycle_fields_with_header(result: CycleResult, header: Fields, convention: str,
                             joint_names: Sequence[str] = JOINTS,
                             criterion: str = CRITERION, *, sequence: int = 0) -> list[tuple[str, Fields]]:
    """(key of OUTPUT_TOPICS, fields) of every message a cycle publishes, in publish order
    (OUTPUT_TOPICS order, the margin last), with the given header fields (sequence: cycle_values)."""
    settings = OutputSettings(convention, tuple(str(n) for n in joint_names), criterion)
    return [(key, as_fields(key, header, values))
            for key, values in cycle_values(result, settings, sequence=sequence)]


def cycle_fields(result: CycleResult, stamp_ns: int, convention: str, joint_names: Sequence[str] = JOINTS,
                 frame_id: str = DEFAULT_FRAME_ID, criterion: str = CRITERION, *,
                 sequence: int = 0) -> list[tuple[str, Fields]]:
    """(key of OUTPUT_TOPICS, fields) of every message a cycle publishes, in publish order
    (sequence: the state topics' publication sequence, cycle_values)."""
    return cycle_fields_with_header(result, header_fields(stamp_ns, frame_id), convention, joint_names,
                                    criterion, sequence=sequence)


# --- building messages ------------------------------------------------------------------------
def to_rosbags(store: Typestore, msgtype: str, fields: Fields) -> Any:
    """A rosbags message of `msgtype` from field values (nested dicts become nested messages;
    arrays get the dtype of the message field)."""
    import dataclasses

    cls = store.types[msgtype]
    kwargs: dict[str, Any] = {}
    for f in dataclasses.fields(cls):  # type: ignore[arg-type]  # rosbags message classes are dataclasses
        if str(f.type).startswith("ClassVar"):
            continue
        if f.name not in fields:
            raise KeyError(f"{msgtype}: no value for field {f.name!r}")
        value = fields[f.name]
        ftype = str(f.type)
        if isinstance(value, dict):
            kwargs[f.name] = to_rosbags(store, ftype.replace("__", "/"), value)
        elif ftype.startswith("np.ndarray"):
            dtype = ftype.rsplit("np.dtype[", 1)[1].rstrip("]").replace("np.", "")
            kwargs[f.name] = np.ascontiguousarray(value, dtype=np.dtype(dtype))
        else:
            kwargs[f.name] = value
    return cls(**kwargs)


def offered_qos(key: str, output_depth: int = 10) -> list[Any]:
    """The QoS the node offers on an output topic, as rosbags Qos profiles (for metadata):
    RELIABLE, VOLATILE, keep-last `output_depth` (the node's ``output_depth`` parameter); the
    margin topic RELIABLE, TRANSIENT_LOCAL, keep-last 1."""
    from rover_stability.results.qos import MARGIN_QOS, output_qos, to_rosbags

    return [to_rosbags(MARGIN_QOS if key in STATE_KEYS else output_qos(output_depth))]
