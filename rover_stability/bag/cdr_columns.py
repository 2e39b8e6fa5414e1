"""Column-wise CDR serialisation: m messages of one type from columns (one array per leaf field,
results/message_columns.py), with numpy over whole columns instead of one message object at a
time.

The output is byte for byte what rosbags' ``Typestore.serialize_cdr`` gives for each message
(test_cdr_columns checks it on the thesis bags): little-endian ROS 2 CDR (XCDR1) with the 4-byte
encapsulation header ``00 01 00 00``; every primitive aligned to its size relative to the end
of that header, strings and sequence lengths to 4; a primitive sequence's data aligned only
when it has elements (as rosbags); strings with their terminating NUL; zero padding.

The layout comes from the typestore's field definitions (``store.fielddefs``, parsed from the
.msg files: :func:`layout`), so no field list is kept here. A message's fields are walked in
order with every message's position at once ((m,) int64): fixed-size parts become one
``(m, width)`` byte block each, variable-length parts (strings, sequences) a gather of their
bytes by offsets. The writes are kept (:class:`EncodedMessages`) until the bag writer knows
where each payload goes in its chunk buffer (:meth:`EncodedMessages.write_into`), so the bytes
are written once, in place.

Columns (keys: leaf field paths ``header.stamp.sec``, ``header.frame_id``, ``attitude.x``...):
numeric scalars (m,), fixed arrays (m, k), sequences :class:`Ragged` or (m, k), strings
:class:`Strings` (or a list of str), string sequences :class:`Ragged` of Strings (or a list of
lists). A missing or unexpected column, a wrong shape or an integer out of its field's range is a
ValueError naming the field.
"""
from __future__ import annotations

import struct
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, NamedTuple, Optional

import numpy as np

from rover_stability.results.message_columns import Column, Ragged, Strings

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

#: CDR encapsulation header: little-endian plain CDR, options 0.
ENCAPSULATION_LE = np.frombuffer(b"\x00\x01\x00\x00", dtype=np.uint8)

_DTYPES: dict[str, str] = {
    "bool": "u1", "byte": "u1", "char": "u1", "int8": "i1", "uint8": "u1", "int16": "<i2",
    "uint16": "<u2", "int32": "<i4", "uint32": "<u4", "int64": "<i8", "uint64": "<u8",
    "float32": "<f4", "float64": "<f8",
}
#: Leaf kinds.
SCALAR, ARRAY, SEQUENCE, STRING, STRING_ARRAY, STRING_SEQUENCE = (
    "scalar", "array", "sequence", "string", "string[k]", "string[]")


@dataclass(frozen=True)
class Leaf:
    """One leaf field of a message type: path, kind, numpy dtype (numeric kinds), count (ARRAY and
    STRING_ARRAY: the fixed length; 0 otherwise) and whether it is a bool."""

    path: str
    kind: str
    dtype: Optional[str] = None
    count: int = 0
    boolean: bool = False


def layout(store: Typestore, msgtype: str) -> tuple[Leaf, ...]:
    """The leaf fields of `msgtype` in serialisation order (nested messages flattened to
    ``a.b`` paths; fixed arrays of messages to ``a[i].b``). ValueError for a sequence of
    messages (no output message has one)."""
    leaves: list[Leaf] = []
    _walk(store, msgtype, "", leaves)
    return tuple(leaves)


def _walk(store: Typestore, msgtype: str, prefix: str, leaves: list[Leaf]) -> None:
    defs: Any = store.fielddefs[msgtype][1]
    for name, (kind, detail) in defs:
        path = prefix + name
        kind = int(kind)
        if kind == 1:                                   # a primitive or a string
            typ = detail[0]
            leaves.append(Leaf(path, STRING) if typ == "string" else
                          Leaf(path, SCALAR, _DTYPES[typ], boolean=typ == "bool"))
        elif kind == 2:                                 # a nested message
            _walk(store, detail, path + ".", leaves)
        else:
            (sub_kind, sub), count = detail
            if int(sub_kind) == 1:
                typ = sub[0]
                if kind == 3:
                    leaves.append(Leaf(path, STRING_ARRAY, count=int(count)) if typ == "string" else
                                  Leaf(path, ARRAY, _DTYPES[typ], int(count), typ == "bool"))
                else:
                    leaves.append(Leaf(path, STRING_SEQUENCE) if typ == "string" else
                                  Leaf(path, SEQUENCE, _DTYPES[typ], boolean=typ == "bool"))
            elif kind == 3:
                for i in range(int(count)):
                    _walk(store, sub, f"{path}[{i}].", leaves)
            else:
                raise ValueError(f"{msgtype}: {path}: sequences of messages are not supported")


