"""Authenticated state topics (issue 20 item 4), ROS-free: the wire format of the publication
fields, the key file, signing and verifying.

DDS-Security (SROS2) is not built into the Fast DDS of the Jazzy wheels, so any participant on
the robot's domain may publish /stability/margin. With a shared key (``auth_key_file`` of
stability_monitor and stability_supervisor) every StabilityMargin and AccelerationLimits the
monitor publishes carries an HMAC-SHA256 over the exact bytes that go on the wire.

The publication fields are the last three fields of both messages, in this order:
``uint64 sequence``, ``uint64 session_id``, ``uint8[32] auth_code``. In ROS 2 CDR (XCDR1) the
uint64 ``sequence`` is aligned to 8 bytes (relative to the end of the 4-byte encapsulation
header) and nothing follows the auth code, so they are the serialized message's last
:data:`TAIL_BYTES` bytes: sequence and session_id in the encapsulation's byte order, then the
code (no padding anywhere in the tail; the payload's length is a multiple of 4).

* Sender (:func:`sign`, or :class:`Publication` per topic): write sequence and session_id into
  the serialized bytes, zero the code, HMAC-SHA256 over those exact bytes, write the MAC into
  the last 32 bytes, publish the bytes as they are (rclpy ``publish(bytes)``). Bytes from
  rclpy's ``serialize_message`` may end in bytes past the message: cut them first
  (:func:`trim_to_tail`); bytes encoded column-wise (bag/cdr_columns.py) end with the code.
* Receiver (:func:`verify`): take the bytes as received (a raw subscription), zero the last 32
  bytes of a copy, compare the MAC with :func:`hmac.compare_digest`. Never serialize a message
  again to verify it: rclpy leaves alignment padding uninitialised, so the bytes would differ.

The acceptance rules (which verified message is newer than the last accepted) are the
supervisor's: supervisor/trust.py.
"""
from __future__ import annotations

import hashlib
import hmac
import os
import secrets
import stat
import struct
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

#: Bytes of the auth code (HMAC-SHA256's digest size).
MAC_BYTES = 32
#: Bytes of the publication tail: sequence (uint64), session_id (uint64), auth_code.
TAIL_BYTES = 8 + 8 + MAC_BYTES
#: The CDR encapsulation header's size and its identifiers (byte 1): 0 big-, 1 little-endian.
ENCAPSULATION_BYTES = 4
_CDR_BE, _CDR_LE = 0, 1
#: A key shorter than this is refused (bytes; RFC 2104: at least the hash's output length is
#: recommended, 16 bytes is the floor accepted here).
MIN_KEY_BYTES = 16
_ZERO_MAC = bytes(MAC_BYTES)


class KeyFileError(ValueError):
    """The auth key file cannot be used (the message says why)."""


def read_key_file(path: str | os.PathLike[str]) -> bytes:
    """The key in `path`: the file's bytes without a trailing newline (``\\n`` or ``\\r\\n``).

    KeyFileError when the file is not a regular file, may be read or written by its group or
    others (``mode & 0o077 != 0``: ``chmod 600`` it), cannot be read, or holds fewer than
    :data:`MIN_KEY_BYTES` bytes."""
    p = Path(path)
    try:
        st = p.stat()
    except OSError as exc:
        raise KeyFileError(f"{p}: {exc.strerror or exc}") from None
    if not stat.S_ISREG(st.st_mode):
        raise KeyFileError(f"{p}: not a regular file")
    mode = stat.S_IMODE(st.st_mode)
    if mode & 0o077:
        raise KeyFileError(f"{p}: mode {mode:04o} lets its group or others access the key; "
                           f"it must be readable only by its owner (chmod 600 {p})")
    try:
        key = p.read_bytes()
    except OSError as exc:
        raise KeyFileError(f"{p}: {exc.strerror or exc}") from None
    key = key[:-2] if key.endswith(b"\r\n") else key[:-1] if key.endswith(b"\n") else key
    if len(key) < MIN_KEY_BYTES:
        raise KeyFileError(f"{p}: the key has {len(key)} bytes, at least {MIN_KEY_BYTES} are needed "
                           f"(e.g. head -c 32 /dev/urandom | base64 > {p.name})")
    return key


def key_of_parameter(path: str) -> bytes | None:
    """The key of an ``auth_key_file`` parameter value: None for "" (unsigned), else
    :func:`read_key_file` (KeyFileError)."""
    return read_key_file(path) if path else None


def new_session_id() -> int:
    """A random, non-zero 64-bit session id (0 is the offline tools' "no session")."""
    while True:
        value = secrets.randbits(64)
        if value:
            return value


