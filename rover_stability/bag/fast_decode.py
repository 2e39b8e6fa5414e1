"""Fast decode of a bag's input topics into numpy arrays: MCAP records and CDR payloads parsed
with numpy instead of one Python object per message.

Why: rosbags' generic deserializer builds one Python object per message and field (about
0.3 s for the 12 003 input messages of a 4 001-cycle thesis bag, below the speed the batch
evaluation needs). Every message of one topic from one driver has the same CDR layout, so the
payloads of a topic are decoded column-wise:

1. **MCAP records** (:func:`read_raw`): the file's chunks are decompressed (zstd, lz4 or none)
   and each chunk's MessageIndex records (written by rosbag2 and rosbags) give the offsets of its
   messages, read with ``np.frombuffer``; a chunk without an index is walked record by record.
   The result per channel: log times and the byte range of each payload in one buffer.
2. **CDR layout** (:func:`decode_topic`): the payloads are grouped by length; the first payload
   of a group is walked once (a small CDR walker driven by the typestore's field definitions:
   primitives, strings, fixed arrays, sequences, nested messages) into a *template*: the byte
   offset of every numeric field and the bytes that fix the layout (encapsulation header,
   string and sequence lengths, string contents). Every payload of the group whose layout bytes
   equal the template's is decoded by one fancy-indexing gather per field (``view`` of the
   little-endian dtype); the others start a new template. Payloads that no template covers
   (big-endian CDR, more than :data:`MAX_TEMPLATES` layouts, a walk that fails) are decoded by
   rosbags, so the result is always rosbags' values (test_fast_decode checks it field by field
   on every thesis bag).

What this module does NOT do: check the bag (types, type hashes, required topics): that is
:func:`rover_stability.bag.bag_io.read_input_arrays`, which opens the bag with rosbags (the
one reader of metadata and connections), then decodes the payloads here, and falls back to
rosbags for the messages on any error here (so its errors are rosbags', naming the file).

Column names are the message's field paths (``header.stamp.sec``, ``orientation.x``,
``position``); see :class:`DecodedTopic` for shapes.
"""
from __future__ import annotations

import struct
import zlib
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

#: At most this many distinct CDR layouts per topic are decoded column-wise; the rest by rosbags.
MAX_TEMPLATES = 32

_MAGIC = b"\x89MCAP0\r\n"
_OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK, _OP_MESSAGE_INDEX = 0x04, 0x05, 0x06, 0x07
#: A message record: opcode u8, length u64, channel_id u16, sequence u32, log_time u64,
#: publish_time u64, then the payload.
_MESSAGE_HEADER = 1 + 8 + 2 + 4 + 8 + 8
_CDR_LE = b"\x00\x01"

_DTYPES: dict[str, str] = {
    "bool": "u1", "byte": "u1", "char": "u1", "int8": "i1", "uint8": "u1", "int16": "<i2",
    "uint16": "<u2", "int32": "<i4", "uint32": "<u4", "int64": "<i8", "uint64": "<u8",
    "float32": "<f4", "float64": "<f8",
}


class DecodeError(ValueError):
    """The file is not an MCAP file this module can parse (the caller falls back to rosbags)."""


# --- MCAP records ------------------------------------------------------------------------------
@dataclass
class RawChannel:
    """The serialized messages of one MCAP channel, in file order.

    log_time_ns: (n,) int64; start, length: (n,) int64 byte range of each payload in ``buffer``
    (uint8, shared by the channels of one file)."""

    topic: str
    buffer: np.ndarray
    log_time_ns: np.ndarray
    start: np.ndarray
    length: np.ndarray

    def __len__(self) -> int:
        return int(self.start.shape[0])

    def payload(self, i: int) -> bytes:
        a = int(self.start[i])
        return self.buffer[a:a + int(self.length[i])].tobytes()


def _decompress(data: memoryview, compression: str, size: int) -> bytes:
    if compression == "":
        return bytes(data)
    if compression == "zstd":
        import zstandard

        return zstandard.ZstdDecompressor().decompress(bytes(data), max_output_size=size)
    if compression == "lz4":
        import lz4.frame

        return lz4.frame.decompress(bytes(data))
    raise DecodeError(f"unsupported chunk compression {compression!r}")