# --- the writes ------------------------------------------------------------------------------------
@dataclass
class _Block:
    """Fixed-width bytes: row r goes to payload owner[r] (None: row r = message r) at offset[r]."""

    owner: Optional[np.ndarray]
    offset: np.ndarray
    data: np.ndarray            # (r, width) uint8


@dataclass
class _Gather:
    """Variable-length bytes: item r (payload owner[r], None: item r = message r) gets
    length[r] bytes from src[src_start[r]:] at offset[r]."""

    owner: Optional[np.ndarray]
    offset: np.ndarray
    length: np.ndarray
    src: np.ndarray             # uint8
    src_start: np.ndarray


@dataclass
class EncodedMessages:
    """m serialised messages of one type, not yet placed: lengths (m,) int64 (bytes, header
    included) and the writes that fill them (offsets relative to each message's CDR body, the
    bytes after the encapsulation header, which the alignment is relative to)."""

    msgtype: str
    lengths: np.ndarray
    blocks: list[_Block] = field(default_factory=list)
    gathers: list[_Gather] = field(default_factory=list)

    def __len__(self) -> int:
        return int(self.lengths.shape[0])

    def write_into(self, buf: np.ndarray, starts: np.ndarray) -> None:
        """Write message i's bytes into the ZEROED uint8 array `buf` at starts[i] (the caller
        leaves lengths[i] bytes there; padding stays zero)."""
        starts = np.asarray(starts, dtype=np.int64)
        if starts.shape != self.lengths.shape:
            raise ValueError(f"{self.msgtype}: {starts.shape[0]} starts for {len(self)} messages")
        scatter_rows(buf, starts, np.broadcast_to(ENCAPSULATION_LE, (starts.size, ENCAPSULATION_LE.size)))
        self.write_body(buf, starts + ENCAPSULATION_LE.size)

    def write_body(self, buf: np.ndarray, body: np.ndarray) -> None:
        """The writes, with message i's CDR body (after the encapsulation header) at body[i]."""
        for b in self.blocks:
            base = body + b.offset if b.owner is None else body[b.owner] + b.offset
            scatter_rows(buf, base, b.data)
        for g in self.gathers:
            base = body + g.offset if g.owner is None else body[g.owner] + g.offset
            copy_ranges(buf, base, g.src, g.src_start, g.length)

    def payloads(self) -> list[bytes]:
        """Each message's bytes (tests, small outputs)."""
        starts = np.cumsum(self.lengths) - self.lengths
        buf = np.zeros(int(self.lengths.sum()), dtype=np.uint8)
        self.write_into(buf, starts)
        data = buf.tobytes()
        return [data[a:a + n] for a, n in zip(starts.tolist(), self.lengths.tolist())]


#: Elements of the index array of one scatter pass (rows at a time: the index stays in cache,
#: ~2.5x faster than one pass over a large block).
_PASS_ELEMENTS = 1 << 18


#: Rows of a scatter that are equally spaced in the target for at least this many rows are
#: copied through a strided view of it (a plain 2-D copy) instead of fancy indexing.
_MIN_RUN = 8


