"""Recover a rosbag2 MCAP bag whose writer died: ``rover-stability reindex BAG``.

A recording (bag/recorder.py) writes ``BAG/BAG.mcap`` from the start, a complete MCAP chunk at
least every 0.5 s, and metadata.yaml only at its end. After a crash (SIGKILL, power loss) the
file ends inside a record, usually the chunk being written, and has no summary or footer, and
there is no metadata.yaml: rosbags' Reader and AnyReader refuse such a bag. :func:`reindex` does
what ``ros2 bag reindex`` does for it and repairs the file:

1. :func:`scan_mcap`, a recovery scan of the top-level records from the file's start: every
   record that lies wholly in the file is kept; a chunk only when it decompresses to its
   recorded size (and CRC, when the writer gave one) and its records parse; the scan ends at the
   first record cut by the end of the file, or at the data end of a complete file. Schemas and
   channels (in chunks or not) give the topics, their types and the QoS offered (the channels'
   ``offered_qos_profiles`` metadata), the messages their counts and log times.
2. A file without its footer is rewritten (into a temporary file, then renamed over it): its
   header and every kept record unchanged, each chunk followed by message indexes rebuilt from
   its messages, then the rosbag2 metadata record, the summary (schemas, channels, chunk
   indexes, statistics) and the footer, by bag/bulk_writer.py's builders; the bytes after the
   last complete record are dropped (counted in the report). A complete file is left as is.
3. metadata.yaml: rosbag2 version 9 as rosbags' Writer writes it (bulk_writer.bag_info): topics
   in channel order with type, serialization format, offered QoS, RIHS01 type hash and message
   count; start and duration from the log times; custom_data of the file's own rosbag2 metadata
   record when it has one, else ``rover_stability.recording_status`` = ``recovered by reindex
   (...)``. An existing metadata.yaml is replaced.

Afterwards the bag reads like any other (rosbags' AnyReader, the ``mcap`` package's indexed
reader, ``rover-stability report``). Only chunked files (what rosbags and rosbag2 write) are
fully indexed; messages outside chunks are kept and counted but get no index.
"""
from __future__ import annotations

import mmap
import os
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rover_stability.bag import bulk_writer as bw
from rover_stability.bag.bag_io import BagError
from rover_stability.bag.recorder import STATUS_KEY

_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
_OP_MESSAGE_INDEX, _OP_METADATA, _OP_DATA_END = 0x07, 0x0C, 0x0F
#: Records that belong to the summary section: a data section never holds them.
_SUMMARY_OPS = frozenset((0x08, 0x0A, 0x0B, 0x0D, 0x0E))
_MAGIC = b"\x89MCAP0\r\n"
_FOOTER_SIZE = 9 + 20 + len(_MAGIC)


class _Cut(Exception):
    """A record that does not lie wholly in the file or does not parse: the scan ends before it."""


@dataclass(frozen=True)
class ScannedChunk:
    """A complete chunk: its record's file span [start, end), compression and sizes, its time
    range (ns), and its messages: channel ids (m,), log times (m,) ns, record offsets (m,) in
    the uncompressed chunk."""

    start: int
    end: int
    start_time: int
    end_time: int
    compression: str
    compressed_size: int
    uncompressed_size: int
    channels: np.ndarray
    log_time_ns: np.ndarray
    offsets: np.ndarray


@dataclass(frozen=True)
class ScannedChannel:
    """A channel: id, topic, schema id, message encoding, metadata, and its record's bytes."""

    id: int
    topic: str
    schema_id: int
    encoding: str
    metadata: dict[str, str]
    record: bytes


