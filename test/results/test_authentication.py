"""results/authentication.py without DDS: the publication tail of StabilityMargin and
AccelerationLimits as rosbags serializes them (an independent serializer), the HMAC against
hashlib computed here over the bytes with the code zeroed, tampering, the key file's rules."""
from __future__ import annotations

import hashlib
import hmac
import os
import struct
from pathlib import Path

import msg_values
import numpy as np
import pytest

from rover_stability.bag.typestore import typestore
from rover_stability.results import authentication as auth

KEY = b"0123456789abcdef0123456789abcdef"
TYPES = ("rover_stability_msgs/msg/StabilityMargin", "rover_stability_msgs/msg/AccelerationLimits")


def payload(typename: str, seed: int = 3, **fields: object) -> bytes:
    """Non-trivial CDR bytes of `typename` by rosbags (sample values, `fields` overriding)."""
    store = typestore()
    tree = msg_values.sample_tree(store, typename, seed)
    tree.update(fields)
    return bytes(store.serialize_cdr(msg_values.to_rosbags(store, typename, tree), typename))


def decoded(typename: str, data: bytes) -> dict[str, object]:
    store = typestore()
    return msg_values.to_tree(store, typename, store.deserialize_cdr(data, typename))


@pytest.mark.parametrize("typename", TYPES)
def test_sign_writes_the_last_three_fields_and_an_hmac_of_the_bytes_with_a_zero_code(typename: str) -> None:
    raw = payload(typename)
    signed = auth.sign(raw, sequence=2**63 + 5, session_id=0xDEADBEEF01, key=KEY)
    assert len(signed) == len(raw) and signed[:-auth.TAIL_BYTES] == raw[:-auth.TAIL_BYTES]
    tree = decoded(typename, signed)
    before = decoded(typename, raw)
    auth_fields = ("sequence", "session_id", "auth_code")
    assert tree["sequence"] == 2**63 + 5 and tree["session_id"] == 0xDEADBEEF01
    # every other field as it was
    msg_values.assert_equal_trees({k: v for k, v in before.items() if k not in auth_fields},
                                  {k: v for k, v in tree.items() if k not in auth_fields}, typename)
    # the code: HMAC-SHA256 over the bytes with the code zeroed, by hand
    zeroed = signed[:-32] + bytes(32)
    assert bytes(tree["auth_code"]) == hmac.new(KEY, zeroed, hashlib.sha256).digest()
    assert struct.unpack_from("<QQ", signed, len(signed) - 48) == (2**63 + 5, 0xDEADBEEF01)
    assert auth.verify(KEY, signed)
    assert auth.tail(signed) == auth.Tail(2**63 + 5, 0xDEADBEEF01, bytes(tree["auth_code"]))


@pytest.mark.parametrize("typename", TYPES)
def test_any_changed_byte_wrong_key_or_no_code_fails_to_verify(typename: str) -> None:
    signed = auth.sign(payload(typename, seed=7), sequence=1, session_id=9, key=KEY)
    rng = np.random.default_rng(20)
    for i in sorted(set(rng.integers(0, len(signed), 40).tolist()) | {4, len(signed) - 48, len(signed) - 1}):
        tampered = bytearray(signed)
        tampered[i] ^= 0x01
        assert not auth.verify(KEY, bytes(tampered)), i
    assert not auth.verify(b"another key of 32 bytes, exactly", signed)
    unsigned = auth.sign(signed, sequence=1, session_id=9, key=None)
    assert unsigned[-32:] == bytes(32) and not auth.verify(KEY, unsigned)
    assert not auth.verify(KEY, signed[:40])
    with pytest.raises(ValueError, match="too short"):
        auth.tail(signed[:40])
    with pytest.raises(ValueError, match="encapsulation"):
        auth.tail(b"\x00\x07" + signed[2:])


def test_a_signed_message_of_another_length_keeps_its_fields() -> None:
    """Strings and sequences of any length before the tail: the tail stays the last 48 bytes
    (the uint64 alignment puts it there, no trailing padding)."""
    typename = TYPES[0]
    for n in range(6):
        raw = payload(typename, seed=n, reason="x" * n, edge_names=["rf-lf"] * (n % 3),
                      edge_margin=np.arange(n % 3, dtype=np.float64),
                      edge_margin_per_weight=np.arange(n % 3, dtype=np.float64))
        assert len(raw) % 4 == 0
        signed = auth.sign(raw, sequence=n, session_id=n + 100, key=KEY)
        tree = decoded(typename, signed)
        assert (tree["sequence"], tree["session_id"], tree["reason"]) == (n, n + 100, "x" * n)
        assert auth.verify(KEY, signed)


