"""The output messages of a whole evaluation as columns (no ROS import): every field of every
message of each output topic as one array, so that a bag writer serialises them column-wise
(bag/cdr_columns.py) instead of one message object at a time.

The same mapping as :mod:`rover_stability.results.messages` (which holds it): the fields are
:data:`messages.MESSAGE_FIELDS`, which messages a cycle has and their values are
:func:`messages.cycle_values`. Two builders give the same columns:

* :func:`columns_from_cycles`: from CycleResults, through :func:`messages.cycle_values` itself
  (the per-cycle pipeline, ``evaluate --method cycle``);
* :func:`columns_from_batch`: from a BatchResult's arrays (pipeline/batch.py), without a
  CycleResult: the value functions of messages.py restated on whole arrays (test_message_columns
  checks every message's bytes against the per-cycle mapping serialised by rosbags).

Columns (:data:`Column`) are keyed by the message's leaf field paths: ``header.stamp.sec``,
``header.stamp.nanosec``, ``header.frame_id``, then MESSAGE_FIELDS' names, a VEC3 field split
into ``name.x``, ``name.y``, ``name.z``. A column is a numpy array ((m,) a scalar per message,
(m, k) a fixed number per message), :class:`Strings` (one string per message) or
:class:`Ragged` (a variable number of values or strings per message).
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Union

import numpy as np

from rover_stability.model.contact import CASE_NAMES, CASE_NONE
from rover_stability.model.frames import EDGES
from rover_stability.model.support import NO_EDGE, PAIR_NAMES
from rover_stability.pipeline.stamps import NS_PER_S
from rover_stability.pipeline.terrain_source import USED_TOPIC
from rover_stability.results import messages as msgs
from rover_stability.results.authentication import MAC_BYTES

if TYPE_CHECKING:
    from rover_stability.pipeline.batch import BatchResult
    from rover_stability.pipeline.cycle_result import CycleResult


@dataclass(frozen=True)
class Strings:
    """m strings: ``table[codes[i]]`` is message i's. codes: (m,) integer array."""

    codes: np.ndarray
    table: tuple[str, ...]

    def __len__(self) -> int:
        return int(self.codes.shape[0])

    @classmethod
    def of(cls, values: Iterable[str]) -> Strings:
        """Strings of a sequence of str (each distinct string once in the table)."""
        index: dict[str, int] = {}
        codes = [index.setdefault(str(v), len(index)) for v in values]
        return cls(np.array(codes, dtype=np.intp), tuple(index))

    @classmethod
    def constant(cls, value: str, m: int) -> Strings:
        return cls(np.zeros(m, dtype=np.intp), (str(value),))

    def take(self, index: np.ndarray) -> Strings:
        return Strings(self.codes[index], self.table)

    def tolist(self) -> list[str]:
        return [self.table[c] for c in self.codes.tolist()]


@dataclass(frozen=True)
class Ragged:
    """A variable number of items per message: message i has ``counts[i]`` items, the items of
    all messages in order in ``values`` (a 1-D numeric array, or Strings)."""

    values: Union[np.ndarray, Strings]
    counts: np.ndarray

    def __len__(self) -> int:
        return int(self.counts.shape[0])

    @classmethod
    def of_rows(cls, rows: Sequence[Any], strings: bool = False) -> Ragged:
        """Ragged of per-message sequences (of numbers, or of str when `strings`)."""
        counts = np.array([len(r) for r in rows], dtype=np.int64)
        if strings:
            return cls(Strings.of(s for r in rows for s in r), counts)
        flat = [np.asarray(r, dtype=np.float64).reshape(-1) for r in rows]
        values = np.concatenate(flat) if flat else np.zeros(0)
        return cls(values, counts)


Column = Union[np.ndarray, Strings, Ragged]


@dataclass
class TopicColumns:
    """The messages of one output topic: m messages, cycle (m,) the index of the cycle each
    belongs to (increasing), stamp_ns (m,) int64 their header stamps (= the bag's log times),
    fields: leaf field path -> Column."""

    key: str
    cycle: np.ndarray
    stamp_ns: np.ndarray
    fields: dict[str, Column]

    def __len__(self) -> int:
        return int(self.cycle.shape[0])