@dataclass
class McapScan:
    """What :func:`scan_mcap` found. `kept`: the top-level records to keep, in file order, as
    (start, end) file spans, each a chunk (`chunks`, same order) or another record;
    `valid_end`: the end of the last complete record (or of the data end record); `complete`:
    the file has its data end, summary and footer; `rosbag2_info`: the bag information of its
    rosbag2 metadata record (a closed bag), else None."""

    path: Path
    size: int
    header_end: int
    schemas: dict[int, tuple[str, str, bytes]] = field(default_factory=dict)  # id -> (type, encoding, record)
    channels: dict[int, ScannedChannel] = field(default_factory=dict)
    kept: list[tuple[int, int, bool]] = field(default_factory=list)   # (start, end, is a chunk)
    chunks: list[ScannedChunk] = field(default_factory=list)
    loose_messages: list[tuple[int, int]] = field(default_factory=list)  # (channel id, log time) outside chunks
    valid_end: int = 0
    complete: bool = False
    rosbag2_info: dict[str, Any] | None = None

    def counts(self) -> dict[int, int]:
        """channel id -> messages (every channel, 0 for one without messages)."""
        out = dict.fromkeys(self.channels, 0)
        for c in self.chunks:
            ids, n = np.unique(c.channels, return_counts=True)
            for cid, m in zip(ids.tolist(), n.tolist()):
                out[cid] = out.get(cid, 0) + m
        for cid, _ in self.loose_messages:
            out[cid] = out.get(cid, 0) + 1
        return out

    def time_range(self) -> tuple[int, int]:
        """(first, last) log time in ns; (bulk_writer's empty start, 0) without messages."""
        times = [t for c in self.chunks if c.log_time_ns.size for t in (int(c.log_time_ns.min()),
                                                                          int(c.log_time_ns.max()))]
        times += [t for _, t in self.loose_messages]
        return (min(times), max(times)) if times else (bw._NO_TIME, 0)


def _string(buf: Any, pos: int, end: int) -> tuple[str, int]:
    if pos + 4 > end:
        raise _Cut
    (n,) = struct.unpack_from("<I", buf, pos)
    if pos + 4 + n > end:
        raise _Cut
    return bytes(buf[pos + 4:pos + 4 + n]).decode(), pos + 4 + n


def _string_map(buf: Any, pos: int, end: int) -> tuple[dict[str, str], int]:
    if pos + 4 > end:
        raise _Cut
    (n,) = struct.unpack_from("<I", buf, pos)
    stop = pos + 4 + n
    if stop > end:
        raise _Cut
    out: dict[str, str] = {}
    pos += 4
    while pos < stop:
        key, pos = _string(buf, pos, stop)
        out[key], pos = _string(buf, pos, stop)
    return out, stop


def _schema(buf: Any, body: int, end: int) -> tuple[int, tuple[str, str]]:
    (sid,) = struct.unpack_from("<H", buf, body)
    name, pos = _string(buf, body + 2, end)
    encoding, _ = _string(buf, pos, end)
    return sid, (name, encoding)


def _channel(buf: Any, start: int, body: int, end: int) -> ScannedChannel:
    cid, schema_id = struct.unpack_from("<HH", buf, body)
    topic, pos = _string(buf, body + 4, end)
    encoding, pos = _string(buf, pos, end)
    metadata, _ = _string_map(buf, pos, end)
    return ScannedChannel(cid, topic, schema_id, encoding, metadata, bytes(buf[start:end]))


def _decompress(data: bytes, compression: str) -> bytes:
    if compression == "":
        return data
    if compression == "zstd":
        from backports import zstd

        try:
            return bytes(zstd.decompress(data))
        except zstd.ZstdError as exc:  # a chunk written in part
            raise _Cut from exc
    if compression == "lz4":
        try:
            import lz4.frame
        except ImportError as exc:
            raise BagError(f"an lz4-compressed chunk needs the lz4 package: {exc}") from None
        try:
            return bytes(lz4.frame.decompress(data))
        except RuntimeError as exc:
            raise _Cut from exc
    raise BagError(f"unknown chunk compression {compression!r}")


def _records(buf: Any, pos: int, end: int) -> list[tuple[int, int, int, int]]:
    """(opcode, record start, body start, record end) of the records in buf[pos:end]."""
    out = []
    while pos < end:
        if pos + 9 > end:
            raise _Cut
        op, length = struct.unpack_from("<BQ", buf, pos)
        stop = pos + 9 + length
        if stop > end:
            raise _Cut
        out.append((op, pos, pos + 9, stop))
        pos = stop
    return out


