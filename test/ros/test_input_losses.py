"""ros/input_losses.py (ROS-free): lost input messages from publication sequence gaps, from
stamp gaps where the RMW gives no sequence numbers, and the diagnostics' WARN rule; counted on
sequences built here with known losses (the expected counts are the messages removed)."""
from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from rover_stability.ros.input_losses import (
    MIN_PERIOD_SAMPLES,
    LossCounter,
    losing,
    sequence_of,
)

PERIOD_NS = 10_000_000          # 100 Hz
T0 = 1_700_000_000 * 10**9


def test_sequence_gaps_count_exactly_the_missing_messages() -> None:
    rng = np.random.default_rng(3)
    kept = np.sort(rng.choice(np.arange(1, 2001), size=1500, replace=False))
    c = LossCounter()
    shown = sum(c.arrived(T0 + int(s) * PERIOD_NS, int(s)) for s in kept)
    # the messages before the first one received are not ours to count
    assert c.lost == shown == int(kept[-1] - kept[0] + 1) - kept.size
    assert c.received == kept.size and c.lost_by_stamp == 0


def test_a_second_publisher_and_a_restart_are_new_streams_not_losses() -> None:
    c = LossCounter()
    for s in range(1, 11):              # publisher A: 1..10 without loss
        c.arrived(T0 + s, s)
    for s in (1, 2, 3, 5):              # publisher B (or A restarted) from 1: 4 lost
        c.arrived(T0 + 100 + s, s)
    for s in (11, 14):                  # A goes on: 12 and 13 lost
        c.arrived(T0 + 200 + s, s)
    assert c.lost == 3 and c.lost_by_sequence == 3 and c.received == 16


def test_stamp_gaps_where_there_are_no_sequence_numbers() -> None:
    """Without sequence numbers: a stamp step above 1.5 periods counts round(step/period) - 1,
    with the period measured (median), and nothing before the period is known."""
    stamps = [T0 + k * PERIOD_NS for k in range(200)]
    removed = set(range(30, 33)) | {50} | set(range(120, 130)) | {3}     # 3: before the period is known
    c = LossCounter()
    for k, s in enumerate(stamps):
        if k not in removed:
            c.arrived(s, sequence_of({"publication_sequence_number": None}))
    assert k > MIN_PERIOD_SAMPLES
    assert c.lost == c.lost_by_stamp == len(removed) - 1
    # jitter of +-20 % is no loss; an out-of-order stamp is neither a loss nor a step
    c2 = LossCounter()
    rng = np.random.default_rng(1)
    for k in range(300):
        c2.arrived(T0 + k * PERIOD_NS + int(rng.uniform(-0.2, 0.2) * PERIOD_NS))
    c2.arrived(T0)
    assert c2.lost == 0 and c2.period_ns == pytest.approx(PERIOD_NS, rel=0.1)


def test_undecodable_messages_are_no_gap() -> None:
    """Bytes that did not decode (no stamp) still close their sequence number."""
    c = LossCounter()
    c.arrived(T0, 1)
    c.arrived(None, 2)
    c.arrived(T0 + 2, 3)
    c.arrived(None, None)           # no stamp, no number: counted, shows nothing
    assert (c.received, c.lost) == (4, 0)


def test_sequence_of_message_info() -> None:
    assert sequence_of({"publication_sequence_number": 17, "source_timestamp": 5}) == 17
    assert sequence_of({"publication_sequence_number": 0}) is None       # rmw: unsupported
    assert sequence_of({"publication_sequence_number": None}) is None
    assert sequence_of(None) is None


def test_period_counts_and_the_warn_rule() -> None:
    c = LossCounter()
    for s in range(1, 101):
        c.arrived(T0 + s * PERIOD_NS, s)
    assert c.period() == (100, 0)
    for s in range(101, 302):         # 150, 200, 250, 300 lost (2 %)
        if s % 50:
            c.arrived(T0 + s * PERIOD_NS, s)
    received, lost = c.period()
    assert (received, lost) == (197, 4) and c.lost == 4
    assert losing(received, lost, 0.01) and not losing(received, lost, 0.05)
    assert not losing(100, 0, 0.0) and losing(0, 5, 0.01)     # all lost is losing


@pytest.mark.parametrize("executor", ["events", "single_threaded"])
def test_raw_callbacks_get_bytes_and_sequence_numbers_under_both_executors(rclpy_context: Any,
                                                                             executor: str) -> None:
    """A raw subscription with spinner.WithMessageInfo gets (CDR bytes, MessageInfo) under the
    EventsExecutor (which hands a two-argument callback one (msg, info) tuple) and the
    SingleThreadedExecutor: the node's input path. Ten messages in order: sequence numbers 1..10
    and the published bytes (Fast DDS may append zeros up to a multiple of 4 bytes)."""
    import time

    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    from rover_stability.ros.spinner import WithMessageInfo, create_executor

    node = rclpy.create_node(f"losses_{executor}", context=rclpy_context)
    got: list[tuple[bytes, int]] = []
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(JointState, "/loss_test", WithMessageInfo(
        lambda data, info: got.append((data, sequence_of(info)))), qos, raw=True)
    pub = node.create_publisher(JointState, "/loss_test", qos)
    ex = create_executor(context=rclpy_context, kind=executor)
    ex.add_node(node)
    try:
        deadline = time.monotonic() + 10.0
        while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        payloads = [b"\x00\x01\x00\x00" + bytes(8) + b"\x00\x00\x00\x00" * 4 + bytes([k]) for k in range(10)]
        for p in payloads:
            pub.publish(p)
        while len(got) < 10 and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
    finally:
        ex.shutdown()
        node.destroy_node()
    assert [seq for _, seq in got] == list(range(1, 11))
    for (data, _), p in zip(got, payloads):       # as published, maybe zero-padded to a multiple of 4
        assert data[:len(p)] == p and data[len(p):] == bytes(len(data) - len(p)) and len(data) - len(p) < 4