#: MESSAGE_FIELDS kind VEC3: the leaf fields of a geometry_msgs/Vector3.
VEC3_AXES = ("x", "y", "z")


def leaf_columns(key: str, values: Mapping[str, Column]) -> dict[str, Column]:
    """The leaf columns of message `key` from one column per MESSAGE_FIELDS field (a VEC3 field
    given as an (m, 3) array becomes name.x, name.y, name.z); KeyError for a missing field,
    ValueError for one MESSAGE_FIELDS does not have."""
    extra = set(values) - {name for name, _ in msgs.MESSAGE_FIELDS[key]}
    if extra:
        raise ValueError(f"{key}: no such field(s) {sorted(extra)} in messages.MESSAGE_FIELDS")
    out: dict[str, Column] = {}
    for name, kind in msgs.MESSAGE_FIELDS[key]:
        col = values[name]
        if kind == msgs.VEC3:
            arr = np.asarray(col, dtype=np.float64)
            for a, axis in enumerate(VEC3_AXES):
                out[f"{name}.{axis}"] = arr[:, a]
        else:
            out[name] = col
    return out


def header_columns(stamp_ns: np.ndarray, frame_id: str) -> dict[str, Column]:
    """std_msgs/Header leaf columns for int ns stamps (stamps.split_ns, vectorised)."""
    ns = np.asarray(stamp_ns, dtype=np.int64)
    sec, nanosec = np.divmod(ns, NS_PER_S)
    return {"header.stamp.sec": sec, "header.stamp.nanosec": nanosec,
            "header.frame_id": Strings.constant(frame_id, ns.shape[0])}


def _topic(key: str, cycle: np.ndarray, stamp_ns: np.ndarray, frame_id: str,
           values: Mapping[str, Column]) -> TopicColumns:
    fields = header_columns(stamp_ns, frame_id)
    fields.update(leaf_columns(key, values))
    return TopicColumns(key, np.asarray(cycle, dtype=np.int64), np.asarray(stamp_ns, dtype=np.int64), fields)


# --- from CycleResults (the mapping itself) -----------------------------------------------------
def _stack(kind: str, items: list[Any]) -> Column:
    """One field's values of m messages (messages.py's value kinds) as a Column."""
    if kind == msgs.STR:
        return Strings.of(items)
    if kind == msgs.STR_LIST:
        return Ragged.of_rows(items, strings=True)
    if kind in (msgs.F64_ARRAY, msgs.BOOL_ARRAY, msgs.U8_ARRAY):
        lengths = {len(v) for v in items}
        dtype = {msgs.BOOL_ARRAY: np.bool_, msgs.U8_ARRAY: np.uint8}.get(kind, np.float64)
        if len(lengths) == 1 and items:
            return np.array([np.asarray(v, dtype=dtype) for v in items], dtype=dtype).reshape(len(items), -1)
        return Ragged.of_rows(items)
    if kind == msgs.VEC3:
        return np.array([[float(x) for x in v] for v in items], dtype=np.float64).reshape(len(items), 3)
    if kind == msgs.INT:
        return np.array([int(v) for v in items], dtype=np.int64)
    if kind == msgs.BOOL:
        return np.array([bool(v) for v in items], dtype=np.bool_)
    if kind == msgs.F64:
        return np.array([float(v) for v in items], dtype=np.float64)
    raise ValueError(f"unknown field kind {kind!r}")


