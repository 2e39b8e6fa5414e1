"""rclpy QoS profiles of the product's topics, from their one definition (results/qos.py)."""
from __future__ import annotations

from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy

from rover_stability.results.qos import MARGIN_QOS, QosSpec, output_qos


def to_rclpy(spec: QosSpec) -> QoSProfile:
    """The rclpy QoSProfile of a spec (keep-last; AUTOMATIC liveliness with the spec's lease when
    it has one, else the RMW's default)."""
    profile = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=spec.depth,
                         reliability=ReliabilityPolicy.RELIABLE if spec.reliable else ReliabilityPolicy.BEST_EFFORT,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL if spec.transient_local
                         else DurabilityPolicy.VOLATILE)
    if spec.liveliness_lease > 0:
        profile.liveliness = LivelinessPolicy.AUTOMATIC
        profile.liveliness_lease_duration = Duration(nanoseconds=round(spec.liveliness_lease * 1e9))
    return profile


#: State topics (/stability/margin, /stability/acceleration_limits, /stability_supervisor/state):
#: the newest message, kept for late subscribers (RELIABLE + TRANSIENT_LOCAL, depth 1).
STATE_QOS = to_rclpy(MARGIN_QOS)


def reliable_qos(depth: int) -> QoSProfile:
    """RELIABLE, VOLATILE, keep last `depth` (results.qos.output_qos): the numeric outputs,
    /diagnostics, the supervisor's commands and lock."""
    return to_rclpy(output_qos(depth))
