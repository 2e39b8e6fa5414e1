# Stability margin of the rover against tipping over each edge, and the alarm level.
# Convention "physical": the margin of an edge is the exact moment of the applied load (weights
# and d'Alembert loads of every link) about the line through the edge's two wheel contacts,
# positive when it presses the other wheels onto the ground, for every edge of the actual
# support polygon (edge_names); the fixed four-element arrays are the rectangle's sides FRONT,
# REAR, LEFT, RIGHT, NaN when that side is not an edge of the support. Convention "thesis": the
# listing's four fixed edges (critical minus universal moment), FRONT, REAR, LEFT, RIGHT.
# header.stamp: the stamp of the inputs this was computed from.
# header.frame_id: the gravity-aligned platform frame (REP 103 axes).

uint8 OK=0        # every margin above the warning threshold
uint8 WARN=1      # the minimum margin is below the warning threshold
uint8 ALARM=2     # below the alarm threshold, a margin has reached zero, the rover is tipping (no
                  # non-negative normal-force distribution balances the load), or fewer than three
                  # wheels may carry load (reason "knife-edge support rf-lr", "no support: 1 wheel",
                  # "airborne")
uint8 UNKNOWN=3   # no margin can be stated (bad, missing or stale inputs); see reason

uint8 EDGE_FRONT=0
uint8 EDGE_REAR=1
uint8 EDGE_LEFT=2
uint8 EDGE_RIGHT=3
uint8 EDGE_NONE=255   # min_edge: the minimum is on a diagonal (see margin_min_edge) or there is no edge

std_msgs/Header header

# Signed margin per named edge (N*m), positive = stable (see above). NaN when level == UNKNOWN
# and, in the physical convention, for a side that is not an edge of the support polygon.
float64[4] margin

# The same divided by the rover's weight (m).
float64[4] margin_per_weight

# Minimum over the edges (N*m and m; physical: over edge_names, 0 with fewer than two supporting
# wheels, at most 0 when tipping) and the edge it belongs to (EDGE_*, and its name: "front" ...,
# or the support edge's name when it is a diagonal, "" when there is none).
float64 margin_min
float64 margin_min_per_weight
uint8 min_edge
string min_edge_name

# Predicted time until the driving margin reaches zero (s); +Inf when no crossing is predicted,
# NaN when unknown.
float64 time_to_tip

# Level (OK, WARN, ALARM, UNKNOWN) and why (empty when OK): every reason, most important first,
# joined by "; " (worded from the codes below by rover_stability/pipeline/reasons.py).
uint8 level
string reason