def _walk_messages(chunk: bytes, base: int) -> dict[int, list[tuple[int, int, int]]]:
    """(log time, payload start (+ base), payload length) per channel id, walking the records."""
    out: dict[int, list[tuple[int, int, int]]] = {}
    pos, end = 0, len(chunk)
    while pos < end:
        op, length = struct.unpack_from("<BQ", chunk, pos)
        if op == _OP_MESSAGE:
            cid, = struct.unpack_from("<H", chunk, pos + 9)
            log, = struct.unpack_from("<Q", chunk, pos + 15)
            out.setdefault(cid, []).append((log, base + pos + _MESSAGE_HEADER, length - 22))
        pos += 9 + length
    if pos != end:
        raise DecodeError("chunk records overrun the chunk")
    return out


def read_raw(path: Path | str, topics: Iterable[str] | None = None) -> dict[str, RawChannel]:
    """The messages of the channels of an MCAP file (optionally only those on `topics`),
    topic -> RawChannel. Raises DecodeError on anything unexpected (truncation, bad records)."""
    data = Path(path).read_bytes()
    if len(data) < 16 or data[:8] != _MAGIC:
        raise DecodeError(f"{path}: not an MCAP file")
    want = None if topics is None else set(topics)
    view = memoryview(data)
    channels: dict[int, str] = {}
    parts: list[bytes] = []                     # decompressed chunks (and the file for loose messages)
    base = 0
    found: dict[int, list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {}
    pending: tuple[bytes, int] | None = None    # the last chunk, until its indexes are read
    indexed = False

    def flush() -> None:
        nonlocal pending, indexed
        if pending is not None and not indexed:   # a chunk without MessageIndex records
            chunk, chunk_base = pending
            for cid, rows in _walk_messages(chunk, chunk_base).items():
                arr = np.array(rows, dtype=np.int64).reshape(-1, 3)
                found.setdefault(cid, []).append((arr[:, 0], arr[:, 1], arr[:, 2]))
        pending, indexed = None, False

    pos, end = 8, len(data) - 8
    while pos < end:
        if pos + 9 > end:
            raise DecodeError("truncated record")
        op, length = struct.unpack_from("<BQ", data, pos)
        body = pos + 9
        if body + length > end:
            raise DecodeError("truncated record")
        if op == _OP_CHANNEL:
            cid, _sid, tlen = struct.unpack_from("<HHI", data, body)
            channels[cid] = bytes(view[body + 8:body + 8 + tlen]).decode()
        elif op == _OP_CHUNK:
            flush()
            _st, _et, usize, _crc, clen = struct.unpack_from("<QQQII", data, body)
            comp = bytes(view[body + 32:body + 32 + clen]).decode()
            rpos = body + 32 + clen
            rlen, = struct.unpack_from("<Q", data, rpos)
            chunk = _decompress(view[rpos + 8:rpos + 8 + rlen], comp, usize)
            if len(chunk) != usize:
                raise DecodeError("chunk size differs from its header")
            if _crc and zlib.crc32(chunk) != _crc:
                raise DecodeError("chunk CRC mismatch")
            inner = 0
            while inner < len(chunk):             # channels defined inside the chunk
                iop, ilen = struct.unpack_from("<BQ", chunk, inner)
                if iop == _OP_CHANNEL:
                    cid, _sid, tlen = struct.unpack_from("<HHI", chunk, inner + 9)
                    channels[cid] = chunk[inner + 17:inner + 17 + tlen].decode()
                elif iop == _OP_MESSAGE:
                    break                         # rosbag2 writes schemas and channels first
                inner += 9 + ilen
            parts.append(chunk)
            pending, indexed = (chunk, base), False
            base += len(chunk)
        elif op == _OP_MESSAGE_INDEX and pending is not None:
            chunk, chunk_base = pending
            cid, rlen = struct.unpack_from("<HI", data, body)
            pairs = np.frombuffer(data, dtype="<u8", count=2 * (rlen // 16), offset=body + 6).reshape(-1, 2)
            offs = pairs[:, 1].astype(np.int64)
            c = np.frombuffer(chunk, dtype=np.uint8)
            if offs.size and (offs.min() < 0 or offs.max() + _MESSAGE_HEADER > c.size):
                raise DecodeError("message index points outside its chunk")
            ops = c[offs]
            lens = c[offs[:, None] + np.arange(1, 9)].copy().view("<u8").reshape(-1).astype(np.int64)
            cids = c[offs[:, None] + np.arange(9, 11)].copy().view("<u2").reshape(-1)
            if np.any(ops != _OP_MESSAGE) or np.any(cids != cid) or np.any(offs + 9 + lens > c.size):
                raise DecodeError("message index does not match its chunk")
            logs = c[offs[:, None] + np.arange(15, 23)].copy().view("<u8").reshape(-1).astype(np.int64)
            found.setdefault(cid, []).append((logs, chunk_base + offs + _MESSAGE_HEADER, lens - 22))
            indexed = True
        elif op == _OP_MESSAGE:                   # a message outside any chunk
            flush()
            cid, = struct.unpack_from("<H", data, body)
            log, = struct.unpack_from("<Q", data, body + 6)
            parts.append(bytes(view[body + 22:body + length]))
            found.setdefault(cid, []).append((np.array([log], np.int64), np.array([base], np.int64),
                                              np.array([length - 22], np.int64)))
            base += length - 22
        elif op in (0x02, 0x0F):                  # Footer / DataEnd: the data section is over
            break
        pos = body + length
    flush()
    buffer = np.frombuffer(b"".join(parts), dtype=np.uint8) if parts else np.zeros(0, np.uint8)
    by_topic: dict[str, list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {}
    for cid in sorted(found):
        topic = channels.get(cid)
        if topic is None:
            raise DecodeError(f"message on the undefined channel {cid}")
        if want is None or topic in want:
            by_topic.setdefault(topic, []).extend(found[cid])
    out: dict[str, RawChannel] = {}
    for topic, pieces in by_topic.items():
        log = np.concatenate([p[0] for p in pieces])
        start = np.concatenate([p[1] for p in pieces])
        length = np.concatenate([p[2] for p in pieces])
        order = np.argsort(log, kind="stable")   # the readers' order: by log time, stable
        out[topic] = RawChannel(topic, buffer, log[order], start[order], length[order])
    return out


# --- CDR ---------------------------------------------------------------------------------------
@dataclass
class _Template:
    """The layout of one payload: numeric fields (path, dtype, offset, count or None for a
    scalar), strings (path -> value) and the byte positions that fix the layout."""

    length: int
    numeric: list[tuple[str, str, int, int | None]] = field(default_factory=list)
    strings: dict[str, Any] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)
    layout: list[int] = field(default_factory=list)


class _Walker:
    def __init__(self, store: Typestore, payload: bytes) -> None:
        self.store = store
        self.b = payload
        self.pos = 4
        self.t = _Template(length=len(payload), layout=[0, 1, 2, 3])

    def align(self, n: int) -> None:
        self.pos = 4 + (self.pos - 4 + n - 1) // n * n

    def u32(self) -> int:
        self.align(4)
        if self.pos + 4 > len(self.b):
            raise DecodeError("payload too short")
        self.t.layout.extend(range(self.pos, self.pos + 4))
        v, = struct.unpack_from("<I", self.b, self.pos)
        self.pos += 4
        return int(v)

    def string(self) -> str:
        n = self.u32()
        if n == 0 or self.pos + n > len(self.b):
            raise DecodeError("bad string length")
        self.t.layout.extend(range(self.pos, self.pos + n))
        s = self.b[self.pos:self.pos + n - 1].decode()
        self.pos += n
        return s

    def primitive(self, path: str, typ: str, count: int | None) -> None:
        dtype = _DTYPES[typ]
        size = np.dtype(dtype).itemsize
        if count != 0:
            self.align(size)
        self.t.numeric.append((path, dtype, self.pos, count))
        self.pos += size * (1 if count is None else count)
        if self.pos > len(self.b):
            raise DecodeError("payload too short")

    def element(self, path: str, desc: tuple[Any, Any], count: int | None, sequence: bool) -> None:
        """`count` elements (None: a scalar) of type desc at `path`."""
        kind, detail = int(desc[0]), desc[1]
        if kind == 1 and detail[0] == "string":
            if count is None:
                self.t.strings[path] = self.string()
            else:
                self.t.strings[path] = tuple(self.string() for _ in range(count))
        elif kind == 1:
            if detail[0] not in _DTYPES:
                raise DecodeError(f"unsupported type {detail[0]}")
            self.primitive(path, detail[0], count)
        elif kind == 2:
            if count is None:
                self.message(detail, path + ".")
            else:
                for i in range(count):
                    self.message(detail, f"{path}[{i}].")
        else:
            raise DecodeError("nested arrays are not supported")

    def message(self, msgtype: str, prefix: str = "") -> None:
        fields: Any = self.store.fielddefs[msgtype][1]
        if not fields:
            raise DecodeError(f"{msgtype}: empty message")
        for name, (kind, detail) in fields:
            path = prefix + name
            if int(kind) in (1, 2):
                self.element(path, (kind, detail), None, False)
            elif int(kind) == 3:
                self.element(path, detail[0], int(detail[1]), False)
            else:
                count = self.u32()
                self.t.counts[path] = count
                self.element(path, detail[0], count, True)


def _template_of(store: Typestore, msgtype: str, payload: bytes) -> _Template | None:
    if payload[:2] != _CDR_LE:
        return None
    try:
        w = _Walker(store, payload)
        w.message(msgtype)
    except (DecodeError, struct.error, UnicodeDecodeError, KeyError):
        return None
    return w.t


@dataclass
class DecodedTopic:
    """The messages of one input topic as columns, in the reader's order (log time, stable).

    columns: field path -> array. A numeric scalar: (n,); a fixed array of k: (n, k); a
    sequence: (n, kmax) float64 padded with NaN (its dtype when all rows have kmax elements),
    with counts[path] (n,) int64. Strings: object arrays (n,) of str; string sequences/arrays:
    object arrays of tuples. log_time_ns (n,) int64; stamp_ns (n,) int64 from header.stamp when
    the type has a header. fallback: how many messages rosbags decoded (no template fitted)."""

    topic: str
    msgtype: str
    log_time_ns: np.ndarray
    columns: dict[str, np.ndarray]
    counts: dict[str, np.ndarray]
    fallback: int = 0

    def __len__(self) -> int:
        return int(self.log_time_ns.shape[0])

    @property
    def stamp_ns(self) -> np.ndarray:
        sec = self.columns["header.stamp.sec"].astype(np.int64)
        return sec * 1_000_000_000 + self.columns["header.stamp.nanosec"].astype(np.int64)

    def take(self, index: np.ndarray) -> DecodedTopic:
        """The rows `index` (an integer or boolean array), in that order."""
        return DecodedTopic(self.topic, self.msgtype, self.log_time_ns[index],
                            {k: v[index] for k, v in self.columns.items()},
                            {k: v[index] for k, v in self.counts.items()}, self.fallback)


def _tree_value(msg: Any, path: str) -> Any:
    value = msg
    for part in path.replace("[", ".[").split("."):
        if part.startswith("["):
            value = value[int(part[1:-1])]
        else:
            value = getattr(value, part)
    return value


def _blocks(raw: RawChannel, rows: np.ndarray, length: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """(row indices, (m, length) uint8 matrix of their payloads): zero-copy strided views of the
    buffer where consecutive payloads are equally spaced (the usual case: one record layout per
    time step), one gathered matrix for the rest."""
    starts = raw.start[rows]
    out: list[tuple[np.ndarray, np.ndarray]] = []
    if rows.size <= 2:
        return [(rows, raw.buffer[starts[:, None] + np.arange(length)])]
    step = np.diff(starts)
    cut = np.flatnonzero(step[1:] != step[:-1]) + 1          # where the spacing changes
    bounds = np.concatenate([[0], cut + 1, [rows.size]]) if cut.size else np.array([0, rows.size])
    loose: list[np.ndarray] = []
    a = 0
    for b in bounds[1:]:
        b = int(b)
        if b - a >= 8 and (b - a == 1 or int(starts[a + 1] - starts[a]) >= length):
            stride = int(starts[a + 1] - starts[a])
            view = np.lib.stride_tricks.as_strided(raw.buffer[int(starts[a]):], shape=(b - a, length),
                                                   strides=(stride, 1), writeable=False)
            out.append((rows[a:b], view))
        else:
            loose.append(np.arange(a, b))
        a = b
    if loose:
        idx = np.concatenate(loose)
        out.append((rows[idx], raw.buffer[starts[idx][:, None] + np.arange(length)]))
    return out


def _ranges(positions: list[int]) -> list[tuple[int, int]]:
    """Sorted positions as contiguous [a, b) ranges."""
    p = np.unique(np.asarray(positions, dtype=np.int64))
    if p.size == 0:
        return []
    cut = np.flatnonzero(np.diff(p) != 1) + 1                # where a new range starts
    first = p[np.concatenate([[0], cut])]
    last = p[np.concatenate([cut - 1, [p.size - 1]])]
    return list(zip(first.tolist(), (last + 1).tolist()))


def decode_topic(raw: RawChannel, msgtype: str, store: Typestore) -> DecodedTopic:
    """The payloads of `raw` (all of type `msgtype`) as columns (see the module docstring)."""
    n = len(raw)
    rows_numeric: dict[str, tuple[str, int | None]] = {}
    pieces: list[tuple[np.ndarray, _Template | None, Any]] = []   # (row indices, template, matrix)
    lengths = raw.length
    for length in np.unique(lengths):
        templates: list[tuple[_Template, list[tuple[int, int]], np.ndarray]] = []
        for rows, mat in _blocks(raw, np.flatnonzero(lengths == length), int(length)):
            remaining = np.arange(rows.size)
            sub = mat
            ti = 0
            while remaining.size:
                if ti == len(templates):
                    if len(templates) >= MAX_TEMPLATES:
                        break
                    t = _template_of(store, msgtype, sub[0].tobytes())
                    if t is None:
                        break
                    templates.append((t, _ranges(t.layout), sub[0].copy()))
                    for path, dtype, _off, count in t.numeric:
                        rows_numeric.setdefault(path, (dtype, count))
                t, spans, first = templates[ti]
                ok = np.ones(remaining.size, dtype=bool)
                for a, b in spans:
                    ok &= np.all(sub[:, a:b] == first[a:b], axis=1)
                if ok.all():
                    pieces.append((rows[remaining], t, sub))
                    remaining = remaining[:0]
                    break
                if ok.any():
                    pieces.append((rows[remaining[ok]], t, sub[ok]))
                remaining = remaining[~ok]
                sub = mat[remaining]
                ti += 1
            if remaining.size:
                pieces.append((rows[remaining], None, None))
    # the rows no template covered: rosbags
    fallback_rows = np.concatenate([p[0] for p in pieces if p[1] is None] or [np.zeros(0, np.intp)])
    fallback_msgs = {int(i): store.deserialize_cdr(raw.payload(int(i)), msgtype) for i in fallback_rows}
    if fallback_msgs and not rows_numeric:  # no template at all: the field list from one message
        _collect_paths(store, msgtype, "", rows_numeric, set())
    strings_paths = {p for piece in pieces if piece[1] is not None for p in piece[1].strings}
    if fallback_msgs:
        _collect_string_paths(store, msgtype, "", strings_paths)
    seq_paths = {p for piece in pieces if piece[1] is not None for p in piece[1].counts}
    if fallback_msgs:
        _collect_seq_paths(store, msgtype, "", seq_paths)

    columns: dict[str, np.ndarray] = {}
    counts = {p: np.zeros(n, dtype=np.int64) for p in seq_paths}
    numeric_seq = {p for p in rows_numeric if p in seq_paths}
    # sequence widths
    width: dict[str, int] = {p: 0 for p in numeric_seq}
    for rows, t, _ in pieces:
        if t is not None:
            for p, c in t.counts.items():
                counts[p][rows] = c
    for i, msg in fallback_msgs.items():
        for p in seq_paths:
            counts[p][i] = len(_tree_value(msg, p))
    for p in numeric_seq:
        width[p] = int(counts[p].max()) if n else 0
    for path, (dtype, count) in rows_numeric.items():
        if path in numeric_seq:
            uniform = bool(n) and bool(np.all(counts[path] == width[path]))
            columns[path] = (np.zeros((n, width[path]), dtype=dtype) if uniform
                             else np.full((n, width[path]), np.nan))
        else:
            shape = (n,) if count is None else (n, count)
            columns[path] = np.zeros(shape, dtype=dtype)
    for path in strings_paths:
        columns[path] = np.empty(n, dtype=object)
    for rows, t, mat in pieces:
        if t is None:
            continue
        for path, dtype, off, count in t.numeric:
            k = 1 if count is None else count
            size = np.dtype(dtype).itemsize
            if k == 0:
                continue
            block = np.ascontiguousarray(mat[:, off:off + size * k]).view(dtype)
            target = columns[path]
            if count is None:
                target[rows] = block[:, 0]
            else:
                target[rows, :k] = block
        for path, value in t.strings.items():
            holder = np.empty(1, dtype=object)
            holder[0] = value
            columns[path][rows] = holder
    for i, msg in fallback_msgs.items():
        for path, col in columns.items():
            value = _tree_value(msg, path)
            if path in strings_paths:
                col[i] = value if isinstance(value, str) else tuple(value)
            elif col.ndim == 1:
                col[i] = value
            else:
                arr = np.asarray(value)
                col[i, :arr.size] = arr
    return DecodedTopic(raw.topic, msgtype, raw.log_time_ns.copy(), columns, counts, len(fallback_msgs))


class StreamDecoder:
    """The payloads of one topic decoded one message at a time (the node's raw subscriptions):
    :func:`decode_topic`'s templates, kept across calls.

    A payload whose length and layout bytes equal a kept template's is decoded by reading each
    numeric field at the template's offset (``np.frombuffer``); any other payload goes through
    :func:`decode_topic` (a new template is walked and kept, at most :data:`MAX_TEMPLATES` per
    length; big-endian or unparseable payloads are decoded by rosbags there). Either way the
    result is decode_topic's for that one message (test_fast_decode checks it on every message
    of the thesis bags)."""

    def __init__(self, topic: str, msgtype: str, store: Typestore) -> None:
        self.topic = topic
        self.msgtype = msgtype
        self.store = store
        #: payload length -> [(template, same(payload): whether a payload has the template's layout
        #: bytes (those of its first payload), its reading)]
        self._templates: dict[int, list[tuple[_Template, Callable[[bytes], bool], _Reading]]] = {}

    def _match(self, payload: bytes) -> tuple[_Template, _Reading] | None:
        kept = self._templates.get(len(payload))
        if kept is None:
            kept = self._templates[len(payload)] = []
        for template, same, reading in kept:
            if same(payload):
                return template, reading
        if len(kept) >= MAX_TEMPLATES:
            return None
        t = _template_of(self.store, self.msgtype, payload)
        if t is None:
            return None
        runs = _field_runs(t)
        counts = {path: np.full(1, c, dtype=np.int64) for path, c in t.counts.items()}
        reading = _Reading(runs, counts, _builder(t, runs, counts))
        kept.append((t, _same_layout(_ranges(t.layout), payload), reading))
        return t, reading

    def decode(self, payload: bytes, log_time_ns: int = 0) -> DecodedTopic:
        """One payload as a DecodedTopic of one row (see :class:`DecodedTopic`)."""
        match = self._match(payload)
        if match is None:
            buffer = np.frombuffer(payload, dtype=np.uint8)
            one = np.zeros(1, dtype=np.int64)
            raw = RawChannel(self.topic, buffer, one + log_time_ns, one, one + len(payload))
            return decode_topic(raw, self.msgtype, self.store)
        columns, counts = match[1].build(payload)
        return DecodedTopic(self.topic, self.msgtype, np.array([log_time_ns], dtype=np.int64), columns, counts)


#: A run of a template's numeric fields that lie back to back in the payload, all of one dtype
#: or integers of one size: the dtype it is read as, byte offset, element count and fields
#: (path, first element, count or None for a scalar, the field's own dtype when it differs: a view).
_FieldRun = tuple[str, int, int, list[tuple[str, int, "int | None", "str | None"]]]


class _Reading(NamedTuple):
    """How a StreamDecoder reads one template: its _FieldRuns, its count columns (copied per
    message) and build(payload) -> (columns, counts) of one message (:func:`_builder`)."""

    runs: list[_FieldRun]
    counts: dict[str, np.ndarray]
    build: Callable[[bytes], tuple[dict[str, np.ndarray], dict[str, np.ndarray]]]


def _same_layout(spans: list[tuple[int, int]], first: bytes) -> Callable[[bytes], bool]:
    """same(payload): whether payload[a:b] == first[a:b] for every layout byte range [a, b) of
    `spans` (generated source: one comparison per range, no loop)."""
    env: dict[str, Any] = {f"B{k}": first[a:b] for k, (a, b) in enumerate(spans)}
    test = " and ".join(f"p[{a}:{b}] == B{k}" for k, (a, b) in enumerate(spans)) or "True"
    exec(compile(f"def same(p):\n    return {test}\n", "<fast_decode.StreamDecoder same>", "exec"), env)  # noqa: S102
    return env["same"]


def _builder(t: _Template, runs: list[_FieldRun], counts: dict[str, np.ndarray]
             ) -> Callable[[bytes], tuple[dict[str, np.ndarray], dict[str, np.ndarray]]]:
    """build(payload) -> (columns, counts) of one payload of template `t`: per run one
    frombuffer copy, each numeric field a view of its run ((1,) or (1, count); an integer
    field of another signedness a dtype view), each string column a fresh (1,) object array
    holding the template's value, each count column a copy. Generated source (one statement per
    run and field, as cdr_columns.StreamEncoder's writers), so a message costs no loop over its
    fields; the columns are in decode_topic's order (the runs' fields, then the strings)."""
    env: dict[str, Any] = {"_frombuffer": np.frombuffer, "_empty": np.empty, "_object": object}
    lines: list[str] = []
    items: list[str] = []
    for r, (dtype, offset, total, fields) in enumerate(runs):
        env[f"D{r}"] = np.dtype(dtype)
        lines.append(f"v{r} = _frombuffer(p, D{r}, {total}, {offset}).copy()")
        for path, start, count, view in fields:
            expr = (f"v{r}[{start}:{start + 1}]" if count is None
                    else f"v{r}[{start}:{start + count}].reshape(1, {count})")
            if view is not None:
                env[f"W{len(env)}"] = np.dtype(view)
                expr += f".view(W{len(env) - 1})"
            items.append(f"{path!r}: {expr}")
    for k, (path, value) in enumerate(t.strings.items()):
        env[f"S{k}"] = value
        lines.append(f"h{k} = _empty(1, _object)")
        lines.append(f"h{k}[0] = S{k}")
        items.append(f"{path!r}: h{k}")
    count_items = []
    for k, (path, c) in enumerate(counts.items()):
        env[f"N{k}"] = c
        count_items.append(f"{path!r}: N{k}.copy()")
    lines.append(f"return {{{', '.join(items)}}}, {{{', '.join(count_items)}}}")
    source = "def build(p):\n" + "".join(f"    {line}\n" for line in lines)
    exec(compile(source, "<fast_decode.StreamDecoder build>", "exec"), env)  # noqa: S102 - our own source
    return env["build"]


def _field_runs(t: _Template) -> list[_FieldRun]:
    """The template's numeric fields grouped into _FieldRuns (in payload order), so a payload is
    read with one frombuffer per run: the columns are views of one copy per run (each
    contiguous: (1,) or (1, count); an integer field of another signedness a dtype view)."""
    runs: list[_FieldRun] = []
    end = -1
    for path, dtype, off, count in sorted(t.numeric, key=lambda f: f[2]):
        n = 1 if count is None else count
        dt = np.dtype(dtype)
        if runs and off == end and _joins(np.dtype(runs[-1][0]), dt):
            d, o, total, fields = runs[-1]
            fields.append((path, total, count, None if dtype == d else dtype))
            runs[-1] = (d, o, total + n, fields)
        else:
            runs.append((dtype, off, n, [(path, 0, count, None)]))
        end = off + n * dt.itemsize
    return runs


def _joins(run: np.dtype, field: np.dtype) -> bool:
    """Whether a field of dtype `field` can be read in a run of dtype `run` (the same dtype, or
    integers of the same size: header.stamp's int32 sec and uint32 nanosec)."""
    return run == field or (run.kind in "iu" and field.kind in "iu" and run.itemsize == field.itemsize)


def _walk_defs(store: Typestore, msgtype: str, prefix: str, visit: Any) -> None:
    defs: Any = store.fielddefs[msgtype][1]
    for name, (kind, detail) in defs:
        path = prefix + name
        if int(kind) == 1:
            visit(path, detail[0], None, False)
        elif int(kind) == 2:
            _walk_defs(store, detail, path + ".", visit)
        else:
            sub, count = detail
            if int(sub[0]) == 1:
                visit(path, sub[1][0], int(count) if int(kind) == 3 else None, int(kind) == 4)
            elif int(kind) == 3:
                for i in range(int(count)):
                    _walk_defs(store, sub[1], f"{path}[{i}].", visit)
            else:
                raise DecodeError("sequences of messages are not supported")


def _collect_paths(store: Typestore, msgtype: str, prefix: str, out: dict[str, tuple[str, int | None]],
                   _seen: set[str]) -> None:
    def visit(path: str, typ: str, count: int | None, seq: bool) -> None:
        if typ != "string":
            out[path] = (_DTYPES[typ], None if count is None and not seq else (count or 0))
    _walk_defs(store, msgtype, prefix, visit)


def _collect_string_paths(store: Typestore, msgtype: str, prefix: str, out: set[str]) -> None:
    def visit(path: str, typ: str, count: int | None, seq: bool) -> None:
        if typ == "string":
            out.add(path)
    _walk_defs(store, msgtype, prefix, visit)


def _collect_seq_paths(store: Typestore, msgtype: str, prefix: str, out: set[str]) -> None:
    def visit(path: str, typ: str, count: int | None, seq: bool) -> None:
        if seq:
            out.add(path)
    _walk_defs(store, msgtype, prefix, visit)


def decode_file(path: Path | str, topic_types: dict[str, str], store: Typestore) -> dict[str, DecodedTopic]:
    """topic -> DecodedTopic for the topics of `topic_types` (topic -> msgtype) in one MCAP file."""
    raw = read_raw(path, topic_types)
    return {topic: decode_topic(ch, topic_types[topic], store) for topic, ch in raw.items()}


def concatenate(parts: Sequence[DecodedTopic]) -> DecodedTopic:
    """One DecodedTopic of several (e.g. a topic split over a bag's files), rows in log-time
    order (stable)."""
    if len(parts) == 1:
        return parts[0]
    log = np.concatenate([p.log_time_ns for p in parts])
    order = np.argsort(log, kind="stable")
    names = set().union(*(p.columns for p in parts))
    cols: dict[str, np.ndarray] = {}
    for name in names:
        arrs = [p.columns[name] for p in parts]
        if arrs[0].ndim == 2:
            w = max(a.shape[1] for a in arrs)
            if any(a.shape[1] != w for a in arrs):
                arrs = [np.pad(a.astype(float), ((0, 0), (0, w - a.shape[1])), constant_values=np.nan)
                        for a in arrs]
        cols[name] = np.concatenate(arrs)[order]
    counts = {k: np.concatenate([p.counts[k] for p in parts])[order] for k in parts[0].counts}
    return DecodedTopic(parts[0].topic, parts[0].msgtype, log[order], cols, counts,
                        sum(p.fallback for p in parts))
