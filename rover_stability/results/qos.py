"""The QoS of every topic the product offers or takes, defined once and ROS-free.

Each profile is a :class:`QosSpec` (keep-last history; reliability, durability, depth).
ros/qos.py turns one into an rclpy QoSProfile (node, replay, bench), :func:`to_rosbags` into the
rosbags Qos recorded in a bag's metadata (evaluate's outputs bag, the input bags, recordings).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class QosSpec:
    """A keep-last QoS profile: reliable (else best effort), transient_local (else volatile), depth;
    liveliness AUTOMATIC with the lease liveliness_lease (s; 0 = none, the DDS default: infinite)."""

    reliable: bool
    transient_local: bool
    depth: int
    liveliness_lease: float = 0.0


#: /stability/margin: the newest state, kept for late subscribers (a supervisor gets it at once).
MARGIN_QOS = QosSpec(reliable=True, transient_local=True, depth=1)


def state_qos(liveliness_lease: float) -> QosSpec:
    """MARGIN_QOS with an AUTOMATIC liveliness lease (s; 0 = none): what the monitor offers on
    /stability/margin and /stability/acceleration_limits (its parameter liveliness_lease) and what
    the supervisor requests on the margin (its liveliness_lease), so that the supervisor learns
    within the lease that a killed monitor's publisher is gone (the DDS graph keeps listing the dead
    participant until its own lease, 20 s in Fast DDS). DDS matches a publisher only when its lease
    is not longer than the subscriber's, and Fast DDS reports liveliness changes only to a
    subscriber that requests a finite lease."""
    return QosSpec(reliable=True, transient_local=True, depth=1, liveliness_lease=float(liveliness_lease))
#: Depth of the offered keep-last history recorded for the input topics of a bag.
INPUT_BAG_DEPTH = 100
#: The input topics as the bags record them offered: reliable, volatile, keep-last 100.
INPUT_BAG_QOS = QosSpec(reliable=True, transient_local=False, depth=INPUT_BAG_DEPTH)
#: History depth of the replay tool's publishers and subscribers (a fast replay must lose nothing).
REPLAY_DEPTH = 10000
REPLAY_QOS = QosSpec(reliable=True, transient_local=False, depth=REPLAY_DEPTH)


def output_qos(depth: int) -> QosSpec:
    """The numeric /stability/* outputs and /diagnostics: reliable, volatile, keep-last `depth`
    (parameter output_depth)."""
    return QosSpec(reliable=True, transient_local=False, depth=int(depth))


def input_qos(reliability: str, depth: int) -> QosSpec:
    """The node's subscriptions: volatile, keep-last `depth` (input_depth), best effort (the
    sensor-data QoS) unless `reliability` is "reliable" (input_reliability)."""
    return QosSpec(reliable=reliability == "reliable", transient_local=False, depth=int(depth))


def to_rosbags(spec: QosSpec) -> Any:
    """The rosbags Qos of a spec (deadline, lifespan and lease unset, liveliness automatic)."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    unset = QosTime(0, 0)
    return Qos(history=QosHistory.KEEP_LAST, depth=spec.depth,
               reliability=QosReliability.RELIABLE if spec.reliable else QosReliability.BEST_EFFORT,
               durability=QosDurability.TRANSIENT_LOCAL if spec.transient_local else QosDurability.VOLATILE,
               deadline=unset, lifespan=unset, liveliness=QosLiveliness.AUTOMATIC,
               liveliness_lease_duration=unset, avoid_ros_namespace_conventions=False)