# The first reason as data: its code (REASON_*; REASON_NONE when OK), the edge or input field it is
# about (a support edge such as "rf-lr" or a side such as "right"; for an input the field, joint
# or wheel, e.g. "orientation", "wheel_rf", "lf"; "" when none) and its value (the margin in the
# criterion's unit, m or rad; a time to tip, age or gap in s; a count; a stamp in s; NaN when none).
uint8 REASON_NONE=0
uint8 REASON_BELOW_ALARM=1           # the driving minimum holds the level at ALARM
uint8 REASON_BELOW_WARN=2            # the driving minimum holds the level at WARN
uint8 REASON_TIME_TO_TIP=3           # WARN early: the predicted time to tip is below time_to_tip_warn
uint8 REASON_TIPPING=4               # no non-negative normal-force distribution balances the load
uint8 REASON_KNIFE_EDGE=5            # two wheels may carry load
uint8 REASON_ONE_WHEEL=6             # one wheel may carry load
uint8 REASON_AIRBORNE=7              # no wheel may carry load
uint8 REASON_NO_SUPPORT_POLYGON=8    # a peer criterion without a support polygon
uint8 REASON_MODEL_ERROR=9
uint8 REASON_SUPPORT_PLANE_ERROR=10
uint8 REASON_NO_JOINT_STATES=20
uint8 REASON_JOINT_STATES_STALE=21
uint8 REASON_JOINT_STATES_BACKWARDS=22
uint8 REASON_JOINT_STATES_NOT_NUMERIC=23
uint8 REASON_JOINT_STATES_WRONG_SIZE=24
uint8 REASON_JOINT_STATES_NO_VELOCITY=25
uint8 REASON_JOINT_NAME_TWICE=26
uint8 REASON_JOINT_MISSING=27
uint8 REASON_JOINT_NOT_FINITE=28
uint8 REASON_JOINT_ACCELERATION_PENDING=29
uint8 REASON_NO_IMU=30
uint8 REASON_IMU_NOT_BEFORE=31
uint8 REASON_IMU_STALE=32
uint8 REASON_IMU_BACKWARDS=33
uint8 REASON_IMU_NOT_NUMERIC=34
uint8 REASON_IMU_WRONG_SIZE=35
uint8 REASON_IMU_NOT_FINITE=36
uint8 REASON_IMU_NO_ORIENTATION=37
uint8 REASON_IMU_BAD_QUATERNION=38
uint8 REASON_NO_TERRAIN=40
uint8 REASON_TERRAIN_NOT_BEFORE=41
uint8 REASON_TERRAIN_STALE=42
uint8 REASON_TERRAIN_BACKWARDS=43
uint8 REASON_TERRAIN_NOT_NUMERIC=44
uint8 REASON_TERRAIN_WRONG_SIZE=45
uint8 REASON_TERRAIN_NOT_FINITE=46
uint8 REASON_TERRAIN_BAD_HINT=47
uint8 REASON_NO_GRID_MAP=60
uint8 REASON_GRID_MAP_NOT_BEFORE=61
uint8 REASON_GRID_MAP_STALE=62
uint8 REASON_GRID_MAP_BACKWARDS=63
uint8 REASON_GRID_MAP_BAD=64
uint8 REASON_GRID_MAP_FRAME=65
uint8 REASON_NO_ODOMETRY=70
uint8 REASON_ODOMETRY_NOT_BEFORE=71
uint8 REASON_ODOMETRY_STALE=72
uint8 REASON_ODOMETRY_BACKWARDS=73
uint8 REASON_ODOMETRY_NOT_NUMERIC=74
uint8 REASON_ODOMETRY_WRONG_SIZE=75
uint8 REASON_ODOMETRY_NOT_FINITE=76
uint8 REASON_ODOMETRY_BAD_QUATERNION=77
uint8 REASON_INACTIVE=50
uint8 REASON_INTERNAL_ERROR=51
uint8 reason_code
string reason_edge
float64 reason_value

# The criterion that drives the level and time_to_tip: "thesis_moment" (the margins above),
# "dynamic_margin", "static_margin", "energy_margin" or "force_angle" (the minima of
# StabilityCriteria); and the dynamics convention ("physical" or "thesis"). The margin fields
# above are always the thesis margins.
string criterion
string convention

# The support polygon (physical convention; in the thesis convention informational, the level
# follows the margins above). support: the wheels that may carry load joined by "+", e.g.
# "rf+rr+lf" ("" when none). edge_names: the polygon's edges named by their wheels, in the order
# rf-lf (front), rr-lr (rear), lf-lr (left), rf-rr (right), rf-lr, rr-lf (those present: 4 for a quadrilateral, 3 for a
# triangle, one of them a diagonal, 1 for a two-wheel line, whose margin is minus the absolute
# moment about it, none below two wheels). edge_margin (N*m) and edge_margin_per_weight (m):
# the exact edge moments, same order. margin_min_edge: the edge of margin_min ("" when none).
# tipping: no non-negative normal-force distribution balances the load.
string support
string[] edge_names
float64[] edge_margin
float64[] edge_margin_per_weight
string margin_min_edge
bool tipping

# Where this cycle's ground came from (the node's terrain_source parameter): "topic" (the
# TerrainContact topic), "grid_map" (the elevation map under the wheels at the odometry's pose),
# "support_plane" (the plane through the wheel contacts from the joints and the IMU attitude),
# or "" when the cycle was UNKNOWN before a source was chosen.
string terrain_source

# Publication (issue 20; keep these three fields last: the auth code is the message's last 32
# bytes on the wire). sequence: 0, 1, 2 ... per message of this topic since the publisher's
# activation (gaps = lost messages). session_id: random per activation (0 in evaluate's bags).
# auth_code: HMAC-SHA256 (auth_key_file) over the serialized message with these 32 bytes zero;
# all zero without a key. Wire format and checks: rover_stability/results/authentication.py.
uint64 sequence
uint64 session_id
uint8[32] auth_code