def scatter_rows(buf: np.ndarray, base: np.ndarray, data: np.ndarray) -> None:
    """buf[base[r]:base[r] + width] = data[r] for every row r of the (r, width) uint8 `data`
    (rows must not overlap). Runs of equally spaced rows (the usual case: the records of one
    topic repeat with the cycle's size) go through a strided view of `buf`; the rest by fancy
    indexing in passes of _PASS_ELEMENTS."""
    rows, width = data.shape
    if not rows or not width:
        return
    left = np.ones(rows, dtype=bool)                          # rows not yet written
    if rows >= _MIN_RUN:
        step = np.diff(base)
        cut = np.flatnonzero(step[1:] != step[:-1]) + 1       # the spacing changes after row cut
        if cut.size <= rows // _MIN_RUN:                      # few runs: long ones
            bounds = np.concatenate(([0], cut + 1, [rows])).tolist()
            for a, b in zip(bounds[:-1], bounds[1:]):
                spacing = int(step[a]) if b - a > 1 else 0
                if b - a >= _MIN_RUN and spacing >= width:
                    view = np.lib.stride_tricks.as_strided(buf[int(base[a]):], shape=(b - a, width),
                                                           strides=(spacing, 1))
                    view[...] = data[a:b]
                    left[a:b] = False
    if not left.any():
        return
    idx = np.flatnonzero(left)
    sub_base, sub = base[idx], data[idx]
    ramp = np.arange(width, dtype=np.int64)
    step_rows = max(1, _PASS_ELEMENTS // width)
    for a in range(0, idx.size, step_rows):
        buf[sub_base[a:a + step_rows, None] + ramp] = sub[a:a + step_rows]


def copy_ranges(buf: np.ndarray, base: np.ndarray, src: np.ndarray, src_start: np.ndarray, length: np.ndarray
                ) -> None:
    """buf[base[r]:base[r] + length[r]] = src[src_start[r]:src_start[r] + length[r]] for every r
    (in passes of about _PASS_ELEMENTS bytes)."""
    end = np.cumsum(length)
    total = int(end[-1]) if end.size else 0
    a = 0
    while a < end.size and total:
        done = int(end[a - 1]) if a else 0
        b = max(a + 1, int(np.searchsorted(end, done + _PASS_ELEMENTS, side="right")))
        n = length[a:b]
        count = int(end[b - 1]) - done
        if count:
            before = end[a:b] - n - done
            ramp = np.arange(count, dtype=np.int64)
            buf[np.repeat(base[a:b] - before, n) + ramp] = src[np.repeat(src_start[a:b] - before, n) + ramp]
        a = b


def _align(pos: np.ndarray, n: int) -> np.ndarray:
    return pos if n == 1 else (pos + (n - 1)) & -n


def _as_strings(col: Any, m: int, path: str) -> Strings:
    s = col if isinstance(col, Strings) else Strings.of(col)
    if len(s) != m:
        raise ValueError(f"{path}: {len(s)} strings for {m} messages")
    return s


def _table(s: Strings) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(bytes of the table's strings concatenated, their starts, their lengths) in UTF-8."""
    encoded = [t.encode() for t in s.table]
    lengths = np.array([len(e) for e in encoded], dtype=np.int64)
    src = np.frombuffer(b"".join(encoded), dtype=np.uint8) if encoded else np.zeros(0, np.uint8)
    return src, np.cumsum(lengths) - lengths, lengths


def _numeric(values: Any, leaf: Leaf, path: str) -> np.ndarray:
    """values as the little-endian dtype of the leaf (bool as 0/1; integers range-checked)."""
    arr = np.asarray(values)
    dt = np.dtype(leaf.dtype)
    if leaf.boolean:
        return arr.astype(bool).astype(np.uint8)
    if dt.kind in "iu":
        if arr.dtype.kind == "f" and not np.all(arr == np.floor(arr)):
            raise ValueError(f"{path}: not an integer")
        info = np.iinfo(dt)
        if arr.size and (arr.min() < info.min or arr.max() > info.max):
            raise ValueError(f"{path}: value outside {dt.name}")
    return np.ascontiguousarray(arr, dtype=dt)


def _bytes(values: np.ndarray, m: int) -> np.ndarray:
    """(m, width) uint8 view of (m, ...) values."""
    arr = np.ascontiguousarray(values)
    return arr.view(np.uint8).reshape(m, arr.itemsize * int(np.prod(arr.shape[1:])))


def _u32(values: np.ndarray, m: int) -> np.ndarray:
    return _bytes(np.asarray(values).astype("<u4"), m)


#: A variable-length part with at most this many distinct lengths is written as one block per
#: length (its rows gathered into a matrix, then scattered), else by one byte-wise gather.
_MAX_LENGTH_GROUPS = 48


def _variable(enc: EncodedMessages, owner: Optional[np.ndarray], offset: np.ndarray, length: np.ndarray,
              src: np.ndarray, src_start: np.ndarray) -> None:
    """Row r (payload owner[r], or r) gets src[src_start[r]:src_start[r] + length[r]] at offset[r]."""
    lengths, group = np.unique(length, return_inverse=True)
    if lengths.size > _MAX_LENGTH_GROUPS:
        enc.gathers.append(_Gather(owner, offset, length, src, src_start))
        return
    for g, width in enumerate(lengths.tolist()):
        if width == 0:
            continue
        rows = np.flatnonzero(group == g)
        data = src[src_start[rows][:, None] + np.arange(width)]
        enc.blocks.append(_Block(rows if owner is None else owner[rows], offset[rows], data))


def _string_item(enc: EncodedMessages, pos: np.ndarray, owner: Optional[np.ndarray], s: Strings) -> np.ndarray:
    """Strings at 4-aligned `pos` (one per row; owner as in _Block): their length and bytes;
    returns the position after each."""
    src, t_start, t_len = _table(s)
    length = t_len[s.codes]
    r = length.shape[0]
    enc.blocks.append(_Block(owner, pos, _u32(length + 1, r)))
    if r and np.all(length == length[0]):             # one width: a block (e.g. a constant)
        width = int(length[0])
        padded = np.zeros((len(s.table), width), dtype=np.uint8)
        for i, (a, n) in enumerate(zip(t_start.tolist(), t_len.tolist())):
            if n == width:
                padded[i] = src[a:a + n]
        enc.blocks.append(_Block(owner, pos + 4, padded[s.codes]))
    else:
        _variable(enc, owner, pos + 4, length, src, t_start[s.codes])
    return pos + 4 + length + 1


def encode(store: Typestore, msgtype: str, columns: Mapping[str, Column], m: int, *,
           positions: Optional[dict[str, np.ndarray]] = None) -> EncodedMessages:
    """The m messages of `msgtype` whose leaf fields are `columns` (see the module docstring).
    positions: if given, receives per leaf path the (m,) offsets in the CDR body of its data
    (a string's: its 4-byte length; a sequence's: its first element; a string sequence's: its
    count, or its first string for a fixed array)."""
    leaves = layout(store, msgtype)
    extra = set(columns) - {leaf.path for leaf in leaves}
    if extra:
        raise ValueError(f"{msgtype}: no such field(s) {sorted(extra)}")
    enc = EncodedMessages(msgtype, np.zeros(m, dtype=np.int64))
    pos = np.zeros(m, dtype=np.int64)                    # in the CDR body
    for leaf in leaves:
        if leaf.path not in columns:
            raise ValueError(f"{msgtype}: no column for field {leaf.path!r}")
        col = columns[leaf.path]
        path = f"{msgtype}.{leaf.path}"
        if leaf.kind in (SCALAR, ARRAY):
            size = np.dtype(leaf.dtype).itemsize
            values = col.values if isinstance(col, Ragged) else col
            if isinstance(col, Ragged) and not np.all(col.counts == leaf.count):
                raise ValueError(f"{path}: not {leaf.count} values in every message")
            arr = _numeric(values, leaf, path)
            want = (m,) if leaf.kind == SCALAR else (m, leaf.count)
            if arr.size != int(np.prod(want)) or (not isinstance(col, Ragged) and arr.shape != want):
                raise ValueError(f"{path}: shape {arr.shape}, expected {want}")
            pos = _align(pos, size)
            if positions is not None:
                positions[leaf.path] = pos
            enc.blocks.append(_Block(None, pos, _bytes(arr.reshape(want), m)))
            pos = pos + size * max(leaf.count, 1)
        elif leaf.kind == SEQUENCE:
            size = np.dtype(leaf.dtype).itemsize
            if isinstance(col, Ragged):
                counts, flat = np.asarray(col.counts, dtype=np.int64), col.values
            else:
                arr2 = np.asarray(col)
                if arr2.ndim != 2 or arr2.shape[0] != m:
                    raise ValueError(f"{path}: shape {arr2.shape}, expected ({m}, k) or Ragged")
                counts, flat = np.full(m, arr2.shape[1], dtype=np.int64), arr2.reshape(-1)
            if counts.shape != (m,):
                raise ValueError(f"{path}: {counts.shape[0]} counts for {m} messages")
            data = _numeric(flat, leaf, path).reshape(-1)
            if data.size != int(counts.sum()):
                raise ValueError(f"{path}: {data.size} values for {int(counts.sum())} counted")
            pos = _align(pos, 4)
            enc.blocks.append(_Block(None, pos, _u32(counts, m)))
            pos = pos + 4
            if size > 4:
                pos = np.where(counts > 0, _align(pos, size), pos)
            if positions is not None:
                positions[leaf.path] = pos
            nbytes = counts * size
            if m and np.all(counts == counts[0]):
                if counts[0]:
                    enc.blocks.append(_Block(None, pos, data.view(np.uint8).reshape(m, -1)))
            else:
                raw = data.view(np.uint8)
                _variable(enc, None, pos, nbytes, raw, np.cumsum(nbytes) - nbytes)
            pos = pos + nbytes
        elif leaf.kind == STRING:
            pos = _align(pos, 4)
            if positions is not None:
                positions[leaf.path] = pos
            pos = _string_item(enc, pos, None, _as_strings(col, m, path))
        elif leaf.kind in (STRING_SEQUENCE, STRING_ARRAY):
            if isinstance(col, Ragged):
                counts, items = np.asarray(col.counts, dtype=np.int64), col.values
            else:
                rows = list(col)  # type: ignore[arg-type]  # a list of lists of str
                counts = np.array([len(r) for r in rows], dtype=np.int64)
                items = Strings.of(x for r in rows for x in r)
            if not isinstance(items, Strings) or counts.shape != (m,) or len(items) != int(counts.sum()):
                raise ValueError(f"{path}: expected Ragged strings for {m} messages")
            if leaf.kind == STRING_ARRAY and not np.all(counts == leaf.count):
                raise ValueError(f"{path}: not {leaf.count} strings in every message")
            if positions is not None:
                positions[leaf.path] = _align(pos, 4)
            pos = _string_sequence(enc, pos, counts, items, leaf.kind == STRING_SEQUENCE)
        else:  # pragma: no cover - layout() gives no other kind
            raise ValueError(f"{path}: unknown leaf kind {leaf.kind}")
    enc.lengths = pos + ENCAPSULATION_LE.size
    enc.blocks = _coalesced(enc.blocks)
    return enc


def _coalesced(blocks: list[_Block]) -> list[_Block]:
    """The blocks with each run of per-message blocks at fixed distances from one another (the
    fields between two variable-length parts) merged into one wider block: fewer, larger writes."""
    out: list[_Block] = []
    run: list[_Block] = []

    def flush() -> None:
        if len(run) == 1:
            out.append(run[0])
        elif run:
            first = run[0].offset
            rel = [int(b.offset[0] - first[0]) if b.offset.size else 0 for b in run]
            width = max(r + b.data.shape[1] for r, b in zip(rel, run))
            data = np.zeros((first.shape[0], width), dtype=np.uint8)
            for r, b in zip(rel, run):
                data[:, r:r + b.data.shape[1]] = b.data
            out.append(_Block(None, first, data))
        run.clear()

    for b in blocks:
        if b.owner is not None:
            flush()
            out.append(b)
            continue
        if run:
            distance = b.offset - run[0].offset
            if distance.size and not np.all(distance == distance[0]):
                flush()
        run.append(b)
    flush()
    return [b if b.data.flags.c_contiguous else _Block(b.owner, b.offset, np.ascontiguousarray(b.data))
            for b in out]


def _string_sequence(enc: EncodedMessages, pos: np.ndarray, counts: np.ndarray, items: Strings,
                     with_count: bool) -> np.ndarray:
    """A string sequence (its count when `with_count`, then the strings) at every message."""
    m = counts.shape[0]
    pos = _align(pos, 4)
    if with_count:
        enc.blocks.append(_Block(None, pos, _u32(counts, m)))
        pos = pos + 4
    if items.codes.size == 0:
        return pos
    c0 = int(counts[0]) if m else 0
    _src, _t_start, t_len = _table(items)
    length = t_len[items.codes]
    size = 4 + length + 1
    padded = (size + 3) & -4                            # each next string starts 4-aligned
    if m and np.all(counts == c0) and np.all(items.codes.reshape(m, c0) == items.codes[:c0]):
        # the same strings in every message (e.g. the joint names): one block, built once
        one = EncodedMessages("", np.zeros(1, dtype=np.int64))
        end = _string_run(one, np.zeros(1, dtype=np.int64), np.ones(1, dtype=np.int64) * c0,
                          Strings(items.codes[:c0], items.table), padded[:c0], size[:c0])
        block = np.zeros(int(end[0]), dtype=np.uint8)
        one.write_body(block, np.zeros(1, dtype=np.int64))
        enc.blocks.append(_Block(None, pos, np.broadcast_to(block, (m, block.size))))
        return pos + block.size
    return _string_run(enc, pos, counts, items, padded, size)


def _string_run(enc: EncodedMessages, pos: np.ndarray, counts: np.ndarray, items: Strings, padded: np.ndarray,
                size: np.ndarray) -> np.ndarray:
    """counts[i] strings of `items` (in order) from the 4-aligned pos[i]; the end positions."""
    m = counts.shape[0]
    owner = np.repeat(np.arange(m), counts)
    before = np.cumsum(padded) - padded                  # exclusive, over all items
    first = np.cumsum(counts) - counts
    start_of_owner = np.zeros(m, dtype=np.int64)
    has = counts > 0
    start_of_owner[has] = before[first[has]]
    item_pos = pos[owner] + before - start_of_owner[owner]
    _string_item(enc, item_pos, owner, items)
    end = pos.copy()
    last = first[has] + counts[has] - 1
    end[has] = item_pos[last] + size[last]
    return end


#: At most this many layouts per message type are kept by a StreamEncoder (then it starts over).
MAX_STREAM_LAYOUTS = 1024
_VARIABLE = (SEQUENCE, STRING, STRING_SEQUENCE, STRING_ARRAY)


def _row_value(leaf: Leaf, col: Column, i: int, starts: Optional[np.ndarray]) -> Any:
    """Message i's value of one leaf column (starts: a Ragged's first item of every message)."""
    if isinstance(col, Ragged):
        assert starts is not None
        a, n = int(starts[i]), int(col.counts[i])
        if isinstance(col.values, Strings):
            return tuple(col.values.table[c] for c in col.values.codes[a:a + n].tolist())
        return col.values[a:a + n]
    if isinstance(col, Strings):
        return col.table[int(col.codes[i])]
    if leaf.kind in (STRING, STRING_SEQUENCE, STRING_ARRAY):
        value = col[i]   # a list of str, or of lists of str
        return str(value) if leaf.kind == STRING else tuple(str(v) for v in value)
    return col[i]


#: struct codes of the little-endian dtypes (a bool leaf: '?').
_STRUCT_CODES = {"u1": "B", "i1": "b", "<i2": "h", "<u2": "H", "<i4": "i", "<u4": "I", "<i8": "q", "<u8": "Q",
                 "<f4": "f", "<f8": "d"}


def _compiled(name: str, args: str, body: list[str], env: dict[str, Any]) -> Any:
    """The function `name`(args) of the generated statements `body` (names from `env`): a
    StreamEncoder's per-layout writer, made once per layout (as dataclasses and namedtuple make
    their methods)."""
    source = f"def {name}({args}):\n" + "".join(f"    {line}\n" for line in body)
    exec(compile(source, f"<cdr_columns.StreamEncoder {name}>", "exec"), env)  # noqa: S102 - our own source
    return env[name]


def _flat(v: Any) -> list[Any]:
    """A fixed array leaf's items as a list (struct's arguments)."""
    return v.tolist() if type(v) is np.ndarray and v.ndim == 1 else np.asarray(v).reshape(-1).tolist()


def _sequence_bytes(v: Any, leaf: Leaf, path: str) -> bytes:
    """A numeric sequence leaf's elements as bytes (a float64 array as it is; else _numeric)."""
    if type(v) is np.ndarray and v.dtype == _F8 and leaf.dtype == "<f8" and v.ndim == 1:
        return v.tobytes()
    return _numeric(v, leaf, path).reshape(-1).tobytes()


_F8 = np.dtype("<f8")


class _Run(NamedTuple):
    """Consecutive fixed-size leaves (scalars, fixed arrays) of a layout: one struct write at
    `offset` (their alignment padding included: zeros); items: (index into the message's
    values, count or 0 for a scalar). A tuple: unpacked per message on the node's hot path."""

    offset: int
    packer: struct.Struct
    items: tuple[tuple[int, int], ...]


@dataclass(frozen=True)
class _Layout:
    """One layout of a StreamEncoder: the template payload, the runs of fixed-size leaves and
    the variable parts rewritten per message: (index into the values, leaf, absolute offset of
    the data: a string's first byte, a sequence's first element; its size in bytes, fixed by
    the layout's key)."""

    template: bytes
    runs: tuple[_Run, ...]
    variable: tuple[tuple[int, Leaf, int, int], ...]
    fill: Callable[[bytearray, Any], None]


class StreamEncoder:
    """Messages of one type encoded one at a time (the node's publishers): :func:`encode`'s bytes
    for each message, without encode's per-column work on every call.

    A message's layout is fixed by its string lengths, sequence counts and string-sequence
    contents. The first message of a layout is encoded by :func:`encode` (m = 1), which also
    gives where each leaf lands (``positions``); that payload is kept as the layout's template,
    with one ``struct`` packer per run of fixed-size leaves (alignment padding as zero pad
    bytes). A later message of the same layout is the template with those runs, its sequences'
    elements and its strings written at encode's offsets; lengths, counts and padding stay the
    template's (test_cdr_columns compares the bytes with encode's on every output message of
    the thesis bags). A value struct refuses (an integer out of its field's range, a non-integer
    for an integer field) is encoded by encode, which raises its ValueError naming the field."""

    def __init__(self, store: Typestore, msgtype: str) -> None:
        self.store = store
        self.msgtype = msgtype
        self.leaves = layout(store, msgtype)
        self._names = frozenset(leaf.path for leaf in self.leaves)
        #: (leaf index, kind) of the variable-length leaves: a layout's key is, per such leaf, a
        #: sequence's length, a string's length in UTF-8, a string sequence's strings
        self._variable_kinds = tuple((i, leaf.kind) for i, leaf in enumerate(self.leaves) if leaf.kind in _VARIABLE)
        self._key: Callable[[Sequence[Any]], tuple[Any, ...]] = _compiled(
            "key", "L", ["return (" + "".join(f"len(L[{i}])," if kind == SEQUENCE else f"len(L[{i}].encode()),"
                                             if kind == STRING else f"L[{i}]," for i, kind in self._variable_kinds)
                         + ")"], {})
        self._layouts: dict[tuple[Any, ...], _Layout] = {}

    def payloads(self, columns: Mapping[str, Column], m: int) -> list[bytes]:
        """The CDR bytes of each of the m messages of `columns` (encode's columns)."""
        if columns.keys() != self._names:
            missing, extra = sorted(self._names - set(columns)), sorted(set(columns) - self._names)
            raise ValueError(f"{self.msgtype}: no column for field(s) {missing}" if missing else
                             f"{self.msgtype}: no such field(s) {extra}")
        starts = {path: np.cumsum(col.counts) - col.counts for path, col in columns.items()
                  if isinstance(col, Ragged)}
        cols = [(leaf, columns[leaf.path], starts.get(leaf.path)) for leaf in self.leaves]
        return [self.payload([_row_value(leaf, col, i, st) for leaf, col, st in cols]) for i in range(m)]

    def payload(self, values: Sequence[Any]) -> bytes:
        """One message from its leaf values in layout order (a string: str; a string sequence:
        a tuple of str; numbers: scalars or 1-D arrays)."""
        key = self._key(values)
        lay = self._layouts.get(key)
        if lay is None:
            return self._new_layout(key, values)
        buf = bytearray(lay.template)
        try:
            lay.fill(buf, values)
        except (struct.error, TypeError, ValueError, OverflowError):
            return self._encoded(values)[0]       # encode's bytes, or its ValueError
        return bytes(buf)

    def _encoded(self, values: Sequence[Any]) -> tuple[bytes, dict[str, np.ndarray]]:
        """encode (m = 1) of one message: its payload and the leaves' positions."""
        row: dict[str, Column] = {}
        for leaf, v in zip(self.leaves, values):
            if leaf.kind == STRING:
                row[leaf.path] = Strings.constant(v, 1)
            elif leaf.kind in (STRING_SEQUENCE, STRING_ARRAY):
                row[leaf.path] = Ragged(Strings.of(v), np.array([len(v)], dtype=np.int64))
            elif leaf.kind == SEQUENCE:
                flat = np.asarray(v).reshape(-1)
                row[leaf.path] = Ragged(flat, np.array([flat.size], dtype=np.int64))
            else:
                row[leaf.path] = np.asarray(v)[None, ...]
        positions: dict[str, np.ndarray] = {}
        return encode(self.store, self.msgtype, row, 1, positions=positions).payloads()[0], positions

    def _new_layout(self, key: tuple[Any, ...], values: Sequence[Any]) -> bytes:
        payload, positions = self._encoded(values)
        head = ENCAPSULATION_LE.size
        runs: list[_Run] = []
        variable: list[tuple[int, Leaf, int, int]] = []
        fmt, items, start, end = "<", [], -1, -1     # the open run: its format, items, start, end
        for i, leaf in enumerate(self.leaves):
            at = head + int(positions[leaf.path][0])
            if leaf.kind in (SCALAR, ARRAY):
                size = np.dtype(leaf.dtype).itemsize
                if start < 0:
                    start = end = at
                code = "?" if leaf.boolean else _STRUCT_CODES[str(leaf.dtype)]
                fmt += f"{at - end}x" * (at > end) + (f"{leaf.count}{code}" if leaf.kind == ARRAY else code)
                items.append((i, leaf.count if leaf.kind == ARRAY else 0))
                end = at + size * max(leaf.count, 1)
                continue
            if start >= 0:
                runs.append(_Run(start, struct.Struct(fmt), tuple(items)))
                fmt, items, start, end = "<", [], -1, -1
            if leaf.kind == STRING:
                variable.append((i, leaf, at + 4, len(values[i].encode())))
            elif leaf.kind == SEQUENCE:
                variable.append((i, leaf, at, len(values[i]) * np.dtype(leaf.dtype).itemsize))
        if start >= 0:
            runs.append(_Run(start, struct.Struct(fmt), tuple(items)))
        if len(self._layouts) >= MAX_STREAM_LAYOUTS:
            self._layouts.clear()
        self._layouts[key] = _Layout(payload, tuple(runs), tuple(variable), self._fill(runs, variable))
        return payload

    def _fill(self, runs: list[_Run], variable: list[tuple[int, Leaf, int, int]]) -> Callable[[bytearray, Any], None]:
        """The layout's writer fill(buf, L): every run packed by its struct (an array's items
        through ``_flat``), every string and sequence written at its offset (a sequence through
        ``_sequence_bytes``; its length is the layout's). Generated source, one statement per
        write, so a message costs no loop over its leaves. A string or sequence whose bytes are not
        the layout's size (a sequence value of another shape) raises ValueError (payload then
        falls back to encode)."""
        env: dict[str, Any] = {"_flat": _flat, "_sequence_bytes": _sequence_bytes}
        lines: list[str] = []
        for j, run in enumerate(runs):
            env[f"P{j}"] = run.packer.pack_into
            args = ", ".join(f"*_flat(L[{i}])" if count else f"L[{i}]" for i, count in run.items)
            lines.append(f"P{j}(buf, {run.offset}, {args})")
        if variable:            # through a memoryview: bytes of another size raise (a bytearray grows)
            lines.append("V = memoryview(buf)")
        for i, leaf, offset, size in variable:
            if leaf.kind == STRING:
                lines.append(f"V[{offset}:{offset + size}] = L[{i}].encode()")
            else:
                env[f"S{i}"] = (leaf, f"{self.msgtype}.{leaf.path}")
                lines.append(f"V[{offset}:{offset + size}] = _sequence_bytes(L[{i}], *S{i})")
        return _compiled("fill", "buf, L", lines or ["pass"], env)


def serialize(store: Typestore, msgtype: str, columns: Mapping[str, Column], m: int) -> list[bytes]:
    """Each message's CDR bytes (encode, then placed one after another)."""
    return encode(store, msgtype, columns, m).payloads()
