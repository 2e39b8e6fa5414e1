"""Conversions at the ``stability_monitor`` node's edge: serialized bytes in, serialized bytes out.

* In: the node's subscriptions are raw (``create_subscription(..., raw=True)``: the CDR bytes as
  they arrived); :class:`InputDecoder` decodes them with the column decoder ``evaluate`` uses
  (:class:`rover_stability.bag.fast_decode.StreamDecoder`: decode_topic's templates kept
  across messages), into one-row :class:`~rover_stability.bag.fast_decode.DecodedTopic`
  columns; :func:`rover_stability.bag.bag_io.column_payloads` turns those into the pipeline's
  payloads (the same function as evaluate's InputArrays.payloads).
* Out: :class:`OutputEncoder` serializes the output columns of the cycles (results/
  message_columns.py, the columns evaluate's outputs bag is written from) with the encoder of
  that bag (:class:`rover_stability.bag.cdr_columns.StreamEncoder`: encode's bytes), and the
  node publishes the bytes as they are (``Publisher.publish(bytes)``). So for the same input
  messages the node's outputs are evaluate's outputs bag byte for byte.

No computation beyond copying values; nothing here imports rclpy except the Time helpers.
"""
from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from rover_stability.bag.bag_io import INPUT_TOPICS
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
    'terrain'; types from bag_io.INPUT_TOPICS)."""

    def __init__(self, store: Typestore | None = None) -> None:
        store = typestore() if store is None else store
        self._decoders = {kind: StreamDecoder(kind, msgtype, store) for kind, (_topic, msgtype) in INPUT_TOPICS.items()}

    def decode(self, kind: str, data: bytes) -> DecodedTopic:
        """One serialized message of `kind`. Raises ValueError (or rosbags' error) for bytes
        that are no such message."""
        return self._decoders[kind].decode(bytes(data))

    @staticmethod
    def stamp_ns(decoded: DecodedTopic) -> int:
        """The header stamp (ns) of a one-row DecodedTopic."""
        return int(decoded.stamp_ns[0])


class OutputEncoder:
    """Output columns (outputs.OUTPUT_TOPICS key -> TopicColumns) -> serialized messages, in
    publish order: cycle by cycle, each cycle's messages in OUTPUT_TOPICS order (the margin
    last), as evaluate's outputs bag orders them."""

    def __init__(self, store: Typestore | None = None) -> None:
        store = typestore() if store is None else store
        self._encoders = {key: StreamEncoder(store, msgtype) for key, msgtype in OUTPUT_TYPES.items()}

    def encode(self, columns: Mapping[str, TopicColumns]) -> list[tuple[str, bytes]]:
        """(OUTPUT_TOPICS key, CDR bytes) of every message of `columns`, in publish order."""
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

