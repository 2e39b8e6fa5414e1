"""The topics and services of the two nodes, as a table (ROS-free): the single source of
docs/reference.md's topic tables (tools/reference_docs.py).

Each :class:`TopicSpec` names a topic by its default name (the parameter that renames it, if
any), its type, its QoS in words, whether the node subscribes or publishes it, when, and what it
carries. test/test_docs.py checks the monitor's outputs against the output mapping
(results/messages.OUTPUT_TOPICS: name and type) so that the table cannot drift from the code.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass


class Direction(enum.StrEnum):
    """What a node does with a topic or service."""

    SUBSCRIBED = "subscribed"
    PUBLISHED = "published"
    SERVICE = "service"


@dataclass(frozen=True)
class TopicSpec:
    """One topic (or service) of a node. `name`: the default name; `parameter`: the parameter
    that sets it ("" when remapping is the way); `qos`: in words; `when`: when it is published
    or what it is needed for; `content`: what it carries (units, frames)."""

    name: str
    type: str
    direction: Direction
    qos: str
    when: str
    content: str
    parameter: str = ""


_SENSOR_QOS = "sensor data: best effort, keep last 5, volatile (`input_reliability`, `input_depth`)"
_OUTPUT_QOS = "reliable, keep last 10 (`output_depth`), volatile"
_STATE_QOS = "reliable, **transient local, depth 1**"

#: The stability_monitor's topics: inputs, then outputs in publish order (the margin last), then
#: the node's own (markers, diagnostics).
MONITOR_TOPICS: tuple[TopicSpec, ...] = (
    TopicSpec("/joint_states", "sensor_msgs/msg/JointState", Direction.SUBSCRIBED, _SENSOR_QOS,
              "every cycle (one cycle per joint state)",
              "the 12 joints by name (`joint_names`); position (rad) and velocity (rad/s) required, extra "
              "joints ignored", "joint_states_topic"),
    TopicSpec("/imu/data", "sensor_msgs/msg/Imu", Direction.SUBSCRIBED, _SENSOR_QOS,
              "when `attitude_source` or `acceleration_source` is `imu`",
              "REP 145: orientation of the platform in a gravity-aligned world frame "
              "(`orientation_covariance[0] = -1`: none, refused), angular velocity and specific force in "
              "the IMU frame (`imu_mounting_*`)", "imu_topic"),
    TopicSpec("/terrain", "rover_stability_msgs/msg/TerrainContact", Direction.SUBSCRIBED, _SENSOR_QOS,
              "optional with `terrain_source: auto` (the support plane stands in while it is missing or stale)",
              "ground height (m), slopes (rad) and contact hints under each wheel, RF, RR, LF, LR",
              "terrain_topic"),
    TopicSpec("/elevation_map", "grid_map_msgs/msg/GridMap", Direction.SUBSCRIBED, _SENSOR_QOS,
              "with `terrain_source` `grid_map` or `auto`",
              "the elevation map (`grid_map_layer`; normal layers optional): per-wheel heights and slopes "
              "(docs/grid_map_terrain.md)", "grid_map_topic"),
    TopicSpec("/odom", "nav_msgs/msg/Odometry", Direction.SUBSCRIBED, _SENSOR_QOS,
              "with the elevation map", "base_link's pose in the map's frame (the same `header.frame_id`)",
              "odom_topic"),
    TopicSpec("/stability/normal_forces", "rover_stability_msgs/msg/NormalForces", Direction.PUBLISHED,
              _OUTPUT_QOS, "known cycles only",
              "normal force per wheel (N), contact flags, contact case"),
    TopicSpec("/stability/universal_moment", "rover_stability_msgs/msg/UniversalMoment", Direction.PUBLISHED,
              _OUTPUT_QOS, "known cycles only",
              "the attitude the model used (rad, REP 103), universal force (N) and moment (N*m) and the "
              "moment's parts: gravity, inertial, normal forces, joint torques"),
    TopicSpec("/stability/critical_moments", "rover_stability_msgs/msg/CriticalMoments", Direction.PUBLISHED,
              _OUTPUT_QOS, "known cycles only",
              "critical moment per rectangle side (N*m; NaN for a side that is not an edge of the support) "
              "and the normal forces each assumes; the support polygon's edges and their margins"),
    TopicSpec("/stability/joint_torques", "sensor_msgs/msg/JointState", Direction.PUBLISHED, _OUTPUT_QOS,
              "known cycles only",
              "`name` = `joint_names`, `effort` = the 12 generalized joint torques (N*m)"),
    TopicSpec("/stability/criteria", "rover_stability_msgs/msg/StabilityCriteria", Direction.PUBLISHED,
              _OUTPUT_QOS, "known cycles only",
              "peer criteria per edge and their minima: Force-Angle (N), static, normalised energy and "
              "dynamic stability margins (m); `time_to_tip`"),
    TopicSpec("/stability/acceleration_limits", "rover_stability_msgs/msg/AccelerationLimits",
              Direction.PUBLISHED, _STATE_QOS, "every cycle, just before the margin",
              "the admissible acceleration envelope `ax_min, ax_max, ay_min, ay_max` (m/s^2, +-Inf "
              "unbounded, NaN when UNKNOWN), the edge bounding each, the measured acceleration and the "
              "minimum edge's slopes"),
    TopicSpec("/stability/margin", "rover_stability_msgs/msg/StabilityMargin", Direction.PUBLISHED,
              _STATE_QOS, "every cycle, last",
              "the margins (N*m and m) of every edge of the support polygon, their minimum and its edge, "
              "the support, `tipping`, level, reason, criterion, convention, terrain source, `time_to_tip`; "
              "UNKNOWN: NaN margins"),
    TopicSpec("/stability/margin_sensitivity", "rover_stability_msgs/msg/MarginSensitivity", Direction.PUBLISHED,
              _OUTPUT_QOS, "at `sensitivity_rate_hz` when a new known cycle ran",
              "d margin_min_per_weight / d joint (m/rad) of the eight reconfigurable joints, the active edge, "
              "valid (docs/advisor.md)"),
    TopicSpec("/stability/markers", "visualization_msgs/msg/MarkerArray", Direction.PUBLISHED, _OUTPUT_QOS,
              "at `markers_rate_hz` when a new cycle ran",
              "support polygon, contacts, normal forces, centre of mass, universal force, level (RViz2, "
              "Foxglove)"),
    TopicSpec("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", Direction.PUBLISHED, _OUTPUT_QOS,
              "every `diagnostics_period`",
              "`stability_monitor: inputs` (per input: rate, age of the newest stamp, received, refused, lost since "
              "activation; WARN while losses exceed `loss_warn_fraction`) and "
              "`stability_monitor: stability` (cycles, UNKNOWN cycles, compute time, tilt discrepancy, level, "
              "reason, terrain source); OK/WARN/ERROR/STALE for OK/WARN/ALARM/UNKNOWN"),
    TopicSpec("~/advise_configuration", "rover_stability_msgs/srv/AdviseConfiguration", Direction.SERVICE,
              "service", "on request",
              "the joint configuration (within the limits and the largest change) that maximises the minimum "
              "edge margin on the newest cycle, its predicted attitude, support and margins (docs/advisor.md)"),
)

#: The stability_supervisor's topics and services.
SUPERVISOR_TOPICS: tuple[TopicSpec, ...] = (
    TopicSpec("/cmd_vel_in", "geometry_msgs/msg/TwistStamped (or Twist)", Direction.SUBSCRIBED,
              "reliable, keep last 10", "every command", "the command to govern", "cmd_vel_in_topic"),
    TopicSpec("/stability/margin", "rover_stability_msgs/msg/StabilityMargin", Direction.SUBSCRIBED,
              "reliable, transient local, depth 1", "every margin", "level, `margin_min_per_weight`, edge, stamp",
              "margin_topic"),
    TopicSpec("/stability/acceleration_limits", "rover_stability_msgs/msg/AccelerationLimits",
              Direction.SUBSCRIBED, "reliable, transient local, depth 1", "for LIMIT", "the envelope",
              "limits_topic"),
    TopicSpec("/cmd_vel", "geometry_msgs/msg/TwistStamped (or Twist)", Direction.PUBLISHED, "reliable, keep last 10",
              "one per input command; zeros at `stop_publish_rate` while STOP and the input is silent",
              "the governed command", "cmd_vel_out_topic"),
    TopicSpec("~/state", "rover_stability_msgs/msg/SupervisorState", Direction.PUBLISHED,
              "reliable, **transient local, depth 1**", "on every change and every `state_period`",
              "action (PASS/SLOW/LIMIT/STOP), enabled, scale, the limits applied, the limiting edge, reason, "
              "the margin's stamp, level and value"),
    TopicSpec("/stability/lock", "std_msgs/msg/Bool", Direction.PUBLISHED, "reliable, keep last 10",
              "at `lock_publish_rate`", "true while STOP: a heartbeat for a twist_mux lock", "lock_topic"),
    TopicSpec("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", Direction.PUBLISHED, "reliable, keep last 10",
              "every `state_period`", "`stability_supervisor: governor`: OK PASS, WARN SLOW/LIMIT/disabled, "
              "ERROR STOP"),
    TopicSpec("~/enable", "std_srvs/srv/SetBool", Direction.SERVICE, "service", "on request",
              "false: pass-through (action PASS); true: governed again, from STOP until the margin releases it"),
)