def _chunk(buf: Any, start: int, body: int, end: int, scan: McapScan) -> ScannedChunk:
    """Check and parse one chunk record; its schemas and channels go into `scan`."""
    if body + 28 > end:
        raise _Cut
    start_time, end_time, size, crc = struct.unpack_from("<QQQI", buf, body)
    compression, pos = _string(buf, body + 28, end)
    if pos + 8 > end:
        raise _Cut
    (csize,) = struct.unpack_from("<Q", buf, pos)
    if pos + 8 + csize != end:
        raise _Cut
    raw = _decompress(bytes(buf[pos + 8:end]), compression)
    if len(raw) != size or (crc and zlib.crc32(raw) != crc):
        raise _Cut
    channels: list[int] = []
    times: list[int] = []
    offsets: list[int] = []
    for op, rstart, rbody, rend in _records(raw, 0, len(raw)):
        if op == _OP_MESSAGE:
            if rend - rbody < 22:
                raise _Cut
            cid, _seq, log_time = struct.unpack_from("<HIQ", raw, rbody)
            channels.append(cid)
            times.append(log_time)
            offsets.append(rstart)
        elif op == _OP_SCHEMA:
            sid, (name, enc) = _schema(raw, rbody, rend)
            scan.schemas[sid] = (name, enc, raw[rstart:rend])
        elif op == _OP_CHANNEL:
            ch = _channel(raw, rstart, rbody, rend)
            scan.channels[ch.id] = ch
    return ScannedChunk(start, end, start_time, end_time, compression, csize, size,
                        np.array(channels, dtype=np.uint16), np.array(times, dtype=np.uint64),
                        np.array(offsets, dtype=np.uint64))


def scan_mcap(path: Path) -> McapScan:
    """The recovery scan of an MCAP file (see the module docstring). BagError when the file is
    not an MCAP file (magic, header)."""
    path = Path(path)
    with path.open("rb") as f:
        size = os.fstat(f.fileno()).st_size
        if size < len(_MAGIC) + 9:
            raise BagError(f"{path}: {size} bytes, too short for an MCAP file (magic and header)")
        with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as buf:
            return _scan(buf, size, path)


def _scan(buf: Any, size: int, path: Path) -> McapScan:
    if bytes(buf[:len(_MAGIC)]) != _MAGIC:
        raise BagError(f"{path}: not an MCAP file (no MCAP magic at its start)")
    op, length = struct.unpack_from("<BQ", buf, len(_MAGIC))
    header_end = len(_MAGIC) + 9 + length
    if op != _OP_HEADER or header_end > size:
        raise BagError(f"{path}: no complete MCAP header record at its start")
    scan = McapScan(path=path, size=size, header_end=header_end)
    pos = header_end
    while pos + 9 <= size:
        op, length = struct.unpack_from("<BQ", buf, pos)
        body, end = pos + 9, pos + 9 + length
        if end > size or op in _SUMMARY_OPS or op in (_OP_HEADER, _OP_FOOTER):
            break
        try:
            if op == _OP_CHUNK:
                scan.chunks.append(_chunk(buf, pos, body, end, scan))
                scan.kept.append((pos, end, True))
            elif op == _OP_DATA_END:
                pos = end
                scan.complete = _has_footer(buf, size, end)
                break
            elif op == _OP_METADATA:
                name, mpos = _string(buf, body, end)
                entries, _ = _string_map(buf, mpos, end)
                if name == "rosbag2":   # rebuilt at the end; a closed bag's own information
                    scan.rosbag2_info = _parse_info(entries.get("serialized_metadata", ""))
                else:
                    scan.kept.append((pos, end, False))
            elif op != _OP_MESSAGE_INDEX:   # message indexes are rebuilt from the chunks
                if op == _OP_SCHEMA:
                    sid, (name, enc) = _schema(buf, body, end)
                    scan.schemas[sid] = (name, enc, bytes(buf[pos:end]))
                elif op == _OP_CHANNEL:
                    ch = _channel(buf, pos, body, end)
                    scan.channels[ch.id] = ch
                elif op == _OP_MESSAGE:
                    if length < 22:
                        raise _Cut
                    cid, _seq, log_time = struct.unpack_from("<HIQ", buf, body)
                    scan.loose_messages.append((cid, log_time))
                scan.kept.append((pos, end, False))
        except (_Cut, struct.error, UnicodeDecodeError):
            break
        pos = end
    scan.valid_end = pos
    return scan