def _order(payload: bytes | bytearray | memoryview) -> str:
    """struct byte order of a serialized message ('<' or '>'); ValueError when it is too short
    to hold the tail or its encapsulation is not plain CDR."""
    if len(payload) < ENCAPSULATION_BYTES + TAIL_BYTES:
        raise ValueError(f"serialized message of {len(payload)} bytes: too short for the publication fields "
                         f"({ENCAPSULATION_BYTES + TAIL_BYTES} at least)")
    kind = payload[1]
    if payload[0] != 0 or kind not in (_CDR_BE, _CDR_LE):
        raise ValueError(f"serialized message: unknown CDR encapsulation {bytes(payload[:2]).hex()}")
    return "<" if kind == _CDR_LE else ">"


def mac(key: bytes, payload: bytes | bytearray | memoryview) -> bytes:
    """HMAC-SHA256 of `payload` with its last :data:`MAC_BYTES` bytes taken as zero (a zeroed
    copy through hmac.digest, the one-shot C path)."""
    zeroed = bytearray(payload)
    zeroed[-MAC_BYTES:] = _ZERO_MAC
    return hmac.digest(key, zeroed, hashlib.sha256)


def sign(payload: bytes | bytearray | memoryview, *, sequence: int, session_id: int,
         key: bytes | None) -> bytes:
    """The serialized message `payload` (its last fields the publication tail) with `sequence`
    and `session_id` written in and the auth code of `key` (all zero when None)."""
    buf = bytearray(payload)
    struct.pack_into(_order(buf) + "QQ", buf, len(buf) - TAIL_BYTES, sequence, session_id)
    buf[-MAC_BYTES:] = _ZERO_MAC if key is None else mac(key, buf)
    return bytes(buf)


def trim_to_tail(payload: bytes | bytearray | memoryview, session_id: int) -> bytes:
    """`payload` cut after its auth code, found by the message's session_id field holding
    `session_id` (non-zero; written into the message before it was serialized).

    rclpy's ``serialize_message`` sizes its buffer by Fast CDR's size estimate, which counts
    alignment that the encoding leaves out (an empty float64 sequence: an UNKNOWN margin's edge
    arrays), so the buffer may end in a few bytes past the message (uninitialised memory). The
    wire bytes must end with the auth code. ValueError when the session id is not found."""
    order = _order(payload)
    marker = struct.pack(order + "Q", session_id)
    pos = bytes(payload).rfind(marker)
    while pos >= 0 and (pos - ENCAPSULATION_BYTES) % 8:
        pos = bytes(payload).rfind(marker, 0, pos)
    end = pos + 8 + MAC_BYTES
    if session_id == 0 or pos < ENCAPSULATION_BYTES + 8 or end > len(payload):
        raise ValueError(f"serialized message: session id {session_id:016x} not found in its publication fields")
    return bytes(payload[:end])


@dataclass(frozen=True)
class Tail:
    """The publication fields of a serialized message."""

    sequence: int
    session_id: int
    auth_code: bytes


def tail(payload: bytes | bytearray | memoryview) -> Tail:
    """The publication fields of a serialized message (ValueError when it cannot hold them)."""
    order = _order(payload)
    sequence, session_id = struct.unpack_from(order + "QQ", payload, len(payload) - TAIL_BYTES)
    return Tail(sequence, session_id, bytes(payload[-MAC_BYTES:]))


def verify(key: bytes, payload: bytes | bytearray | memoryview) -> bool:
    """True when the auth code of the serialized message `payload` (the bytes as received) is
    the one `key` gives (constant-time comparison); False also for a payload too short."""
    if len(payload) < ENCAPSULATION_BYTES + TAIL_BYTES:
        return False
    return hmac.compare_digest(mac(key, payload), bytes(payload[-MAC_BYTES:]))


#: The node's one startup warning without a key.
UNKEYED_WARNING = ("auth_key_file is not set: any DDS participant on this domain may publish "
                   "/stability/margin and /stability/acceleration_limits (docs/reliability.md: Trust)")


@dataclass
class Publication:
    """The publication fields of one topic's messages since an activation: the session id
    (random, :func:`new_session_id`), the next sequence number (from 0) and the key (None:
    auth code zero). :meth:`stamp` fills a serialized message and counts it."""

    key: bytes | None
    session_id: int = field(default_factory=new_session_id)
    sequence: int = 0

    @classmethod
    def activation(cls, keys: Iterable[str], key: bytes | None) -> dict[str, Publication]:
        """One Publication per topic key for a new activation: one new session id, sequences from 0."""
        session_id = new_session_id()
        return {k: cls(key, session_id) for k in keys}

    def stamp(self, payload: bytes | bytearray | memoryview) -> bytes:
        """`payload` with this topic's next sequence number, the session id and the auth code."""
        out = sign(payload, sequence=self.sequence, session_id=self.session_id, key=self.key)
        self.sequence += 1
        return out
