# One point frame of motion-capture markers.
#
# header.stamp is the capture time of the frame on the capture's own timeline
# (first_frame / point_rate + frame_index / point_rate for a C3D file, the
# file's time column for a .trc file); header.frame_id is the lab frame.

std_msgs/Header header

# Index of this frame from the first frame of the file (0-based).
uint32 frame_index

# Point rate of the capture, Hz.
float64 rate

# Marker labels, in file order. Length N.
string[] labels

# Marker positions in the lab frame, metres, interleaved x, y, z per marker.
# Length 3 N. An invalid (occluded) marker has NaN coordinates.
float64[] positions

# true where the marker was reconstructed in this frame, false where it is
# occluded or otherwise missing. Length N.
bool[] valid

# Reconstruction residual per marker, metres; NaN where the file has none
# or the marker is invalid. Length N.
float64[] residuals