def _has_footer(buf: Any, size: int, data_end: int) -> bool:
    """The file ends with a footer record and the magic, after `data_end`."""
    if size - data_end < _FOOTER_SIZE or bytes(buf[size - len(_MAGIC):size]) != _MAGIC:
        return False
    op, length = struct.unpack_from("<BQ", buf, size - _FOOTER_SIZE)
    return bool(op == _OP_FOOTER and length == 20)


def _yaml(text: str) -> Any:
    """PyYAML's safe load (its C loader when built: ~10x faster on a bag's information)."""
    import yaml

    return yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))


def _parse_info(text: str) -> dict[str, Any] | None:
    import yaml

    try:
        info = _yaml(text)
    except yaml.YAMLError:
        return None
    return info if isinstance(info, dict) else None


def _type_hash(msgtype: str, schema: tuple[str, str, bytes] | None) -> str:
    """RIHS01 hash of a type: from the project's typestore, else from the schema's ros2msg text."""
    from rover_stability.bag.typestore import typestore

    store = typestore()
    if msgtype in store.fielddefs:
        return str(store.hash_rihs01(msgtype))
    if schema is None or schema[1] != "ros2msg":
        return ""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    try:
        own = get_typestore(Stores.ROS2_JAZZY)
        own.register(get_types_from_msg(_schema_text(schema[2]), msgtype))
        return str(own.hash_rihs01(msgtype))
    except Exception:  # noqa: BLE001 - a definition rosbags cannot parse: no hash, as rosbag2 allows
        return ""


def _schema_text(record: bytes) -> str:
    """The definition text of a schema record (op, length, id, name, encoding, data)."""
    pos = 9 + 2
    for _ in range(2):
        (n,) = struct.unpack_from("<I", record, pos)
        pos += 4 + n
    (n,) = struct.unpack_from("<I", record, pos)
    return record[pos + 4:pos + 4 + n].decode()


def _qos(channel: ScannedChannel) -> list[dict[str, Any]]:
    import yaml

    text = channel.metadata.get("offered_qos_profiles", "")
    try:
        profiles = _yaml(text) if text else []
    except yaml.YAMLError:
        return []
    return profiles if isinstance(profiles, list) else []


@dataclass(frozen=True)
class ReindexReport:
    """What :func:`reindex` did: the bag, its MCAP file, messages per topic, complete chunks, the
    time range (ns), the bytes dropped after the last complete record, whether the MCAP was
    rewritten, and the custom_data written."""

    bag: Path
    mcap: Path
    counts: dict[str, int]
    chunks: int
    start_ns: int
    end_ns: int
    dropped_bytes: int
    rewritten: bool
    custom_data: dict[str, str]

    @property
    def messages(self) -> int:
        return sum(self.counts.values())

    def lines(self) -> list[str]:
        span = (self.end_ns - self.start_ns) / 1e9 if self.messages else 0.0
        out = [f"{self.bag}: {self.messages} messages in {self.chunks} complete chunks, {span:.3f} s of log time"]
        out += [f"  {topic}: {n}" for topic, n in self.counts.items()]
        if self.rewritten:
            out.append(f"{self.mcap.name}: summary and footer rebuilt; {self.dropped_bytes} bytes after the last "
                       "complete record dropped")
        else:
            out.append(f"{self.mcap.name}: complete (summary and footer present), left as is")
        out.append(f"{self.bag / 'metadata.yaml'} written")
        return out


