"""Conversions at the ``stability_monitor`` node's edge: serialized bytes in, serialized bytes out.

* In: the node's subscriptions are raw (``create_subscription(..., raw=True)``: the CDR bytes as
  they arrived); :class:`InputDecoder` decodes them with the column decoder ``evaluate`` uses
  (:class:`rover_stability.bag.fast_decode.StreamDecoder`: decode_topic's templates kept
  across messages), into one-row :class:`~rover_stability.bag.fast_decode.DecodedTopic`
  columns; :func:`rover_stability.bag.bag_io.column_payloads` turns those into the pipeline's
  payloads (the same function as evaluate's InputArrays.payloads).
* Out: :class:`OutputEncoder` serializes each cycle's messages (the values of
  results/messages.cycle_values, the one mapping evaluate's output columns are made from) with
  the encoder of evaluate's outputs bag (:class:`rover_stability.bag.cdr_columns.StreamEncoder`:
  encode's bytes), and the node publishes the bytes as they are (``Publisher.publish(bytes)``).
  So for the same input messages the node's outputs are evaluate's outputs bag byte for byte.

No computation beyond copying values; nothing here imports rclpy except the Time helpers.
"""
from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from rover_stability.bag.bag_io import INPUT_TOPICS, MAP_TOPICS
from rover_stability.bag.cdr_columns import StreamEncoder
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


#: Where a leaf of an output message comes from: the header's sec, nanosec or frame_id, or
#: (index into MESSAGE_FIELDS[key], None for the field itself or the axis of a VEC3 field).
_SEC, _NANOSEC, _FRAME = "sec", "nanosec", "frame_id"
_HEADER_LEAVES = {"header.stamp.sec": _SEC, "header.stamp.nanosec": _NANOSEC, "header.frame_id": _FRAME}


def _leaf_sources(key: str, encoder: StreamEncoder) -> list[Any]:
    """For each leaf of output `key` (the encoder's layout order): where its value comes from."""
    fields = outputs.MESSAGE_FIELDS[key]
    index = {name: i for i, (name, _kind) in enumerate(fields)}
    sources: list[Any] = []
    for leaf in encoder.leaves:
        if leaf.path in _HEADER_LEAVES:
            sources.append(_HEADER_LEAVES[leaf.path])
        elif leaf.path in index:
            sources.append((index[leaf.path], None))
        else:
            name, _, axis = leaf.path.rpartition(".")
            if name not in index or fields[index[name]][1] != outputs.VEC3:
                raise TypeError(f"{key}: leaf {leaf.path} is no field of messages.MESSAGE_FIELDS[{key!r}]")
            sources.append((index[name], "xyz".index(axis)))
    if len(sources) != 3 + sum(3 if kind == outputs.VEC3 else 1 for _name, kind in fields):
        raise TypeError(f"{key}: messages.MESSAGE_FIELDS[{key!r}] and the .msg differ")
    return sources


_SHAPE3 = (3,)


def _vec3(v: Any) -> list[float]:
    """A VEC3 value's x, y, z as numbers (a (3,) array's items, else float of each of three)."""
    return v.tolist() if type(v) is np.ndarray and v.shape == _SHAPE3 else [float(v[0]), float(v[1]), float(v[2])]


def _leaves_function(key: str, sources: list[Any]) -> Callable[..., list[Any]]:
    """leaves(values, sec, nanosec, frame_id) -> the leaf values of output `key` in the
    encoder's layout order (its _leaf_sources: a header part, a field, a VEC3 field's x, y, z
    through _vec3): generated source, one list display, so a message costs no loop over its leaves."""
    items: list[str] = []
    k = 0
    while k < len(sources):
        src = sources[k]
        if isinstance(src, str):
            items.append({_SEC: "sec", _NANOSEC: "nanosec", _FRAME: "frame_id"}[src])
            k += 1
        elif src[1] is None:
            items.append(f"v[{src[0]}]")
            k += 1
        else:                                # a VEC3 field: its three leaves x, y, z in a row
            if [s for s in sources[k:k + 3]] != [(src[0], 0), (src[0], 1), (src[0], 2)]:
                raise TypeError(f"{key}: the axes of field {src[0]} are not x, y, z in a row")
            items.append(f"*_vec3(v[{src[0]}])")
            k += 3
    env: dict[str, Any] = {"_vec3": _vec3}
    source = f"def leaves(v, sec, nanosec, frame_id):\n    return [{', '.join(items)}]\n"
    exec(compile(source, f"<conversions.OutputEncoder {key}>", "exec"), env)  # noqa: S102 - our own source
    return env["leaves"]


class OutputEncoder:
    """Output messages -> their CDR bytes, with cdr_columns.StreamEncoder (encode's bytes) per
    output (outputs.OUTPUT_TOPICS key). Two inputs: the values of messages.cycle_values (one
    tuple per message: what the node's engine gives today, :meth:`encode_values`), or output
    columns of whole cycles (results/message_columns.py, as evaluate's outputs bag is written:
    :meth:`encode`). Either way the leaf values of each message go to StreamEncoder.payload."""

    def __init__(self, store: Typestore | None = None) -> None:
        store = typestore() if store is None else store
        self._encoders = {key: StreamEncoder(store, msgtype) for key, msgtype in OUTPUT_TYPES.items()}
        self._sources = {key: _leaf_sources(key, enc) for key, enc in self._encoders.items()}
        self._leaves = {key: _leaves_function(key, sources) for key, sources in self._sources.items()}

    def encode_values(self, messages: Iterable[tuple[str, int, Sequence[Any]]], frame_id: str
                      ) -> list[tuple[str, bytes]]:
        """(key, CDR bytes) of each (key, header stamp ns, values of MESSAGE_FIELDS[key]), in
        the given order (messages.cycle_values: publish order)."""
        out: list[tuple[str, bytes]] = []
        encoders, leaves = self._encoders, self._leaves
        last, sec, nanosec = None, 0, 0
        for key, stamp_ns, values in messages:
            if stamp_ns != last:                 # a cycle's messages share its stamp
                sec, nanosec = stamps.split_ns(stamp_ns)
                last = stamp_ns
            out.append((key, encoders[key].payload(leaves[key](values, sec, nanosec, frame_id))))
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

