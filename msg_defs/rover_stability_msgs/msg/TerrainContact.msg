# Terrain under each of the four wheels, as a terrain estimator (or a scenario) sees it.
# Wheel order in every array: RF, RR, LF, LR, with PHYSICAL right/left (REP 103: +y is left).
# header.stamp: the time the terrain estimate refers to.
# header.frame_id: the gravity-aligned frame the heights are measured in (e.g. "odom").

uint8 UNKNOWN=0     # no information: the model decides contact from the normal forces
uint8 CONTACT=1     # the wheel is known to touch the ground
uint8 NO_CONTACT=2  # the wheel is known to be off the ground (the thesis's Touch = 0)

std_msgs/Header header

# Height of the ground under each wheel (m), along the gravity-aligned up axis (z, REP 103).
# The thesis's per-wheel elevation ("input" of GG1..GG11).
float64[4] ground_height

# Longitudinal surface angle under each wheel (rad): the pitch of the local ground surface,
# a rotation about the lateral axis (REP 103 y) with the same sign as the platform's pitch:
# NEGATIVE where the ground rises towards the front (the thesis's beta_zs).
float64[4] slope_longitudinal

# Lateral surface angle under each wheel (rad): the roll of the local ground surface, a
# rotation about the longitudinal axis (REP 103 x) with the same sign as the platform's roll
# (the thesis's beta_ys). The local surface normal is Rx(slope_lateral) Ry(slope_longitudinal) z.
float64[4] slope_lateral

# Contact hint per wheel: UNKNOWN, CONTACT or NO_CONTACT.
uint8[4] contact_hint
