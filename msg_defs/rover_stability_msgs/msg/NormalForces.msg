# Ground normal forces on the four wheels, as solved by the stability model.
# Wheel order in every array: RF, RR, LF, LR, with PHYSICAL right/left (REP 103: +y is left).
# header.stamp: the stamp of the inputs (joint state) this was computed from.
# header.frame_id: the gravity-aligned platform frame (REP 103 axes, x forward, y left, z up).

# Contact cases the solver may report (contact_case).
uint8 CASE_NONE=0             # not solved (inputs bad or no contact)
uint8 CASE_FOUR_SYMMETRIC=1   # four legs, the thesis's symmetric reduction (eqs 4.32-4.48)
uint8 CASE_FOUR_GENERAL=2     # four legs, general solution (minimum-norm, non-negative)
uint8 CASE_THREE_LEGS=3       # three legs, one side's front or rear lifted (eqs 4.60-4.67)
uint8 CASE_TWO_LEGS_SIDE=4    # two legs of one side (eqs 4.49-4.59)
uint8 CASE_TWO_LEGS_OTHER=5   # two legs, diagonal or one axle (general solution)
uint8 CASE_ONE_LEG=6          # a single wheel: the rover is tipping
uint8 CASE_NO_CONTACT=7       # no wheel carries load

std_msgs/Header header

# Normal force on each wheel (N), along the local surface normal under that wheel; >= 0.
float64[4] normal_force

# True where the wheel is in contact (carries load).
bool[4] in_contact

# Which contact case was solved (CASE_*), and its name (e.g. "four_symmetric").
uint8 contact_case
string contact_case_name
