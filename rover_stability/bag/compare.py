"""Compare the decoded messages of two bags topic by topic (e.g. a replay recording against
evaluate's outputs bag). Messages are matched per topic in (header stamp, bag) order. The
publication fields of the state topics (results/messages.PUBLICATION_FIELDS: sequence, session
id, auth code) belong to a publisher's activation, not to the results, and are not compared."""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np

from rover_stability.bag.bag_io import open_reader
from rover_stability.bag.typestore import typestore
from rover_stability.pipeline.stamps import stamp_ns
from rover_stability.results.messages import PUBLICATION_FIELDS

_NOT_COMPARED = frozenset(name for name, _ in PUBLICATION_FIELDS)


def decoded_messages(bag: Path, topics: list[str] | None = None) -> dict[str, list[tuple[int, Any]]]:
    """topic -> [(header stamp ns, decoded rosbags message)] sorted by stamp (stable), of every
    topic or of `topics` (each message must start with a header)."""
    store = typestore()
    out: dict[str, list[tuple[int, Any]]] = {}
    reader = open_reader(bag)
    try:
        wanted = [c for c in reader.connections if topics is None or c.topic in topics]
        for conn, _t, data in reader.messages(connections=wanted):
            msg: Any = store.deserialize_cdr(data, conn.msgtype)
            out.setdefault(conn.topic, []).append((stamp_ns(msg.header.stamp.sec, msg.header.stamp.nanosec), msg))
    finally:
        reader.close()
    for items in out.values():
        items.sort(key=lambda item: item[0])
    return out


def _difference(a: Any, b: Any, where: str) -> float:
    """Largest absolute difference of the numeric leaves; inf where the structure, a
    non-numeric value or the NaN pattern differs."""
    if dataclasses.is_dataclass(a):
        if type(a).__name__ != type(b).__name__:
            return math.inf
        return max([_difference(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")
                    for f in dataclasses.fields(a)
                    if not str(f.type).startswith("ClassVar") and f.name not in _NOT_COMPARED] or [0.0])
    if isinstance(a, (np.ndarray, float)) and not isinstance(a, bool):
        x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        if x.shape != y.shape or not np.array_equal(np.isnan(x), np.isnan(y)):
            return math.inf
        finite = ~np.isnan(x)
        if not finite.any():
            return 0.0
        same_inf = np.isinf(x) & (x == y)
        d = np.abs(x[finite & ~same_inf] - y[finite & ~same_inf])
        return float(d.max()) if d.size else 0.0
    if isinstance(a, list):
        return 0.0 if a == b else math.inf
    return 0.0 if a == b else math.inf


def max_differences(a: Path, b: Path, topics: list[str] | None = None) -> dict[str, float]:
    """topic -> largest absolute difference between the two bags' messages (inf when the
    topic is missing from one, the counts or stamps differ, or a non-numeric field differs)."""
    ma, mb = decoded_messages(a, topics), decoded_messages(b, topics)
    names = sorted(set(ma) | set(mb)) if topics is None else topics
    out: dict[str, float] = {}
    for topic in names:
        xa, xb = ma.get(topic, []), mb.get(topic, [])
        if len(xa) != len(xb) or [s for s, _ in xa] != [s for s, _ in xb]:
            out[topic] = math.inf
            continue
        out[topic] = max([_difference(x, y, topic) for (_, x), (_, y) in zip(xa, xb)] or [0.0])
    return out
