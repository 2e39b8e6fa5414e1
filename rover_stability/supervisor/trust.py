"""Which authenticated margins (and acceleration limits) the supervisor acts on (issue 20 item 4),
ROS-free: the session and sequence acceptance rules over the bytes as received. The wire format
(publication tail, HMAC-SHA256) is results/authentication.py.

One :class:`TrustGate` per topic. A message is accepted when

1. it is a serialized message long enough to hold the publication fields (else
   :attr:`Refusal.MALFORMED`),
2. its auth code verifies with the key (else :attr:`Refusal.AUTH_CODE`), and
3. it is newer than the last accepted one: of the same session, its sequence is greater
   (else :attr:`Refusal.SEQUENCE`: a duplicate or a replayed older message); of another
   session (a restarted monitor), its header stamp is later than the last accepted message's
   (else :attr:`Refusal.SESSION`), and then its session replaces the old one.

The first verified message is accepted (the supervisor's age check by header stamp,
governor.GovernorConfig.margin_timeout, still applies). A refused message counts as no message:
the governor sees no new margin and stops after margin_timeout.
"""
from __future__ import annotations

import enum
import struct
from dataclasses import dataclass, field

from rover_stability.pipeline.stamps import stamp_ns
from rover_stability.results import authentication as auth


class Refusal(enum.StrEnum):
    """Why a message was refused (the /diagnostics counter's name)."""

    MALFORMED = "malformed"
    AUTH_CODE = "auth_code"
    SEQUENCE = "sequence"
    SESSION = "session"


@dataclass(frozen=True)
class Verdict:
    """The gate's answer: refusal None = accepted; reason: why refused, or for an accepted
    message of a new session the replacement ("" otherwise)."""

    refusal: Refusal | None
    reason: str = ""

    @property
    def accepted(self) -> bool:
        return self.refusal is None


@dataclass(frozen=True)
class Accepted:
    """The last accepted message's session, sequence and header stamp (int ns)."""

    session_id: int
    sequence: int
    stamp_ns: int


def header_stamp_ns(payload: bytes | bytearray | memoryview) -> int:
    """The header stamp (int ns) of a serialized message whose first field is a std_msgs/Header
    (builtin_interfaces/Time sec int32, nanosec uint32 right after the encapsulation header)."""
    order = "<" if payload[1] == 1 else ">"
    sec, nanosec = struct.unpack_from(order + "iI", payload, auth.ENCAPSULATION_BYTES)
    return stamp_ns(sec, nanosec)


@dataclass
class TrustGate:
    """Acceptance of one authenticated topic (see the module docstring); `what` names the topic's
    messages in reasons ("margin"). Counts accepted messages, refusals by kind and session
    changes."""

    key: bytes
    what: str = "margin"
    last: Accepted | None = None
    accepted: int = 0
    sessions: int = 0
    refused: dict[Refusal, int] = field(default_factory=lambda: {r: 0 for r in Refusal})

    def check(self, payload: bytes | bytearray | memoryview) -> Verdict:
        """Accept or refuse the serialized message `payload` (the bytes as received)."""
        try:
            tail = auth.tail(payload)
        except ValueError as exc:
            return self._refuse(Refusal.MALFORMED, f"{self.what} refused: {exc}")
        if not auth.verify(self.key, payload):
            return self._refuse(Refusal.AUTH_CODE, f"{self.what} refused: auth_code does not verify "
                                                   f"(session {tail.session_id:016x}, sequence {tail.sequence})")
        stamp = header_stamp_ns(payload)
        last = self.last
        reason = ""
        if last is not None and tail.session_id == last.session_id:
            if tail.sequence <= last.sequence:
                return self._refuse(Refusal.SEQUENCE, f"{self.what} refused: sequence {tail.sequence} of session "
                                                      f"{tail.session_id:016x} not after {last.sequence}")
        elif last is not None:
            if stamp <= last.stamp_ns:
                return self._refuse(Refusal.SESSION, f"{self.what} refused: session {tail.session_id:016x} "
                                                     f"stamped {stamp} ns, not after the last accepted "
                                                     f"{last.stamp_ns} ns (session {last.session_id:016x})")
            self.sessions += 1
            reason = f"new session {tail.session_id:016x} replaces {last.session_id:016x}"
        self.last = Accepted(tail.session_id, tail.sequence, stamp)
        self.accepted += 1
        return Verdict(None, reason)

    def _refuse(self, refusal: Refusal, reason: str) -> Verdict:
        self.refused[refusal] += 1
        return Verdict(refusal, reason)

    @property
    def refused_total(self) -> int:
        return sum(self.refused.values())
