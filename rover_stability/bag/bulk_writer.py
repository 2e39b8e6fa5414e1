"""A rosbag2 bag (version 9, MCAP storage) written in bulk: every message of every topic placed,
indexed and compressed with array operations, from column-wise serialised messages
(bag/cdr_columns.py), instead of one ``Writer.write`` per message.

The bag is what rosbags' Writer (bag_io.open_writer: version 9, MCAP, zstd chunks) writes for
the same messages (test_bulk_writer compares the two on real outputs):

* ``<dir>/metadata.yaml``: the same YAML data (version 9, storage ``mcap``, the one relative
  file ``<dir name>.mcap``, duration and starting time, message counts per topic with name,
  type, serialization format ``cdr``, offered QoS profiles and RIHS01 type hash, no bag-level
  compression, the file's entry, custom data, ``ros_distro``), written by :func:`yaml_text`
  (rosbags dumps it with ruamel, ~0.1 s for such a file);
* ``<dir>/<dir name>.mcap``: profile ``ros2``; one schema per message type (``ros2msg``, the
  definition rosbags generates from the typestore) and one channel per topic (id 1, 2, ... in
  topic order; message encoding ``cdr``; metadata ``offered_qos_profiles`` as rosbags writes
  it), both at the start of the first chunk; the messages in the given order (log time =
  publish time as given, sequence 0) in zstd-compressed chunks of about
  :data:`CHUNK_SIZE` bytes with their CRC, each followed by its message indexes (one per channel
  in the chunk); a ``rosbag2`` metadata record; the summary: schemas, channels, chunk indexes,
  the metadata index, statistics (message counts per channel, start and end time) and the
  summary offsets, so indexed readers (rosbags, the ``mcap`` package) seek through it.

The file is first written under a temporary name in the directory and renamed at the end.
"""
from __future__ import annotations

import json
import os
import re
import struct
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from rover_stability.bag.cdr_columns import EncodedMessages, scatter_rows

if TYPE_CHECKING:
    from rosbags.interfaces import Qos
    from rosbags.typesys.store import Typestore

#: A chunk is closed once its records pass this size (uncompressed), as rosbags does.
CHUNK_SIZE = 1 << 20
#: Threads that compress the chunks (at most; and at most the CPUs this process may use).
COMPRESS_THREADS = 4
#: zstd level of the chunks (rosbags: the library default, 3; level 1 is ~1.6x faster and ~5% larger here).
ZSTD_LEVEL = 1
#: The bag format version (rosbag2 metadata) and the MCAP profile.
BAG_VERSION = 9
PROFILE = "ros2"
LIBRARY = "rover_stability bulk_writer"

_MAGIC = b"\x89MCAP0\r\n"
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
_OP_MESSAGE_INDEX, _OP_CHUNK_INDEX, _OP_STATISTICS, _OP_METADATA = 0x07, 0x08, 0x0B, 0x0C
_OP_METADATA_INDEX, _OP_SUMMARY_OFFSET, _OP_DATA_END = 0x0D, 0x0E, 0x0F
#: A message record before its payload: opcode, record length, channel id, sequence, log time,
#: publish time (little-endian, packed: 31 bytes).
MESSAGE_HEADER = np.dtype([("op", "u1"), ("length", "<u8"), ("channel", "<u2"), ("sequence", "<u4"),
                           ("log_time", "<u8"), ("publish_time", "<u8")])
_NO_TIME = 2**63 - 1     # rosbags' start time of an empty bag or chunk


@dataclass(frozen=True)
class BulkTopic:
    """One topic's messages: topic name, message type, offered QoS (rosbags Qos profiles, for
    the metadata), the serialised messages, their log times (m,) int64 ns, and their order key
    (m,) int64: the bag holds all topics' messages sorted by (order, topic index)."""

    topic: str
    msgtype: str
    offered_qos: Sequence[Qos]
    messages: EncodedMessages
    log_time_ns: np.ndarray
    order: np.ndarray


# --- records -----------------------------------------------------------------------------------
def _string(s: str) -> bytes:
    data = s.encode()
    return struct.pack("<I", len(data)) + data


def _record(op: int, body: bytes) -> bytes:
    return struct.pack("<BQ", op, len(body)) + body


def _map(entries: Mapping[str, str]) -> bytes:
    body = b"".join(_string(k) + _string(v) for k, v in entries.items())
    return struct.pack("<I", len(body)) + body