def columns_from_cycles(cycles: Sequence[CycleResult], stamps_ns: Sequence[int], settings: msgs.OutputSettings,
                        frame_id: str = msgs.DEFAULT_FRAME_ID) -> dict[str, TopicColumns]:
    """OUTPUT_TOPICS key -> TopicColumns of the messages messages.cycle_values gives for each
    cycle (header stamp = stamps_ns[i], the state topics' sequence = i), in OUTPUT_TOPICS order."""
    rows: dict[str, tuple[list[int], list[tuple[Any, ...]]]] = {key: ([], []) for key in msgs.OUTPUT_TOPICS}
    for i, cycle in enumerate(cycles):
        for key, values in msgs.cycle_values(cycle, settings, sequence=i):
            rows[key][0].append(i)
            rows[key][1].append(values)
    ns_all = np.asarray(list(stamps_ns), dtype=np.int64)
    out: dict[str, TopicColumns] = {}
    for key, (idx, vals) in rows.items():
        at = np.array(idx, dtype=np.int64)
        per_field = list(zip(*vals)) if vals else [()] * len(msgs.MESSAGE_FIELDS[key])
        stacked = {name: _stack(kind, list(items))
                   for (name, kind), items in zip(msgs.MESSAGE_FIELDS[key], per_field, strict=True)}
        out[key] = _topic(key, at, ns_all[at], frame_id, stacked)
    return out


# --- from a BatchResult (the same values from its arrays) ---------------------------------------
#: StabilityMargin.min_edge_name: EDGES[min_edge] for a rectangle side, else the support
#: edge's name (support.pair_name; "" for none): code = min_edge (< 4), else 4 + margin_min_edge.
_MIN_EDGE_NAMES = tuple(EDGES) + PAIR_NAMES + ("",)
#: pair_name(margin_min_edge): code = margin_min_edge (NO_EDGE -> the last, "").
_PAIR_NAMES_OR_NONE = PAIR_NAMES + ("",)
#: support_name of the 16 support masks, code = sum of 2**wheel.
_SUPPORT_NAMES = msgs.SUPPORT_NAMES


def _pair_codes(margin_min_edge: np.ndarray) -> np.ndarray:
    e = np.asarray(margin_min_edge).astype(np.intp)
    return np.where(e == NO_EDGE, len(PAIR_NAMES), e)


def _support_codes(support: np.ndarray) -> np.ndarray:
    return (np.asarray(support, bool).astype(np.intp) * (1 << np.arange(4))).sum(axis=1)


def _edges(edge_margin: np.ndarray, edge_margin_per_weight: np.ndarray) -> tuple[Ragged, Ragged, Ragged]:
    """(edge_names, edge_margin, edge_margin_per_weight) of _support_edges for every row."""
    present = ~np.isnan(edge_margin)
    counts = present.sum(axis=1).astype(np.int64)
    names = np.broadcast_to(np.arange(len(PAIR_NAMES)), present.shape)[present]
    return (Ragged(Strings(names.astype(np.intp), PAIR_NAMES), counts), Ragged(edge_margin[present], counts),
            Ragged(edge_margin_per_weight[present], counts))


def _expand(values: np.ndarray, rows: np.ndarray, n: int, fill: Any) -> np.ndarray:
    """An (n, ...) array holding `values` at `rows` and `fill` elsewhere."""
    out = np.full((n,) + values.shape[1:], fill, dtype=values.dtype)
    out[rows] = values
    return out


def _expand_ragged(r: Ragged, rows: np.ndarray, n: int) -> Ragged:
    """The Ragged of k rows placed at `rows` of n (the others empty)."""
    counts = np.zeros(n, dtype=np.int64)
    counts[rows] = r.counts
    return Ragged(r.values, counts)


def _envelope_values(batch: BatchResult) -> dict[str, Column]:
    """messages._limits_values for every cycle (NaN and "" without an envelope or when UNKNOWN)."""
    from rover_stability.criteria.acceleration_envelope import edge_name

    n = len(batch)
    known = np.asarray(batch.known, dtype=np.intp)
    num = {name: np.full(n, np.nan) for name in ("ax_min", "ax_max", "ay_min", "ay_max", "level",
                                                   "dmargin_dax", "dmargin_day")}
    measured = np.full((n, 3), np.nan)
    # edge indices (-1: none), named by edge_name
    edges = {name: np.full(n, -1, dtype=np.intp)
             for name in ("ax_min_edge", "ax_max_edge", "ay_min_edge", "ay_max_edge", "min_edge")}
    env = batch.envelopes
    if env is not None:
        for name in ("ax_min", "ax_max", "ay_min", "ay_max", "dmargin_dax", "dmargin_day"):
            num[name][known] = getattr(env, name)
        num["level"][known] = env.level
        measured[known] = env.measured
        for name in edges:
            edges[name][known] = getattr(env, name)
    values: dict[str, Column] = dict(num)
    for name, index in edges.items():
        present = np.unique(index)
        table = tuple(edge_name(int(e)) for e in present.tolist())
        values[name] = Strings(np.searchsorted(present, index), table)
    values["measured"] = measured
    values.update(_publication_columns(n))
    return values