def mcap_of(bag: Path) -> Path:
    """The one .mcap file of a bag directory (``<dir>/<dir name>.mcap`` first)."""
    bag = Path(bag)
    if not bag.is_dir():
        raise BagError(f"{bag}: not a bag directory")
    named = bag / f"{bag.name}.mcap"
    if named.is_file():
        return named
    files = sorted(bag.glob("*.mcap"))
    if len(files) != 1:
        raise BagError(f"{bag}: {len(files)} .mcap files; reindex takes a bag with one")
    return files[0]


def reindex(bag: Path) -> ReindexReport:
    """Recover the bag directory `bag` (see the module docstring). BagError when it holds no
    single MCAP file or that is not MCAP."""
    bag = Path(bag)
    path = mcap_of(bag)
    scan = scan_mcap(path)
    counts = scan.counts()
    start, end = scan.time_range()
    name = path.name
    dropped = scan.size - scan.valid_end if not scan.complete else 0
    if scan.rosbag2_info is not None:   # a closed bag's own information: its custom data as it was
        old = scan.rosbag2_info.get("custom_data")
        custom: dict[str, Any] = old if isinstance(old, dict) else {}
    else:
        custom = {STATUS_KEY: f"recovered by reindex ({len(scan.chunks)} complete chunks, "
                              f"{dropped} bytes of a cut record dropped)"}
    topics = []
    for cid, ch in sorted(scan.channels.items()):
        schema = scan.schemas.get(ch.schema_id)
        msgtype = schema[0] if schema is not None else ""
        topics.append(bw.TopicInfo(ch.topic, msgtype, _qos(ch), _type_hash(msgtype, schema) if schema else "",
                                   counts.get(cid, 0)))
    info = bw.bag_info(name, topics, start, end, {str(k): str(v) for k, v in custom.items()})
    if not scan.complete:
        _rewrite(path, scan, info, counts, start, end)
    bw.write_metadata_yaml(bag, info)
    return ReindexReport(bag=bag, mcap=path, counts={t.topic: t.count for t in topics}, chunks=len(scan.chunks),
                         start_ns=start, end_ns=end, dropped_bytes=dropped, rewritten=not scan.complete,
                         custom_data=dict(info["custom_data"] or {}))


def _rewrite(path: Path, scan: McapScan, info: dict[str, Any], counts: dict[int, int], start: int, end: int) -> None:
    """The file's header and kept records, each chunk with rebuilt message indexes, then the
    closing records (bulk_writer.closing_records), into a temporary file renamed over `path`."""
    tmp = path.with_name(f".{path.name}.reindex")
    chunks = iter(scan.chunks)
    chunk_indexes: list[bytes] = []
    with path.open("rb") as src, tmp.open("wb") as out:
        with mmap.mmap(src.fileno(), 0, access=mmap.ACCESS_READ) as buf:
            out.write(buf[:scan.header_end])
            offset = scan.header_end
            for a, b, is_chunk in scan.kept:
                out.write(buf[a:b])
                chunk_start, offset = offset, offset + (b - a)
                if not is_chunk:
                    continue
                c = next(chunks)
                indexes, index_offsets = bw.message_index_records(c.channels, c.log_time_ns, c.offsets, offset)
                out.write(indexes)
                chunk_end, offset = offset, offset + len(indexes)
                chunk_indexes.append(bw.chunk_index_record(
                    c.start_time, c.end_time, chunk_start, chunk_end - chunk_start, index_offsets,
                    offset - chunk_end, c.compression, c.compressed_size, c.uncompressed_size))
        schema_records = [rec for _, (_, _, rec) in sorted(scan.schemas.items())]
        channel_records = [ch.record for _, ch in sorted(scan.channels.items())]
        out.write(bw.closing_records(offset, info, schema_records, channel_records, chunk_indexes,
                                     sorted(counts.items()), start, end))
        out.flush()
        os.fsync(out.fileno())
    os.replace(tmp, path)
