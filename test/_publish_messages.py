"""Child process of test_messages.py: publish given message values with rclpy until stopped.

Usage: python _publish_messages.py SPEC.json [SECONDS [NODE_NAME]]
SPEC.json: {"<topic>": {"type": "pkg/msg/Name", "tree": {...}}, ...} (msg_values trees; NaN and
Infinity as Python's json writes them). Publishes every message on its topic (reliable,
transient local) every 0.1 s, prints READY once the publishers exist, and exits after SECONDS
(default 60) or on SIGTERM/SIGINT. The node is NODE_NAME (default rsm_test_publisher). Runs on
the ROS_DOMAIN_ID of its environment.
"""

from __future__ import annotations

import json
import signal
import sys
import time
from pathlib import Path
from types import FrameType

import msg_values  # this script's directory (test/) is sys.path[0]
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from rover_stability.bag.typestore import typestore

NODE_NAME = "rsm_test_publisher"


def main(argv: list[str]) -> int:
    spec = json.loads(Path(argv[1]).read_text(encoding="utf-8"))
    seconds = float(argv[2]) if len(argv) > 2 else 60.0
    node_name = argv[3] if len(argv) > 3 else NODE_NAME
    store = typestore()
    stop = False

    def on_signal(signum: int, frame: FrameType | None) -> None:
        del signum, frame
        nonlocal stop
        stop = True

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    node = rclpy.create_node(node_name)
    qos = QoSProfile(
        depth=1,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    outgoing = []
    for topic, item in spec.items():
        msg = msg_values.to_rclpy(store, item["type"], item["tree"])
        outgoing.append((node.create_publisher(type(msg), topic, qos), msg))
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    print("READY", flush=True)
    deadline = time.monotonic() + seconds
    try:
        while not stop and time.monotonic() < deadline:
            for publisher, msg in outgoing:
                publisher.publish(msg)
            executor.spin_once(timeout_sec=0.1)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
