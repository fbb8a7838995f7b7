# The ride safety monitor's verdict after one seat-acceleration sample
# (kinestream.core.ride.monitor), or after a watchdog check.
#
# header.stamp: the sample's stamp (the ride's timeline); frame_id: passenger.
# The passenger frame: x forward, y to the passenger's left, z along the spine
# toward the head; the signal is the specific force a - g on those axes, in g
# (9.80665 m/s^2): +1 g on z seated at rest, +z pressed into the seat.
std_msgs/Header header

uint8 OK=0
uint8 WARN=1
uint8 ERROR=2
# OK; WARN (within warn_margin of the envelope, or violated earlier);
# ERROR (beyond the envelope now, a missing or non-finite sample, a rejected
# stamp, or the stream stale).
uint8 level
string message
# The envelope judged against (its name).
string envelope

# The sample, g on the passenger axes (NaN where unknown).
float64[3] acceleration
# Margin of each axis to the envelope, g: the smaller of its two sides;
# negative beyond the envelope.
float64[3] margin
# Per side, in the order x+, y+, z+, x-, y-, z-: the margin (g), the exposure
# that sets it (its level, positive g on that side, and its duration, s), and
# whether the side is beyond the envelope now.
float64[6] side_margin
float64[6] exposure_level
float64[6] exposure_duration
bool[6] side_violated
# The envelope as it stands now for each axis, g: the level allowed for the
# exposure that sets each side's margin (upper: x+, y+, z+; lower: x-, y-,
# z-, negative). The sample is judged against these lines; NaN before any.
float64[3] envelope_upper
float64[3] envelope_lower
# Any side beyond the envelope now.
bool violation
# The worst side's margin and exposure.
float64 worst_margin
string worst_side
float64 worst_exposure_level
float64 worst_exposure_duration
# Time spent beyond the envelope so far, per side, s.
float64[6] violated_time
# Time spent beyond the envelope so far on some side, s: a sample counts once
# however many of its sides are beyond.
float64 beyond_time

# Counts since the monitor started: samples on the stream's grid (missing
# ones included), missing or non-finite samples, and samples refused for a
# stamp at or before the last one.
uint64 samples
uint64 unknown_samples
uint64 rejected_samples
# No sample for more than stale_periods sample periods.
bool stale
# Wall time the node took to judge this sample (receipt to publish), s.
float64 processing_time
