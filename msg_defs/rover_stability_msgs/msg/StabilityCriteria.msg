# Peer stability criteria computed from the same model state as the thesis margin, per edge of
# the support polygon. Edge order in every array: FRONT, REAR, LEFT, RIGHT (physical).
# Sign: positive = stable, zero = tipping about that edge. NaN when the level is UNKNOWN, or when
# fewer than two wheels can support the rover (no support polygon: at most one wheel is not known
# to be off the ground, TerrainContact.contact_hint).
# header.stamp: the stamp of the inputs this was computed from; frame: gravity-aligned platform
# frame, REP 103 axes.

std_msgs/Header header

# Force-Angle stability measure (Papadopoulos & Rey 1996), N (angle times net force magnitude).
float64[4] force_angle
# Static stability margin (McGhee & Frank 1968): horizontal distance of the projected centre of
# mass to each edge (m).
float64[4] static_margin
# Normalised energy stability margin (Hirose et al.): height the centre of mass must rise to tip (m).
float64[4] energy_margin
# Dynamic stability margin (Lin & Song 1993): moment about each edge divided by the weight (m).
float64[4] dynamic_margin

# Minima over the edges, in the same units.
float64 force_angle_min
float64 static_margin_min
float64 energy_margin_min
float64 dynamic_margin_min

# Predicted time until the driving margin reaches zero (s); +Inf when no crossing is predicted,
# NaN when unknown (the same value as StabilityMargin.time_to_tip).
float64 time_to_tip
