"""The QoS profiles of the package's topics, defined once (the monitor's and the supervisor's)."""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: State topics (/stability/margin, /stability_supervisor/state): the newest message, kept for
#: late subscribers (RELIABLE + TRANSIENT_LOCAL, depth 1).
STATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)


def reliable_qos(depth: int) -> QoSProfile:
    """RELIABLE, VOLATILE, keep last `depth`: the numeric outputs, /diagnostics, commands."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
