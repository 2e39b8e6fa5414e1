# State of the stability_supervisor (/stability_supervisor/state, RELIABLE + TRANSIENT_LOCAL,
# depth 1: published on every change and at 1 Hz; a late subscriber gets the current state).
# header.stamp: the supervisor's clock when the state was decided.

# action: what the supervisor does to cmd_vel (one enum, rover_stability.supervisor.Action)
uint8 PASS=0     # the command passes unchanged (margin OK, or the supervisor disabled)
uint8 SLOW=1     # linear and angular velocity scaled by `scale` (WARN, or the release ramp)
uint8 LIMIT=2    # the command's acceleration clamped to the envelope (or passed as a recovery)
uint8 STOP=3     # zero velocity (ALARM, UNKNOWN, stale or untrusted margin)

std_msgs/Header header
uint8 action
string action_name
bool enabled

# the scale applied to linear and angular velocity (1 = unchanged, 0 = stopped)
float64 scale

# limits applied to the command (after envelope_safety), NaN when none: the change of linear
# velocity per second (m/s^2) and the lateral acceleration v*omega (m/s^2)
float64 accel_min
float64 accel_max
float64 lateral_min
float64 lateral_max
bool limited           # true when the last command was changed by these limits

# the edge whose margin limits (the minimum edge, or the edge bounding the applied limit), why
string limiting_edge
string reason

# the margin the decision used: its stamp, level (StabilityMargin.level) and minimum per weight
builtin_interfaces/Time margin_stamp
uint8 margin_level
float64 margin_min_per_weight