def test_publication_counts_per_topic_with_one_session_per_activation() -> None:
    pubs = auth.Publication.activation(("margin", "acceleration_limits"), KEY)
    raw = payload(TYPES[0])
    tails = [auth.tail(pubs["margin"].stamp(raw)) for _ in range(3)]
    other = auth.tail(pubs["acceleration_limits"].stamp(payload(TYPES[1])))
    assert [t.sequence for t in tails] == [0, 1, 2] and other.sequence == 0
    assert len({t.session_id for t in tails} | {other.session_id}) == 1 and tails[0].session_id != 0
    again = auth.Publication.activation(("margin",), None)
    assert again["margin"].session_id not in (0, tails[0].session_id)
    assert again["margin"].stamp(raw)[-32:] == bytes(32)


def key_file(tmp_path: Path, content: bytes, mode: int) -> Path:
    p = tmp_path / "key"
    p.write_bytes(content)
    os.chmod(p, mode)
    return p


def test_key_file_readable_only_by_its_owner(tmp_path: Path) -> None:
    assert auth.read_key_file(key_file(tmp_path, KEY + b"\n", 0o600)) == KEY
    assert auth.read_key_file(key_file(tmp_path, KEY + b"\r\n", 0o400)) == KEY
    assert auth.read_key_file(key_file(tmp_path, KEY, 0o700)) == KEY
    assert auth.key_of_parameter("") is None
    for mode in (0o640, 0o604, 0o660, 0o644, 0o602, 0o620):
        with pytest.raises(auth.KeyFileError, match="readable only by its owner"):
            auth.read_key_file(key_file(tmp_path, KEY, mode))
    with pytest.raises(auth.KeyFileError, match="at least 16"):
        auth.read_key_file(key_file(tmp_path, b"short\n", 0o600))
    with pytest.raises(auth.KeyFileError, match="No such file"):
        auth.key_of_parameter(str(tmp_path / "missing"))
    with pytest.raises(auth.KeyFileError, match="not a regular file"):
        auth.read_key_file(tmp_path)


def test_rclpy_buffers_are_cut_to_the_message_before_signing() -> None:
    """rclpy's serialize_message may size its buffer past the message (an UNKNOWN margin's empty
    float64 sequences): trim_to_tail cuts it at the auth code, found by the session id, so the
    signed bytes are exactly the CDR rosbags reads (its size check is strict) and verify. (The
    node publishes cdr_columns' exact bytes; this serves a publisher of rclpy messages, as the
    trust tests' rig.)"""
    from rclpy.serialization import serialize_message

    from rover_stability.ros import conversions as conv
    from rover_stability_msgs.msg import AccelerationLimits, StabilityMargin

    pubs = auth.Publication.activation(("margin", "acceleration_limits"), KEY)
    nan = float("nan")
    unknown = StabilityMargin(margin=[nan] * 4, margin_per_weight=[nan] * 4, margin_min=nan,
                              margin_min_per_weight=nan, time_to_tip=nan, level=StabilityMargin.UNKNOWN,
                              reason="no imu received", convention="physical", criterion="thesis_moment")
    limits = AccelerationLimits(ax_min=nan, ax_max=nan, ay_min=nan, ay_max=nan, level=0.02)
    lengths = []
    for key, msg in (("margin", unknown), ("acceleration_limits", limits)):
        msg.header.stamp = conv.time_msg(1_700_000_000_000_000_001)
        msg.header.frame_id = "base_stabilized"
        pub = pubs[key]
        msg.session_id = pub.session_id
        raw = serialize_message(msg)
        signed = pub.stamp(auth.trim_to_tail(raw, pub.session_id))
        typename = f"rover_stability_msgs/msg/{type(msg).__name__}"
        tree = decoded(typename, signed)                       # raises on a size mismatch
        assert (tree["sequence"], tree["session_id"]) == (0, pub.session_id) and auth.verify(KEY, signed)
        lengths.append((key, len(raw), len(signed)))
        with pytest.raises(ValueError, match="not found"):
            auth.trim_to_tail(raw, pub.session_id ^ 1)
    assert any(n_raw > n for _, n_raw, n in lengths), lengths   # the case this guards against occurs
