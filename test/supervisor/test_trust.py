"""supervisor/trust.py without DDS: which signed margins the supervisor acts on. Payloads are
rosbags' CDR of StabilityMargin (an independent serializer) signed by results/authentication.py."""
from __future__ import annotations

import msg_values
import pytest

from rover_stability.bag.typestore import typestore
from rover_stability.results import authentication as auth
from rover_stability.supervisor.trust import Refusal, TrustGate, header_stamp_ns

KEY = b"k" * 32
MARGIN = "rover_stability_msgs/msg/StabilityMargin"


def margin_bytes(stamp_ns: int, *, sequence: int, session: int, key: bytes | None = KEY) -> bytes:
    store = typestore()
    tree = msg_values.sample_tree(store, MARGIN, 1)
    tree["header"]["stamp"] = {"sec": stamp_ns // 10**9, "nanosec": stamp_ns % 10**9}
    raw = bytes(store.serialize_cdr(msg_values.to_rosbags(store, MARGIN, tree), MARGIN))
    return auth.sign(raw, sequence=sequence, session_id=session, key=key)


def test_header_stamp_of_the_bytes() -> None:
    assert header_stamp_ns(margin_bytes(1_700_000_000_123_456_789, sequence=0, session=1)) == 1_700_000_000_123_456_789


def test_within_a_session_only_a_greater_sequence_is_taken() -> None:
    gate = TrustGate(KEY)
    t0 = 10**18
    assert gate.check(margin_bytes(t0, sequence=5, session=7)).accepted       # the first verified one
    dup = gate.check(margin_bytes(t0, sequence=5, session=7))
    older = gate.check(margin_bytes(t0 + 10**9, sequence=4, session=7))      # a newer stamp does not help
    assert (dup.refusal, older.refusal) == (Refusal.SEQUENCE, Refusal.SEQUENCE)
    assert "sequence 4" in older.reason and "not after 5" in older.reason
    assert gate.check(margin_bytes(t0 - 10**9, sequence=9, session=7)).accepted   # skipping is fine (losses)
    assert (gate.accepted, gate.refused[Refusal.SEQUENCE], gate.refused_total) == (2, 2, 2)


def test_another_session_replaces_only_with_a_newer_stamp() -> None:
    gate = TrustGate(KEY)
    t0 = 10**18
    assert gate.check(margin_bytes(t0, sequence=100, session=1)).accepted
    stale = gate.check(margin_bytes(t0, sequence=0, session=2))               # equal stamp: not newer
    assert stale.refusal == Refusal.SESSION and "not after" in stale.reason
    restarted = gate.check(margin_bytes(t0 + 1, sequence=0, session=2))       # a restarted monitor
    assert restarted.accepted and "replaces" in restarted.reason and gate.sessions == 1
    assert gate.check(margin_bytes(t0 + 2, sequence=1, session=2)).accepted
    # the old session's messages (a replay of recorded ones) are older than the last accepted
    assert gate.check(margin_bytes(t0, sequence=101, session=1)).refusal == Refusal.SESSION
    assert gate.last is not None and (gate.last.session_id, gate.last.sequence) == (2, 1)


@pytest.mark.parametrize("key", [None, b"not the supervisor's key, 32 byt"])
def test_unsigned_or_foreign_codes_are_refused_whatever_their_sequence(key: bytes | None) -> None:
    gate = TrustGate(KEY)
    assert gate.check(margin_bytes(10**18, sequence=0, session=1)).accepted
    for seq in (1, 2, 10**6):
        v = gate.check(margin_bytes(10**18 + seq, sequence=seq, session=1, key=key))
        assert v.refusal == Refusal.AUTH_CODE and "auth_code does not verify" in v.reason
    assert gate.check(b"\x00\x01\x00\x00" + bytes(20)).refusal == Refusal.MALFORMED
    assert gate.refused == {Refusal.AUTH_CODE: 3, Refusal.MALFORMED: 1, Refusal.SEQUENCE: 0, Refusal.SESSION: 0}
    # nothing refused moved the last accepted message
    assert gate.last is not None and gate.last.sequence == 0
    assert gate.check(margin_bytes(10**18 + 5, sequence=1, session=1)).accepted
