# Sensitivity of the stability margin to the rover's reconfigurable joints (issue 21,
# docs/advisor.md): d(margin_min_per_weight)/d(joint) of the ACTIVE edge (the support polygon's
# edge whose margin is the minimum), the attitude following the configuration (kinematic: the
# rest pose on the terrain; IMU: the measured attitude plus the rest pose's change), joint rates,
# accelerations and the platform's acceleration as measured. Exact (complex step, implicit
# function theorem), not a finite difference. Physical convention only.
# header.stamp: the stamp of the inputs of the cycle differentiated; frame_id: the platform frame.

std_msgs/Header header

# The joints, as named in sensor_msgs/JointState (the node's joint_names parameter): differential
# r/l, conjunctional r/l, shoulder rf, rr, lf, lr.
string[] joint_names
# d margin_min_per_weight / d joint (m/rad), joint_names order; NaN when not valid.
float64[] derivative
# The edge differentiated: its wheel pair ("rf-rr", "rr-lf", ...; support polygon edge names of
# StabilityMargin.edge_names); "" when not valid.
string active_edge
# The margin differentiated (m), the cycle's margin_min_per_weight.
float64 margin_min_per_weight
# false: no derivative (UNKNOWN cycle, fewer than two supporting wheels, tipping, thesis
# convention); see reason.
bool valid
string reason
# true: the configuration sits on an edge or support switch (two edges at the minimum, four
# wheels touching): the margin has no derivative there and this is the active edge's one-sided one.
bool at_switch
