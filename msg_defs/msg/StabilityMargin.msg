# Stability margin of the rover against tipping over each edge, and the alarm level.
# Edge order in every array: FRONT, REAR, LEFT, RIGHT (physical edges of the support polygon).
# header.stamp: the stamp of the inputs this was computed from.
# header.frame_id: the gravity-aligned platform frame (REP 103 axes).

uint8 OK=0        # every margin above the warning threshold
uint8 WARN=1      # the minimum margin is below the warning threshold
uint8 ALARM=2     # below the alarm threshold, or the universal moment has reached a critical moment
uint8 UNKNOWN=3   # no margin can be stated (bad, missing or stale inputs); see reason

uint8 EDGE_FRONT=0
uint8 EDGE_REAR=1
uint8 EDGE_LEFT=2
uint8 EDGE_RIGHT=3

std_msgs/Header header

# Signed margin per edge (N*m): critical moment minus universal moment about that edge's axis;
# positive = stable, zero = the universal moment has reached the critical moment. NaN only when
# level == UNKNOWN.
float64[4] margin

# The same divided by the rover's weight (m).
float64[4] margin_per_weight

# Minimum over the edges (N*m and m) and the edge it belongs to (EDGE_*, and its name).
float64 margin_min
float64 margin_min_per_weight
uint8 min_edge
string min_edge_name

# Predicted time until the driving margin reaches zero (s); +Inf when no crossing is predicted,
# NaN when unknown.
float64 time_to_tip

# Level (OK, WARN, ALARM, UNKNOWN) and why (empty when OK).
uint8 level
string reason

# The criterion that drives the level and time_to_tip: "thesis_moment" (the margins above),
# "dynamic_margin", "static_margin", "energy_margin" or "force_angle" (the minima of
# StabilityCriteria); and the dynamics convention ("physical" or "thesis"). The margin fields
# above are always the thesis margins.
string criterion
string convention

# Where this cycle's ground came from (the node's terrain_source parameter): "topic" (the
# TerrainContact topic), "support_plane" (the plane through the wheel contacts from the joints
# and the IMU attitude), or "" when the cycle was UNKNOWN before a source was chosen.
string terrain_source
