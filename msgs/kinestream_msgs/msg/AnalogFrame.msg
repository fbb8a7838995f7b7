# Raw analog channels (EMG, force-plate channels, triggers, ...) over one point
# frame: every analog sub-sample of the frame.
#
# header.stamp is the capture time of the first sub-sample; sub-sample k is at
# k / sample_rate after it.

std_msgs/Header header

# Index of the point frame this block belongs to (0-based from the file's
# first frame).
uint32 frame_index

# Analog rate, Hz.
float64 sample_rate

# Number of sub-samples S in this frame.
uint32 samples

# Channel labels and SI units ("V", "N", "N m", ...). Length C.
string[] labels
string[] units

# Values after the file's scale, offset and general scale, converted to the
# SI unit in units. Sample-major (time is axis 0): value of channel c at
# sub-sample k is values[k * C + c]. Length S C.
float64[] values
