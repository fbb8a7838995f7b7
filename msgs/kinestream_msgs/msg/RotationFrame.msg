# Segment poses (a C3D file's ROTATION group) over one point frame: every
# rotation sub-sample of the frame.
#
# header.stamp is the capture time of the first sub-sample; sub-sample k is at
# k / sample_rate after it. header.frame_id is the lab frame.

std_msgs/Header header

# Index of the point frame this block belongs to (0-based from the file's
# first frame).
uint32 frame_index

# Rotation rate, Hz (the point rate times ROTATION:RATIO).
float64 sample_rate

# Number of sub-samples S in this frame.
uint32 samples

# Segment labels, in file order. Length R.
string[] labels

# Orientation of each segment: the 3 x 3 matrix whose columns are the segment's
# axes in the lab frame, row-major, sample-major (time is axis 0): element
# (i, j) of segment r at sub-sample k is rotations[((k * R + r) * 3 + i) * 3 + j].
# NaN where the segment is invalid. Length 9 S R.
float64[] rotations

# Origin of each segment in the lab frame, metres, x, y, z per segment,
# sample-major. NaN where invalid. Length 3 S R.
float64[] translations

# true where the file gives the segment's pose (its reliability is not
# negative). Sample-major, length S R.
bool[] valid