def qos_dicts(profiles: Sequence[Qos]) -> list[dict[str, Any]]:
    """The offered QoS profiles as rosbag2 v9 metadata records them (rosbags' own dump_qos_v9)."""
    from rosbags.rosbag2.metadata import dump_qos_v9

    return cast("list[dict[str, Any]]", dump_qos_v9(list(profiles)))


#: Plain (unquoted) YAML scalars: a name-like string that no YAML 1.1 or 1.2 resolver reads as
#: anything but a string; every other string is written double-quoted (JSON escapes).
_PLAIN = re.compile(r"[A-Za-z_/][A-Za-z0-9_./+-]*")
_RESERVED = frozenset(("true", "false", "yes", "no", "on", "off", "null", "y", "n"))


def _scalar(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    text = str(value)
    if _PLAIN.fullmatch(text) and text.lower() not in _RESERVED:
        return text
    return json.dumps(text)


def _inline(value: Any) -> str:
    """A scalar, or an empty dict or list, on one line."""
    if isinstance(value, dict):
        return "{}"
    if isinstance(value, list):
        return "[]"
    return _scalar(value)


def _yaml_lines(data: Any, indent: str, out: list[str], first: str = "") -> None:
    """Block-style YAML of dicts (keys sorted, as rosbags' and PyYAML's dumpers write them),
    lists and scalars, one line per scalar; `first` replaces `indent` on the first line (a
    list item's "- ")."""
    if isinstance(data, dict) and data:
        for k, key in enumerate(sorted(data)):
            value = data[key]
            head = (first if k == 0 and first else indent) + f"{_scalar(key)}:"
            if isinstance(value, (dict, list)) and value:
                out.append(head)
                _yaml_lines(value, indent + ("  " if isinstance(value, dict) else ""), out)
            else:
                out.append(f"{head} {_inline(value)}")
    elif isinstance(data, list) and data:
        for k, item in enumerate(data):
            dash = (first if k == 0 and first else indent) + "- "
            if isinstance(item, (dict, list)) and item:
                _yaml_lines(item, indent + "  ", out, first=dash)
            else:
                out.append(dash + _inline(item))
    else:
        out.append((first or indent) + _inline(data))


def yaml_text(data: Any) -> str:
    """`data` (dicts, lists, str, int, bool, None) as block-style YAML, what rosbags' ruamel
    dumper writes for rosbag2 metadata, ~100x faster (test_outputs_bag checks both). Not
    PyYAML's dumper: it leaves YAML 1.2 numbers such as "1e3" unquoted, which ruamel (rosbags'
    reader of metadata.yaml) then reads as floats."""
    out: list[str] = []
    _yaml_lines(data, "", out)
    return "\n".join(out) + "\n"


def _schema(store: Typestore, msgtype: str) -> tuple[str, str, str]:
    """(encoding, definition, RIHS01 hash) of a type, as rosbags' Writer.add_connection makes them."""
    msgdef, _ = store.generate_msgdef(msgtype, ros_version=2)
    encoding = "ros2idl" if msgdef.startswith("=" * 80 + "\nIDL: ") else "ros2msg"
    return encoding, msgdef, store.hash_rihs01(msgtype)


# --- indexes, summary and metadata (shared with bag/reindex.py) ---------------------------------
def message_index_records(channels: np.ndarray, log_time_ns: np.ndarray, offsets: np.ndarray,
                          offset: int) -> tuple[bytes, list[tuple[int, int]]]:
    """The message index records of one chunk, one per channel in the order of its first
    message in the chunk (as rosbags writes them), from its messages' channel ids (m,), log times
    (m,) ns and record offsets (m,) in the uncompressed chunk; `offset`: the file offset of the
    first index. Returns (the records, [(channel id, file offset of its index)])."""
    parts: list[bytes] = []
    index_offsets: list[tuple[int, int]] = []
    present, first_at = np.unique(channels, return_index=True)
    for cid in present[np.argsort(first_at)].tolist():
        sel = channels == cid
        pairs = np.empty((int(sel.sum()), 2), dtype="<u8")
        pairs[:, 0], pairs[:, 1] = log_time_ns[sel], offsets[sel]
        rec = _record(_OP_MESSAGE_INDEX, struct.pack("<HI", cid, pairs.nbytes) + pairs.tobytes())
        index_offsets.append((cid, offset))
        parts.append(rec)
        offset += len(rec)
    return b"".join(parts), index_offsets


def chunk_index_record(start_time: int, end_time: int, chunk_start: int, chunk_length: int,
                       index_offsets: Sequence[tuple[int, int]], index_length: int, compression: str,
                       compressed_size: int, uncompressed_size: int) -> bytes:
    """The chunk index record of a chunk (file offsets and lengths in bytes, times in ns)."""
    offsets_map = b"".join(struct.pack("<HQ", cid, off) for cid, off in index_offsets)
    return _record(_OP_CHUNK_INDEX, struct.pack("<QQQQ", start_time, end_time, chunk_start, chunk_length)
                   + struct.pack("<I", len(offsets_map)) + offsets_map
                   + struct.pack("<Q", index_length) + _string(compression)
                   + struct.pack("<QQ", compressed_size, uncompressed_size))


def closing_records(offset: int, info: Mapping[str, Any], schema_records: Sequence[bytes],
                    channel_records: Sequence[bytes], chunk_indexes: Sequence[bytes],
                    channel_counts: Sequence[tuple[int, int]], start: int, end: int) -> bytes:
    """What follows the last chunk of a rosbag2 MCAP file at file offset `offset`: the
    ``rosbag2`` metadata record (`info`, the bag information of :func:`bag_info`), the data end,
    the summary (schemas, channels, chunk indexes, the metadata index, statistics: the message
    count per (channel id, count), start and end time in ns; the summary offsets), the footer
    and the closing magic."""
    parts: list[bytes] = []
    metadata_start = offset
    meta = _record(_OP_METADATA, _string("rosbag2") + _map({"serialized_metadata": yaml_text(info).strip()}))
    data_end = _record(_OP_DATA_END, struct.pack("<I", 0))
    parts += [meta, data_end]
    metadata_end = metadata_start + len(meta)
    schema_start = metadata_end + len(data_end)
    channel_start = schema_start + sum(len(r) for r in schema_records)
    chunk_index_start = channel_start + sum(len(r) for r in channel_records)
    metadata_index_start = chunk_index_start + sum(len(r) for r in chunk_indexes)
    metadata_index = _record(_OP_METADATA_INDEX, struct.pack("<QQ", metadata_start, metadata_end - metadata_start)
                             + _string("rosbag2"))
    statistics_start = metadata_index_start + len(metadata_index)
    n = sum(m for _, m in channel_counts)
    per_channel = b"".join(struct.pack("<HQ", cid, m) for cid, m in channel_counts)
    statistics = _record(_OP_STATISTICS, struct.pack("<QHIIII", n, len(schema_records), len(channel_records), 0, 1,
                                                     len(chunk_indexes))
                         + struct.pack("<QQ", start, end) + struct.pack("<I", len(per_channel)) + per_channel)
    summary_offset_start = statistics_start + len(statistics)
    groups = [(_OP_SCHEMA, schema_start, channel_start), (_OP_CHANNEL, channel_start, chunk_index_start),
              (_OP_CHUNK_INDEX, chunk_index_start, metadata_index_start),
              (_OP_METADATA_INDEX, metadata_index_start, statistics_start),
              (_OP_STATISTICS, statistics_start, summary_offset_start)]
    summary_offsets = [_record(_OP_SUMMARY_OFFSET, struct.pack("<BQQ", op, a, b - a)) for op, a, b in groups if b > a]
    footer = _record(_OP_FOOTER, struct.pack("<QQI", schema_start, summary_offset_start, 0))
    parts += [*schema_records, *channel_records, *chunk_indexes, metadata_index, statistics, *summary_offsets,
              footer, _MAGIC]
    return b"".join(parts)


@dataclass(frozen=True)
class TopicInfo:
    """A topic of the bag information: name, type, offered QoS (as rosbag2 v9 metadata records
    them: :func:`qos_dicts`), RIHS01 type hash, message count."""

    topic: str
    msgtype: str
    offered_qos: list[dict[str, Any]]
    type_hash: str
    count: int


def bag_info(file_name: str, topics: Sequence[TopicInfo], start: int, end: int,
             custom_data: Mapping[str, str] | None = None) -> dict[str, Any]:
    """The rosbag2 version-9 bag information of a one-file MCAP bag, as rosbags' Writer writes it
    (metadata.yaml's ``rosbag2_bagfile_information`` and the file's metadata record); start and
    end: the first and last log time (ns; an empty bag: start _NO_TIME, end 0)."""
    n = sum(t.count for t in topics)
    duration = max(0, end - start)
    return {
        "version": BAG_VERSION, "storage_identifier": "mcap", "relative_file_paths": [file_name],
        "duration": {"nanoseconds": duration}, "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": n,
        "topics_with_message_count": [
            {"topic_metadata": {"name": t.topic, "type": t.msgtype, "serialization_format": "cdr",
                                "offered_qos_profiles": t.offered_qos, "type_description_hash": t.type_hash},
             "message_count": t.count} for t in topics],
        "compression_format": "", "compression_mode": "",
        "files": [{"path": file_name, "starting_time": {"nanoseconds_since_epoch": start},
                   "duration": {"nanoseconds": duration}, "message_count": n}],
        "custom_data": dict(custom_data) if custom_data else None,
        "ros_distro": "rosbags",
    }


def write_metadata_yaml(bag: Path, info: Mapping[str, Any]) -> Path:
    """Write `bag`/metadata.yaml with the bag information `info` (through a temporary file, then
    renamed). Returns its path."""
    meta = Path(bag) / "metadata.yaml"
    tmp = Path(bag) / ".metadata.yaml.tmp"
    tmp.write_text(yaml_text({"rosbag2_bagfile_information": dict(info)}), encoding="utf-8")
    os.replace(tmp, meta)
    return meta


# --- the bag -----------------------------------------------------------------------------------
def _chunk_bounds(sizes: np.ndarray, prefix: int) -> list[tuple[int, int]]:
    """[a, b) message ranges of the chunks: a chunk ends after the record that takes it past
    CHUNK_SIZE (the first chunk starts with `prefix` bytes of schemas and channels)."""
    cum = np.cumsum(sizes)
    bounds: list[tuple[int, int]] = []
    a, base = 0, -prefix
    n = sizes.shape[0]
    while a < n:
        b = int(np.searchsorted(cum, base + CHUNK_SIZE, side="right")) + 1
        b = min(max(b, a + 1), n)
        bounds.append((a, b))
        base = int(cum[b - 1])
        a = b
    return bounds


def _compress_all(raws: Sequence[Any], zstd: Any) -> list[bytes]:
    """zstd (ZSTD_LEVEL) of each chunk; several chunks on up to COMPRESS_THREADS threads (zstd
    releases the GIL: ~1.6x faster on 2 cores for case04_test3's 8 chunks). Same bytes either way."""
    if len(raws) < 2:
        return [zstd.compress(r, ZSTD_LEVEL) for r in raws]
    from concurrent.futures import ThreadPoolExecutor

    threads = min(COMPRESS_THREADS, len(raws), len(os.sched_getaffinity(0)))
    with ThreadPoolExecutor(max_workers=threads) as pool:
        return list(pool.map(lambda r: zstd.compress(r, ZSTD_LEVEL), raws))


def write_bulk_bag(path: Path, topics: Sequence[BulkTopic], store: Typestore,
                   custom_data: Mapping[str, str] | None = None) -> dict[str, int]:
    """Write the bag directory `path` (must not exist; see the module docstring). Returns the
    message count per topic name."""
    from backports import zstd

    path = Path(path)
    path.mkdir(mode=0o755, parents=True)
    name = f"{path.name}.mcap"
    # schemas and channels, in topic order (as Writer.add_connection adds them)
    schema_ids: dict[str, int] = {}
    schema_records: list[bytes] = []
    channel_records: list[bytes] = []
    prefix_parts: list[bytes] = []
    hashes: list[str] = []
    qos_text: list[str] = []
    for cid, t in enumerate(topics, start=1):
        encoding, msgdef, digest = _schema(store, t.msgtype)
        hashes.append(digest)
        if t.msgtype not in schema_ids:
            schema_ids[t.msgtype] = len(schema_ids) + 1
            rec = _record(_OP_SCHEMA, struct.pack("<H", schema_ids[t.msgtype]) + _string(t.msgtype)
                          + _string(encoding) + _string(msgdef))
            schema_records.append(rec)
            prefix_parts.append(rec)
        qos_text.append(yaml_text(qos_dicts(t.offered_qos)).strip())
        rec = _record(_OP_CHANNEL, struct.pack("<HH", cid, schema_ids[t.msgtype]) + _string(t.topic) + _string("cdr")
                      + _map({"offered_qos_profiles": qos_text[-1]}))
        channel_records.append(rec)
        prefix_parts.append(rec)
    prefix = b"".join(prefix_parts)

    # every message, in order
    counts = [len(t.messages) for t in topics]
    for t, m in zip(topics, counts):
        if t.log_time_ns.shape != (m,) or t.order.shape != (m,):
            raise ValueError(f"{t.topic}: log times / order keys do not match its {m} messages")
    topic_of = np.repeat(np.arange(len(topics)), counts)
    order_key = np.concatenate([np.asarray(t.order, np.int64) for t in topics]) if topics else np.zeros(0, np.int64)
    order = np.lexsort((topic_of, order_key))                 # global position -> message (topic-major)
    log = np.concatenate([np.asarray(t.log_time_ns, np.int64) for t in topics])[order] if topics else order
    payload = np.concatenate([t.messages.lengths for t in topics])[order] if topics else order
    sizes = MESSAGE_HEADER.itemsize + payload
    n = int(order.shape[0])
    bounds = _chunk_bounds(sizes, len(prefix)) if n else [(0, 0)]
    # the records of all chunks in one buffer (chunk 0 starts with the prefix)
    rec_start = np.cumsum(sizes) - sizes + len(prefix)
    total = len(prefix) + int(sizes.sum())
    buf = np.zeros(total, dtype=np.uint8)
    buf[:len(prefix)] = np.frombuffer(prefix, dtype=np.uint8)
    position = np.empty(n, dtype=np.int64)                   # message (topic-major) -> its record start
    position[order] = rec_start
    first = 0
    for cid, (t, m) in enumerate(zip(topics, counts), start=1):   # topic by topic: equally spaced runs
        at = position[first:first + m]
        headers = np.zeros(m, dtype=MESSAGE_HEADER)
        headers["op"] = _OP_MESSAGE
        headers["length"] = MESSAGE_HEADER.itemsize - 9 + t.messages.lengths
        headers["channel"] = cid
        headers["log_time"] = headers["publish_time"] = t.log_time_ns
        scatter_rows(buf, at, headers.view(np.uint8).reshape(m, MESSAGE_HEADER.itemsize))
        t.messages.write_into(buf, at + MESSAGE_HEADER.itemsize)
        first += m

    # chunks, each with its message indexes
    parts: list[bytes] = [_MAGIC, _record(_OP_HEADER, _string(PROFILE) + _string(LIBRARY))]
    offset = sum(len(p) for p in parts)
    chunk_indexes: list[bytes] = []
    channel_of = topic_of[order] + 1
    spans = [(0 if c == 0 else int(rec_start[a]), int(rec_start[b - 1] + sizes[b - 1]) if b > a else len(prefix))
             for c, (a, b) in enumerate(bounds)]
    packed = _compress_all([buf[lo:hi].data for lo, hi in spans], zstd)
    for (a, b), (lo, hi), compressed in zip(bounds, spans, packed):
        raw = buf[lo:hi].data
        start_time = int(log[a:b].min()) if b > a else _NO_TIME
        end_time = int(log[a:b].max()) if b > a else 0
        body = (struct.pack("<QQQI", start_time, end_time, hi - lo, zlib.crc32(raw)) + _string("zstd")
                + struct.pack("<Q", len(compressed)))
        chunk = struct.pack("<BQ", _OP_CHUNK, len(body) + len(compressed)) + body
        chunk_start = offset
        parts += [chunk, compressed]
        offset += len(chunk) + len(compressed)
        chunk_end = offset
        indexes, index_offsets = message_index_records(channel_of[a:b], log[a:b], rec_start[a:b] - lo, offset)
        parts.append(indexes)
        offset += len(indexes)
        chunk_indexes.append(chunk_index_record(start_time, end_time, chunk_start, chunk_end - chunk_start,
                                                index_offsets, offset - chunk_end, "zstd", len(compressed), hi - lo))

    # the metadata record, the summary and metadata.yaml (the same bag information)
    start = int(log.min()) if n else _NO_TIME
    end = int(log.max()) if n else 0
    info = bag_info(name, [TopicInfo(t.topic, t.msgtype, qos_dicts(t.offered_qos), h, m)
                           for t, m, h in zip(topics, counts, hashes)], start, end, custom_data)
    parts.append(closing_records(offset, info, schema_records, channel_records, chunk_indexes,
                                 list(enumerate(counts, start=1)), start, end))

    tmp = path / f".{name}.tmp"
    with tmp.open("xb") as f:
        f.write(b"".join(parts))
    os.replace(tmp, path / name)
    write_metadata_yaml(path, info)
    return {t.topic: m for t, m in zip(topics, counts)}
