"""Parameters of the ``stability_supervisor`` node, ROS-free: the specs (monitor_settings.ParamSpec,
the same declaration and validation mechanism as the monitor's; ros/parameters.descriptor adds
the rcl_interfaces descriptors) and the validated settings."""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from rover_stability.pipeline.monitor_settings import ParameterValueError, ParamSpec, check_values
from rover_stability.supervisor.governor import GovernorConfig

SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("autostart", True, "configure and activate the lifecycle node at start; false: wait for a "
              "lifecycle manager (change_state service)", read_only=True),
    ParamSpec("cmd_vel_in_topic", "/cmd_vel_in", "input velocity command (from teleop, Nav2, ...)", read_only=True),
    ParamSpec("cmd_vel_out_topic", "/cmd_vel", "governed velocity command (to the base controller)", read_only=True),
    ParamSpec("stamped", True, "true: geometry_msgs/TwistStamped in and out (Jazzy's diff_drive_controller); "
              "false: geometry_msgs/Twist", read_only=True),
    ParamSpec("margin_topic", "/stability/margin", "the monitor's StabilityMargin topic", read_only=True),
    ParamSpec("limits_topic", "/stability/acceleration_limits", "the monitor's AccelerationLimits topic",
              read_only=True),
    ParamSpec("lock_topic", "/stability/lock", "std_msgs/Bool for a twist_mux lock: true while STOP, "
              "republished at lock_publish_rate", read_only=True),
    ParamSpec("frame_id", "base_link", "header.frame_id of a zero TwistStamped the supervisor makes itself "
              "(passed commands keep theirs)", read_only=True),
    ParamSpec("margin_publisher", "stability_monitor", "without auth_key_file: the node name the margin must come "
              "from: STOP when /stability/margin has another publisher or more than one whose liveliness is not "
              "lost; empty = any single publisher"),
    ParamSpec("auth_key_file", "", "the monitor's key file (readable only by its owner): act only on margins and "
              "limits whose HMAC-SHA256 auth_code verifies and that are newer than the last accepted "
              "(supervisor/trust.py); the publishers no longer decide trust; empty = unsigned "
              "(docs/reliability.md: Trust)",
              read_only=True),
    ParamSpec("liveliness_lease", 0.5, "AUTOMATIC liveliness lease requested on margin_topic (s): a margin "
              "publisher whose liveliness is lost this long is not counted (a killed monitor); must not be shorter "
              "than the monitor's liveliness_lease (DDS does not match it then); 0 = none (any publisher matches, "
              "a dead one counts until its participant's lease ends)", low=0.0, high=3600.0, read_only=True),
    ParamSpec("level_warn", 0.05, "margin per weight (m) below which SLOW (the monitor's level_warn)",
              low=0.0, high=100.0),
    ParamSpec("level_alarm", 0.02, "margin per weight (m) of the alarm (the monitor's level_alarm; "
              "slow_scale_min there)", low=0.0, high=100.0),
    ParamSpec("level_hysteresis", 0.005, "release only this far above the threshold (m)", low=0.0, high=100.0),
    ParamSpec("slow_scale_min", 0.3, "velocity scale of SLOW at level_alarm (1 at level_warn, linear between)",
              low=0.0, high=1.0),
    ParamSpec("margin_timeout", 0.2, "STOP when the newest margin is older than this, by header stamp or by "
              "arrival (s); also the age limit of the acceleration limits", low=0.001, high=60.0),
    ParamSpec("release_time", 1.0, "the margin must stay above its threshold + level_hysteresis this long "
              "before a STOP or SLOW is released (s)", low=0.0, high=600.0),
    ParamSpec("release_ramp", 1.0, "after a release, the scale ramps to full speed over this (s)",
              low=0.0, high=600.0),
    ParamSpec("envelope_safety", 0.8, "LIMIT: the acceleration envelope times this (0, 1]", low=0.01, high=1.0),
    ParamSpec("use_envelope", True, "LIMIT the command's acceleration by /stability/acceleration_limits"),
    ParamSpec("allow_recovery", False, "in ALARM, pass a command whose acceleration raises the minimum edge's "
              "margin (docs/guide/supervisor.md: recovery rule)"),
    ParamSpec("stop_publish_rate", 20.0, "rate of zero commands while STOP and the input is silent (Hz)",
              low=0.1, high=1000.0, read_only=True),
    ParamSpec("lock_publish_rate", 10.0, "rate of the lock heartbeat (Hz)", low=0.1, high=1000.0, read_only=True),
    ParamSpec("state_period", 1.0, "the state and /diagnostics are republished this often (s)",
              low=0.01, high=3600.0, read_only=True),
)


@dataclass(frozen=True)
class SupervisorSettings:
    """Validated parameter values and the governor's configuration."""

    values: Mapping[str, Any]
    governor: GovernorConfig

    def __getitem__(self, name: str) -> Any:
        return self.values[name]


def settings_from_values(values: Mapping[str, Any]) -> SupervisorSettings:
    """Validate a complete set of values; ParameterValueError names the bad one."""
    check_values(SPECS, values)
    v = dict(values)
    config = GovernorConfig(
        level_warn=float(v["level_warn"]), level_alarm=float(v["level_alarm"]),
        level_hysteresis=float(v["level_hysteresis"]), slow_scale_min=float(v["slow_scale_min"]),
        margin_timeout=float(v["margin_timeout"]), release_time=float(v["release_time"]),
        release_ramp=float(v["release_ramp"]), envelope_safety=float(v["envelope_safety"]),
        use_envelope=bool(v["use_envelope"]), allow_recovery=bool(v["allow_recovery"]))
    try:
        config.validate()
    except ValueError as exc:
        name, _, detail = str(exc).partition(": ")
        raise ParameterValueError(name, detail) from None
    return SupervisorSettings(values=v, governor=config)
