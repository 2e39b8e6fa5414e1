# The four critical moments (thesis eqs 5.1-5.12): the moment of the normal forces about the
# platform at which the rover is about to tip over an edge.
# front/rear: about the lateral axis (REP 103 y, the thesis's z_U);
# left/right: about the longitudinal axis (REP 103 x, the thesis's y_U).
# Frame: gravity-aligned at the platform centre, REP 103 axes. Units: N*m.
# Convention "physical": NaN for a side that is not an edge of the support polygon.
# header.stamp: the stamp of the inputs this was computed from.

std_msgs/Header header

float64 front   # N*m, tipping over the front axle (rear wheels unloaded)
float64 rear    # N*m, tipping over the rear axle (front wheels unloaded)
float64 left    # N*m, tipping over the left side (right wheels unloaded)
float64 right   # N*m, tipping over the right side (left wheels unloaded)

# The normal forces each critical moment assumes (N), wheel order RF, RR, LF, LR (physical).
float64[4] normal_forces_front
float64[4] normal_forces_rear
float64[4] normal_forces_left
float64[4] normal_forces_right

# The edges of the actual support polygon and the exact moment of the applied load about each
# (as StabilityMargin: names in the order rf-lf, rr-lr, lf-lr, rf-rr, rf-lr, rr-lf, those present;
# N*m and per weight m, positive = restoring), their minimum (N*m), its edge, the level and why.
string[] edge_names
float64[] edge_margin
float64[] edge_margin_per_weight
float64 margin_min
string margin_min_edge
uint8 level
string reason
