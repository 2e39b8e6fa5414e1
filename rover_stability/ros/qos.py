"""rclpy QoS profiles of the product's topics, from their one definition (results/qos.py)."""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from rover_stability.results.qos import QosSpec


def to_rclpy(spec: QosSpec) -> QoSProfile:
    """The rclpy QoSProfile of a spec (keep-last)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=spec.depth,
                      reliability=ReliabilityPolicy.RELIABLE if spec.reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if spec.transient_local
                      else DurabilityPolicy.VOLATILE)
