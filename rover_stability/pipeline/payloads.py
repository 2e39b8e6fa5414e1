"""The one mapping from an input message to the pipeline's payload (attribute access only: a
decoded rosbags message and an rclpy message both fit), used by the node and the bag readers."""
from __future__ import annotations

from typing import Any

import numpy as np

from rover_stability.pipeline.input_stage import MessageKind
from rover_stability.pipeline.stamps import stamp_ns


def payload_of(kind: str, msg: Any) -> dict[str, Any]:
    """The pipeline payload (keyword arguments of on_joint_state/on_imu/on_terrain after the
    stamp) of a sensor_msgs/JointState, sensor_msgs/Imu or rover_stability_msgs/TerrainContact."""
    if kind == MessageKind.JOINT_STATES:
        return {"names": list(msg.name), "position": np.asarray(msg.position, dtype=float),
                "velocity": np.asarray(msg.velocity, dtype=float)}
    if kind == MessageKind.IMU:
        o, w, a = msg.orientation, msg.angular_velocity, msg.linear_acceleration
        return {"orientation_xyzw": [float(o.x), float(o.y), float(o.z), float(o.w)],
                "orientation_covariance0": float(msg.orientation_covariance[0]),
                "angular_velocity_body": [float(w.x), float(w.y), float(w.z)],
                "linear_acceleration_body": [float(a.x), float(a.y), float(a.z)]}
    if kind == MessageKind.TERRAIN:
        return {"ground_height": np.asarray(msg.ground_height, dtype=float),
                "slope_longitudinal": np.asarray(msg.slope_longitudinal, dtype=float),
                "slope_lateral": np.asarray(msg.slope_lateral, dtype=float),
                "contact_hint": np.asarray(msg.contact_hint, dtype=np.uint8)}
    raise ValueError(f"unknown message kind {kind!r}")


def pipeline_message(kind: str, msg: Any) -> tuple[str, int, dict[str, Any]]:
    """(kind, header stamp ns, payload) of a message, as StabilityPipeline.feed takes it."""
    return kind, stamp_ns(msg.header.stamp.sec, msg.header.stamp.nanosec), payload_of(kind, msg)
