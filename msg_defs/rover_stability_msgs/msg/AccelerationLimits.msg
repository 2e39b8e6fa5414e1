# The admissible acceleration envelope of the platform (stability_monitor, every cycle): the
# ranges of the platform's linear acceleration along x (forward/back) and along y (left/right),
# the other components as measured, for which the minimum margin per weight
# (StabilityMargin.margin_min_per_weight) stays above the alarm level (`level`).
# header.stamp: the stamp of the inputs (as StabilityMargin); header.frame_id: the gravity-aligned
# platform frame turned with the heading (REP 103 axes: x forward, y left).
# Bounds in m/s^2: +-Inf when unbounded within the search; NaN when the level is UNKNOWN, or when
# no acceleration along that axis is admissible. When the measured state is itself at or below
# the alarm level, the range is the admissible one nearest to the measured acceleration (then
# ax_min > measured x or ax_max < measured x shows the direction to go).
# Edge names (frames.EDGES: front, rear, left, right, as StabilityMargin.min_edge_name): the edge whose margin reaches the level at that bound;
# "" for an unbounded side or no range.

std_msgs/Header header

float64 ax_min
float64 ax_max
float64 ay_min
float64 ay_max
string ax_min_edge
string ax_max_edge
string ay_min_edge
string ay_max_edge

# The acceleration the ranges are around (m/s^2, same frame), the alarm level (m) they keep
# the margin above, the edge of the minimum margin and the slopes of its margin per weight with
# respect to ax and ay at the measured acceleration (m per m/s^2; NaN when UNKNOWN).
geometry_msgs/Vector3 measured
float64 level
string min_edge
float64 dmargin_dax
float64 dmargin_day

# Publication (issue 20; keep these three fields last: the auth code is the message's last 32
# bytes on the wire). sequence: 0, 1, 2 ... per message of this topic since the publisher's
# activation (gaps = lost messages). session_id: random per activation (0 in evaluate's bags).
# auth_code: HMAC-SHA256 (auth_key_file) over the serialized message with these 32 bytes zero;
# all zero without a key. Wire format and checks: rover_stability/results/authentication.py.
uint64 sequence
uint64 session_id
uint8[32] auth_code
