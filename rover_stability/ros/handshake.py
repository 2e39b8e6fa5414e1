"""The probe handshake: proof that a running stability_monitor has matched this process both ways.

DDS matches the two ends of a topic independently, so seeing the monitor's endpoints from here
does not mean its writers have matched our readers yet (the first outputs could be lost). The
probe is a joint state that no cycle can use (one joint named :data:`PROBE_JOINT`, stamped
before any real input): the monitor answers it with an UNKNOWN margin of the same stamp
("joint_states lacks joint ..."), which proves the path joint_states -> monitor -> margin, and it
leaves the pipeline as it was (the stamp guard and the estimators accept nothing of it; the next
real joint state replaces it). All of our readers were announced together, before the probe.
"""
from __future__ import annotations

from typing import Any

from rover_stability.pipeline.stamps import split_ns

#: The name of the probe's only joint (the monitor logs "lacks joint ..." once).
PROBE_JOINT = "rover_stability_probe"


def probe_message(stamp_ns: int) -> Any:
    """The probe: a sensor_msgs/JointState with one unknown joint, stamped `stamp_ns`."""
    from builtin_interfaces.msg import Time
    from sensor_msgs.msg import JointState

    sec, nanosec = split_ns(stamp_ns)
    msg = JointState()
    msg.header.stamp = Time(sec=sec, nanosec=nanosec)
    msg.name = [PROBE_JOINT]
    msg.position = [0.0]
    msg.velocity = [0.0]
    return msg
