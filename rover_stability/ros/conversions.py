"""Conversions at the ``stability_monitor`` node's edge: serialized bytes in, serialized bytes out.

* In: the node's subscriptions are raw (``create_subscription(..., raw=True)``: the CDR bytes as
  they arrived); :class:`InputDecoder` decodes them with the column decoder ``evaluate`` uses
  (:class:`rover_stability.bag.fast_decode.StreamDecoder`: decode_topic's templates kept
  across messages), into one-row :class:`~rover_stability.bag.fast_decode.DecodedTopic`
  columns, which ros/pipeline_engine.PipelineEngine.run gives the input stage as they are (the
  joint state's names, positions and velocities; the IMU's and the terrain's values as the rows
  of their compiled steps, bag_io.imu_raw_rows, terrain_rows_of).
* Out: :class:`OutputEncoder` serializes each cycle's messages (the values of
  results/messages.cycle_values, the one mapping evaluate's output columns are made from) with
  the encoder of evaluate's outputs bag (:class:`rover_stability.bag.cdr_columns.StreamEncoder`:
  encode's bytes), and the node publishes the bytes as they are (``Publisher.publish(bytes)``).
  So for the same input messages the node's outputs are evaluate's outputs bag byte for byte.

No computation beyond copying values; nothing here imports rclpy except the Time helpers.
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

from rover_stability.bag.bag_io import INPUT_TOPICS, MAP_TOPICS
from rover_stability.bag.cdr_columns import Leaf, StreamEncoder, layout
from rover_stability.bag.fast_decode import DecodedTopic, StreamDecoder
from rover_stability.bag.typestore import typestore
from rover_stability.pipeline import stamps
from rover_stability.results import messages as outputs

if TYPE_CHECKING:
    from builtin_interfaces.msg import Time
    from rosbags.typesys.store import Typestore

    from rover_stability.results.message_columns import TopicColumns

#: The type name ('pkg/msg/Name') of each output (outputs.OUTPUT_TOPICS key).
OUTPUT_TYPES: dict[str, str] = {key: msgtype for key, (_topic, msgtype) in outputs.OUTPUT_TOPICS.items()}


def output_classes() -> dict[str, type]:
    """The rclpy message class of each output (outputs.OUTPUT_TOPICS key), for the publishers'
    types (the node publishes bytes)."""
    import importlib

    out: dict[str, type] = {}
    for key, msgtype in OUTPUT_TYPES.items():
        package, _, name = msgtype.split("/")
        out[key] = getattr(importlib.import_module(f"{package}.msg"), name)
    return out


def stamp_ns_of(stamp: Time) -> int:
    """builtin_interfaces/Time -> int ns (exact; pipeline/stamps.py)."""
    return stamps.stamp_ns(stamp.sec, stamp.nanosec)


def time_msg(stamp_ns: int) -> Time:
    """int ns -> builtin_interfaces/Time (exact)."""
    from builtin_interfaces.msg import Time

    sec, nanosec = stamps.split_ns(stamp_ns)
    return Time(sec=sec, nanosec=nanosec)


class InputDecoder:
    """The node's input bytes -> one-row DecodedTopic columns, per kind ('joint_states', 'imu',
    'terrain'; types from bag_io.INPUT_TOPICS); the elevation map and the odometry ('grid_map',
    'odometry'; bag_io.MAP_TOPICS, a few per second) as rosbags messages, as evaluate reads them
    (bag_io.read_map_messages)."""

    def __init__(self, store: Typestore | None = None) -> None:
        store = typestore() if store is None else store
        self._store = store
        self._decoders = {kind: StreamDecoder(kind, msgtype, store) for kind, (_topic, msgtype) in INPUT_TOPICS.items()}
        self._map_types = {kind: msgtype for kind, (_topic, msgtype) in MAP_TOPICS.items()}

    def decode(self, kind: str, data: bytes) -> Any:
        """One serialized message of `kind`: a one-row DecodedTopic, or for a map kind the
        rosbags message. Raises ValueError (or rosbags' error) for bytes that are no such message."""
        msgtype = self._map_types.get(kind)
        if msgtype is not None:
            return self._store.deserialize_cdr(bytes(data), msgtype)
        return self._decoders[kind].decode(bytes(data))

    @staticmethod
    def stamp_ns(decoded: Any) -> int:
        """The header stamp (ns) of a one-row DecodedTopic or of a map kind's message."""
        if isinstance(decoded, DecodedTopic):    # its header's two columns (stamp_ns: the n-row form)
            c = decoded.columns
            return stamps.stamp_ns(int(c["header.stamp.sec"][0]), int(c["header.stamp.nanosec"][0]))
        return stamps.stamp_ns(decoded.header.stamp.sec, decoded.header.stamp.nanosec)


#: The header's leaves as StreamEncoder.payload_from's arguments.
_HEADER_LEAVES = {"header.stamp.sec": "sec", "header.stamp.nanosec": "nanosec", "header.frame_id": "frame_id"}


def _leaf_sources(key: str, leaves: Sequence[Leaf]) -> list[str]:
    """For each leaf of output `key` (cdr_columns.layout order) the expression of its value over
    StreamEncoder.payload_from's arguments ``v, sec, nanosec, frame_id`` (v: the message's values
    of MESSAGE_FIELDS[key]): a header part, a field ``v[i]``, a VEC3 field's axis ``v[i][a]``."""
    fields = outputs.MESSAGE_FIELDS[key]
    index = {name: i for i, (name, _kind) in enumerate(fields)}
    sources: list[str] = []
    for leaf in leaves:
        if leaf.path in _HEADER_LEAVES:
            sources.append(_HEADER_LEAVES[leaf.path])
        elif leaf.path in index:
            sources.append(f"v[{index[leaf.path]}]")
        else:
            name, _, axis = leaf.path.rpartition(".")
            if name not in index or fields[index[name]][1] != outputs.VEC3 or axis not in "xyz":
                raise TypeError(f"{key}: leaf {leaf.path} is no field of messages.MESSAGE_FIELDS[{key!r}]")
            sources.append(f"v[{index[name]}][{'xyz'.index(axis)}]")
    if len(sources) != 3 + sum(3 if kind == outputs.VEC3 else 1 for _name, kind in fields):
        raise TypeError(f"{key}: messages.MESSAGE_FIELDS[{key!r}] and the .msg differ")
    return sources


class OutputEncoder:
    """Output messages -> their CDR bytes, with cdr_columns.StreamEncoder (encode's bytes) per
    output (outputs.OUTPUT_TOPICS key). Two inputs: the values of messages.cycle_values (one
    tuple per message: what the node's engine gives today, :meth:`encode_values`), or output
    columns of whole cycles (results/message_columns.py, as evaluate's outputs bag is written:
    :meth:`encode`). Values go to StreamEncoder.payload_from (its sources: the leaves'
    expressions over a message's values and its header, no leaf list per message), columns'
    rows to StreamEncoder.payload."""

    def __init__(self, store: Typestore | None = None) -> None:
        store = typestore() if store is None else store
        self._encoders = {key: StreamEncoder(store, msgtype, sources=_leaf_sources(key, layout(store, msgtype)),
                                             arguments="v, sec, nanosec, frame_id")
                          for key, msgtype in OUTPUT_TYPES.items()}
        self._payload_from = {key: enc.payload_from for key, enc in self._encoders.items()}

    def encode_values(self, messages: Iterable[tuple[str, int, Sequence[Any]]], frame_id: str
                      ) -> list[tuple[str, bytes]]:
        """(key, CDR bytes) of each (key, header stamp ns, values of MESSAGE_FIELDS[key]), in
        the given order (messages.cycle_values: publish order)."""
        out: list[tuple[str, bytes]] = []
        payload_from = self._payload_from
        last, sec, nanosec = None, 0, 0
        for key, stamp_ns, values in messages:
            if stamp_ns != last:                 # a cycle's messages share its stamp
                sec, nanosec = stamps.split_ns(stamp_ns)
                last = stamp_ns
            out.append((key, payload_from[key](values, sec, nanosec, frame_id)))
        return out

    def encode(self, columns: Mapping[str, TopicColumns]) -> list[tuple[str, bytes]]:
        """(OUTPUT_TOPICS key, CDR bytes) of every message of `columns`, in publish order:
        cycle by cycle, each cycle's messages in OUTPUT_TOPICS order (the margin last), as
        evaluate's outputs bag orders them."""
        rows: list[tuple[int, int, str, bytes]] = []
        order = {key: i for i, key in enumerate(outputs.OUTPUT_TOPICS)}
        for key, col in columns.items():
            m = len(col)
            if not m:
                continue
            payloads = self._encoders[key].payloads(col.fields, m)
            cycles: Any = col.cycle.tolist() if m > 1 else [int(col.cycle[0])]
            rows.extend((c, order[key], key, p) for c, p in zip(cycles, payloads))
        if len(rows) > 1:
            rows.sort(key=lambda r: (r[0], r[1]))
        return [(key, payload) for _c, _o, key, payload in rows]