def _publication_columns(n: int) -> dict[str, Column]:
    """messages.PUBLICATION_FIELDS of n every-cycle messages: sequence = the cycle's index,
    session 0, zero auth code (messages.publication_values)."""
    return {"sequence": np.arange(n, dtype=np.int64), "session_id": np.zeros(n, dtype=np.int64),
            "auth_code": np.zeros((n, MAC_BYTES), dtype=np.uint8)}


def columns_from_batch(batch: BatchResult, settings: msgs.OutputSettings,
                       frame_id: str = msgs.DEFAULT_FRAME_ID, terrain_source: str = USED_TOPIC
                       ) -> dict[str, TopicColumns]:
    """columns_from_cycles(batch.cycles(), batch.stamp_ns, settings, frame_id), from the arrays.
    terrain_source: what the batch's known cycles used (BatchResult.cycles: the topic)."""
    n = len(batch)
    out = batch.output
    known = np.asarray(batch.known, dtype=np.intp)
    k = known.size
    ns = np.asarray(batch.stamp_ns, dtype=np.int64)
    ns_known = ns[known]
    level = np.asarray(batch.level).astype(np.int64)
    reason = Strings.of(batch.reason)
    reason_cols = _reason_columns(batch)
    ttt = np.asarray(batch.time_to_tip, dtype=np.float64)
    result: dict[str, TopicColumns] = {}
    if k:
        edge_names, edge_margin, edge_mpw = _edges(np.asarray(out.edge_margin), np.asarray(out.edge_margin_per_weight))
        pair_codes = _pair_codes(out.margin_min_edge)
        min_edge_name = Strings(pair_codes, _PAIR_NAMES_OR_NONE)
        case = np.asarray(out.contact_case).astype(np.int64)
        cases = np.unique(case)
        case_names = Strings(np.searchsorted(cases, case),
                             tuple(CASE_NAMES.get(int(c), CASE_NAMES[CASE_NONE]) for c in cases.tolist()))
        crit = np.asarray(out.critical_moments)
        cnf = np.asarray(out.critical_normal_forces)
        known_values: dict[str, dict[str, Column]] = {
            "normal_forces": {"normal_force": out.normal_force, "in_contact": np.asarray(out.in_contact, bool),
                              "contact_case": case, "contact_case_name": case_names},
            "universal_moment": {"attitude": out.attitude, "force": out.universal_force,
                                 "moment": out.universal_moment, "moment_gravity": out.moment_gravity,
                                 "moment_inertial": out.moment_inertial, "moment_normal": out.moment_normal,
                                 "moment_joint_torque": out.moment_joint_torque},
            "critical_moments": {"front": crit[:, 0], "rear": crit[:, 1], "left": crit[:, 2], "right": crit[:, 3],
                                 "normal_forces_front": cnf[:, 0], "normal_forces_rear": cnf[:, 1],
                                 "normal_forces_left": cnf[:, 2], "normal_forces_right": cnf[:, 3],
                                 "edge_names": edge_names, "edge_margin": edge_margin,
                                 "edge_margin_per_weight": edge_mpw, "margin_min": out.margin_min,
                                 "margin_min_edge": min_edge_name, "level": level[known],
                                 "reason": reason.take(known)},
            "joint_torques": {"name": Ragged(Strings(np.tile(np.arange(len(settings.joint_names)), k),
                                                     tuple(settings.joint_names)),
                                             np.full(k, len(settings.joint_names), dtype=np.int64)),
                              "position": np.zeros((k, 0)), "velocity": np.zeros((k, 0)),
                              "effort": out.joint_torques},
        }
        p = batch.criteria
        known_values["criteria"] = {
            "force_angle": p.force_angle, "static_margin": p.static_margin, "energy_margin": p.energy_margin,
            "dynamic_margin": p.dynamic_margin, "force_angle_min": p.force_angle_min,
            "static_margin_min": p.static_margin_min, "energy_margin_min": p.energy_margin_min,
            "dynamic_margin_min": p.dynamic_margin_min, "time_to_tip": ttt[known]}
    for key in msgs.OUTPUT_TOPICS:
        if key == msgs.LIMITS_KEY:
            result[key] = _topic(key, np.arange(n), ns, frame_id, _envelope_values(batch))
        elif key == msgs.MARGIN_KEY:
            result[key] = _topic(key, np.arange(n), ns, frame_id,
                                 _margin_values(batch, settings, reason, reason_cols, ttt, terrain_source))
        elif k:
            result[key] = _topic(key, known, ns_known, frame_id, known_values[key])
        else:  # every cycle UNKNOWN: no numeric messages
            result[key] = columns_from_cycles([], [], settings, frame_id)[key]
    return result


