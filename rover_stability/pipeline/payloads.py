"""The one mapping from an input message to the pipeline's payload (attribute access only: a
decoded rosbags message and an rclpy message both fit), used by the node and the bag readers."""
from __future__ import annotations

from typing import Any

import numpy as np

from rover_stability.pipeline.input_stage import MessageKind
from rover_stability.pipeline.stamps import stamp_ns


def payload_of(kind: str, msg: Any) -> dict[str, Any]:
    """The pipeline payload (keyword arguments of on_joint_state/on_imu/on_terrain/on_grid_map/
    on_odometry after the stamp) of a sensor_msgs/JointState, sensor_msgs/Imu,
    rover_stability_msgs/TerrainContact, grid_map_msgs/GridMap or nav_msgs/Odometry."""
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
    if kind == MessageKind.GRID_MAP:
        info, pose = msg.info, msg.info.pose
        return {"frame_id": str(msg.header.frame_id), "resolution": float(info.resolution),
                "length_x": float(info.length_x), "length_y": float(info.length_y),
                "position_xy": [float(pose.position.x), float(pose.position.y)],
                "orientation_xyzw": [float(pose.orientation.x), float(pose.orientation.y),
                                     float(pose.orientation.z), float(pose.orientation.w)],
                "layers": [str(x) for x in msg.layers],
                "data": [{"labels": [str(d.label) for d in a.layout.dim], "sizes": [int(d.size) for d in a.layout.dim],
                          "data_offset": int(a.layout.data_offset), "data": np.asarray(a.data, dtype=np.float32)}
                         for a in msg.data],
                "outer_start_index": int(msg.outer_start_index), "inner_start_index": int(msg.inner_start_index)}
    if kind == MessageKind.ODOMETRY:
        p, o = msg.pose.pose.position, msg.pose.pose.orientation
        return {"frame_id": str(msg.header.frame_id), "position": [float(p.x), float(p.y), float(p.z)],
                "orientation_xyzw": [float(o.x), float(o.y), float(o.z), float(o.w)]}
    raise ValueError(f"unknown message kind {kind!r}")


def pipeline_message(kind: str, msg: Any) -> tuple[str, int, dict[str, Any]]:
    """(kind, header stamp ns, payload) of a message, as StabilityPipeline.feed takes it."""
    return kind, stamp_ns(msg.header.stamp.sec, msg.header.stamp.nanosec), payload_of(kind, msg)