def _reason_columns(batch: BatchResult) -> dict[str, Column]:
    """StabilityMargin's reason_code, reason_edge, reason_value of every cycle
    (messages.reason_fields of each cycle's reasons)."""
    rows = [msgs.reason_fields(r) for r in batch.reasons]
    n = len(rows)
    return {"reason_code": np.array([r[0] for r in rows], dtype=np.int64).reshape(n),
            "reason_edge": Strings.of(r[1] for r in rows),
            "reason_value": np.array([r[2] for r in rows], dtype=np.float64).reshape(n)}


def _margin_values(batch: BatchResult, settings: msgs.OutputSettings, reason: Strings,
                   reason_cols: dict[str, Column], ttt: np.ndarray, terrain_source: str) -> dict[str, Column]:
    """messages._margin_values for every cycle (UNKNOWN: NaN margins, min_edge 0, "" names, no
    edges, not tipping, terrain_source "")."""
    n = len(batch)
    out = batch.output
    known = np.asarray(batch.known, dtype=np.intp)
    edge = np.asarray(out.min_edge).astype(np.intp)
    pair_codes = _pair_codes(out.margin_min_edge)
    name_codes = np.where(edge < len(EDGES), edge, len(EDGES) + pair_codes)
    names, em, empw = _edges(np.asarray(out.edge_margin), np.asarray(out.edge_margin_per_weight))
    return {
        "margin": _expand(np.asarray(out.margin, np.float64), known, n, np.nan),
        "margin_per_weight": _expand(np.asarray(out.margin_per_weight, np.float64), known, n, np.nan),
        "margin_min": _expand(np.asarray(out.margin_min, np.float64), known, n, np.nan),
        "margin_min_per_weight": _expand(np.asarray(out.margin_min_per_weight, np.float64), known, n, np.nan),
        "min_edge": _expand(edge.astype(np.int64), known, n, 0),
        "min_edge_name": Strings(_expand(name_codes, known, n, len(_MIN_EDGE_NAMES) - 1), _MIN_EDGE_NAMES),
        "time_to_tip": ttt,
        "level": np.asarray(batch.level).astype(np.int64),
        "reason": reason,
        **reason_cols,
        "criterion": Strings.constant(settings.criterion, n),
        "convention": Strings.constant(settings.convention, n),
        "support": Strings(_expand(_support_codes(out.support), known, n, len(_SUPPORT_NAMES)),
                           _SUPPORT_NAMES + ("",)),
        "edge_names": _expand_ragged(names, known, n),
        "edge_margin": _expand_ragged(em, known, n),
        "edge_margin_per_weight": _expand_ragged(empw, known, n),
        "margin_min_edge": Strings(_expand(pair_codes, known, n, len(PAIR_NAMES)), _PAIR_NAMES_OR_NONE),
        "tipping": _expand(np.asarray(out.tipping, bool), known, n, False),
        "terrain_source": (Strings.of(str(s) for s in batch.terrain_source) if batch.terrain_source is not None
                           else Strings(_expand(np.zeros(known.size, np.intp), known, n, 1), (terrain_source, ""))),
        **_publication_columns(n),
    }
